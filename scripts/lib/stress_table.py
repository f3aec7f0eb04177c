"""Per-test pass counts over repeated runs of one suite (the JUnit files of scripts/test-stress).

Prints a table, test by test: passed, failed, skipped out of the runs, and the slowest run's
time; writes it as Markdown with ``--markdown``. Exit status 1 when a test failed in any run,
or when a run wrote no file.
"""

import argparse
from collections import defaultdict
from pathlib import Path
import sys
import xml.etree.ElementTree as ET


def outcomes(path):
    """Return {test id: (outcome, seconds)} of one JUnit file; outcome passed|failed|skipped."""
    found = {}
    for case in ET.parse(path).getroot().iter('testcase'):
        name = f'{case.get("classname", "")}::{case.get("name")}'
        if case.find('failure') is not None or case.find('error') is not None:
            outcome = 'failed'
        elif case.find('skipped') is not None:
            outcome = 'skipped'
        else:
            outcome = 'passed'
        # A test that failed in its teardown appears twice: the failure wins.
        if found.get(name, ('passed',))[0] != 'failed':
            found[name] = (outcome, float(case.get('time', 0.0)))
    return found


def table(runs):
    """Return rows (test, passed, failed, skipped, slowest [s]) over the runs' outcomes."""
    counts = defaultdict(lambda: {'passed': 0, 'failed': 0, 'skipped': 0, 'slowest': 0.0})
    for run in runs:
        for name, (outcome, seconds) in run.items():
            counts[name][outcome] += 1
            counts[name]['slowest'] = max(counts[name]['slowest'], seconds)
    return [(name, c['passed'], c['failed'], c['skipped'], c['slowest'])
            for name, c in sorted(counts.items())]


def main(argv=None):
    """Print the table of the given JUnit files; return the exit status."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('files', nargs='+', type=Path, help='JUnit XML file of each run')
    parser.add_argument('--hog', type=int, default=0, help='busy processes during the runs')
    parser.add_argument('--markdown', type=Path, help='also write the table here')
    args = parser.parse_args(argv)
    runs, missing = [], []
    for path in args.files:
        try:
            runs.append(outcomes(path))
        except (OSError, ET.ParseError):
            missing.append(path.name)
    rows = table(runs)
    lines = [f'{len(args.files)} runs of the system tests, {args.hog} busy processes beside '
             'them', '', '| test | passed | failed | skipped | slowest [s] |',
             '|---|---|---|---|---|']
    lines += [f'| {name.removeprefix("tests.")} | {p} | {f} | {s} | {t:.1f} |'
              for name, p, f, s, t in rows]
    text = '\n'.join(lines)
    print(text)
    if args.markdown:
        args.markdown.write_text(text + '\n')
    failed = sum(r[2] for r in rows)
    print(f'\n{sum(r[1] for r in rows)} passed, {failed} failed over {len(runs)} runs')
    for name in missing:
        print(f'error: {name}: the run wrote no results (its pytest crashed)', file=sys.stderr)
    return 1 if failed or missing else 0


if __name__ == '__main__':
    sys.exit(main())
