"""Print the seconds each test module took, from the JUnit XML files of one or two test runs.

    python scripts/lib/module_times.py build/test-results              # one run
    python scripts/lib/module_times.py BEFORE_DIR AFTER_DIR --markdown  # before and after

A module is the test file (pytest's ``classname`` up to the test's file: ``tests.test_graph``,
``test.ros.test_recorder``), its time the sum of its test cases' times, fixtures included (the
JUnit ``time`` of each case covers its set-up and tear-down). Sorted by the last run's times,
slowest first; the last row is the total.
"""

import argparse
from collections import defaultdict
from pathlib import Path
import sys
import xml.etree.ElementTree as ET


def module_of(classname):
    """Return the module part of a JUnit ``classname`` (``tests.test_graph.TestX`` -> the file)."""
    parts = classname.split('.')
    for index in range(len(parts), 0, -1):
        if parts[index - 1].startswith('test_'):
            return '.'.join(parts[:index])
    return classname


def module_times(folder):
    """Return {(suite, module): seconds} of every JUnit XML file in ``folder``."""
    times = defaultdict(float)
    for path in sorted(Path(folder).glob('*.xml')):
        suite = path.stem
        for case in ET.parse(path).getroot().iter('testcase'):
            times[suite, module_of(case.get('classname', ''))] += float(case.get('time', 0))
    return dict(times)


def main(argv=None):
    """Entry point; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog='\n'.join(__doc__.splitlines()[1:]))
    parser.add_argument('runs', nargs='+', type=Path, help='results folders, oldest first')
    parser.add_argument('--markdown', action='store_true', help='a Markdown table')
    args = parser.parse_args(argv)
    missing = [str(run) for run in args.runs if not list(run.glob('*.xml'))]
    if missing:
        print(f'error: no JUnit XML file in {", ".join(missing)}', file=sys.stderr)
        return 2
    runs = [module_times(run) for run in args.runs]
    keys = sorted(set().union(*runs), key=lambda k: -runs[-1].get(k, 0.0))
    header = ['suite', 'module', *(run.name for run in args.runs)]
    rows = [[suite, module, *(f'{run[suite, module]:.1f}' if (suite, module) in run else '-'
                              for run in runs)] for suite, module in keys]
    rows.append(['total', '', *(f'{sum(run.values()):.1f}' for run in runs)])
    if args.markdown:
        print('| ' + ' | '.join(header) + ' |')
        print('|' + '---|' * len(header))
        for row in rows:
            print('| ' + ' | '.join(row) + ' |')
    else:
        widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
        for row in [header, *rows]:
            print('  '.join(str(c).ljust(w) for c, w in zip(row, widths, strict=True)))
    return 0


if __name__ == '__main__':
    sys.exit(main())
