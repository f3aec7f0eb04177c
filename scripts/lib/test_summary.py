"""Sum the JUnit XML files of one test run and print a pytest-style summary.

Exit status 1, with the suite to blame named on stderr, when

- a test failed or errored;
- an expected suite (``--expect NAME``) wrote no result file, or one that does not parse: its
  pytest crashed, was killed, or stopped on a usage error before running anything;
- no test ran at all, or every test that ran was skipped;
- ``--each-suite-runs`` is given and an expected suite ran no test (all deselected or skipped):
  the full run must exercise every suite, a run filtered with ``-k`` need not.

Exit status 0 otherwise.
"""

import argparse
from pathlib import Path
import sys
import xml.etree.ElementTree as ET


def count(path):
    """Return (tests, failures, errors, skipped) of one JUnit XML file."""
    root = ET.parse(path).getroot()
    suites = [root] if root.tag == 'testsuite' else root.findall('testsuite')
    totals = [0, 0, 0, 0]
    for suite in suites:
        for index, key in enumerate(('tests', 'failures', 'errors', 'skipped')):
            totals[index] += int(suite.get(key, 0))
    return totals


def problems(counts, expected, each_suite_runs):
    """Return the list of reasons the run fails, each naming its suite; [] when it passes.

    ``counts`` maps a suite name to its (tests, failures, errors, skipped), or to None when its
    file does not parse; ``expected`` names the suites that must have written a file.
    """
    found = []
    for name in expected:
        if name not in counts:
            found.append(f'suite {name} wrote no results: its pytest crashed, was killed or '
                         'stopped before running (see its output above)')
    for name, totals in sorted(counts.items()):
        if totals is None:
            found.append(f'suite {name} wrote a result file that does not parse (its pytest '
                         'was killed while writing it?)')
            continue
        tests, failures, errors, skipped = totals
        if failures or errors:
            found.append(f'suite {name}: {failures + errors} failed')
        elif each_suite_runs and name in expected and tests - skipped == 0:
            found.append(f'suite {name} ran no test ({tests} collected, {skipped} skipped)')
    totals = [sum(t[i] for t in counts.values() if t) for i in range(4)]
    if totals[0] == 0:
        found.append('no test ran; check the pytest arguments and that the packages declare '
                     'their tests')
    elif totals[0] == totals[3]:
        found.append(f'every test was skipped ({totals[3]}); nothing was checked')
    return found


def main(argv=None):
    """Print the summary of the JUnit files in a folder; return the exit status."""
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('results', type=Path, help='folder of JUnit XML files, one per suite')
    parser.add_argument('--expect', nargs='*', default=[], metavar='SUITE',
                        help='suites that must have written SUITE.xml')
    parser.add_argument('--each-suite-runs', action='store_true',
                        help='fail when an expected suite ran no test')
    parser.add_argument('--seconds', type=float, default=None, help='wall time of the run')
    args = parser.parse_args(argv)
    counts = {}
    print()
    print('=' * 30 + ' test summary ' + '=' * 30)
    for path in sorted(args.results.glob('*.xml')):
        try:
            counts[path.stem] = count(path)
        except (ET.ParseError, ValueError) as error:
            print(f'{path.stem:<24} unreadable: {error}')
            counts[path.stem] = None
            continue
        tests, failures, errors, skipped = counts[path.stem]
        passed = tests - failures - errors - skipped
        print(f'{path.stem:<24} {passed:5d} passed {failures + errors:5d} failed '
              f'{skipped:5d} skipped')
    for name in args.expect:
        if name not in counts:
            print(f'{name:<24} NO RESULTS')
    tests, failures, errors, skipped = (sum(t[i] for t in counts.values() if t)
                                        for i in range(4))
    passed = tests - failures - errors - skipped
    missing = sum(1 for name in args.expect if name not in counts)
    took = f' in {args.seconds:.0f} s' if args.seconds is not None else ''
    print(f'{len(counts)} suites{took}')
    print(f'total: {passed} passed, {failures + errors + missing} failed, {skipped} skipped')
    found = problems(counts, args.expect, args.each_suite_runs)
    for reason in found:
        print(f'error: {reason}', file=sys.stderr)
    return 1 if found else 0


if __name__ == '__main__':
    sys.exit(main())
