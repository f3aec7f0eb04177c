"""Sum the JUnit XML files of one test run and print a pytest-style summary.

Exit status 1 when a test failed or errored, or when no test ran at all; 0 otherwise.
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


def main(argv=None):
    """Print the summary of the JUnit files in a folder; return the exit status."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('results', type=Path, help='folder of JUnit XML files')
    parser.add_argument('--seconds', type=float, default=None, help='wall time of the run')
    args = parser.parse_args(argv)
    files = sorted(args.results.glob('*.xml'))
    grand = [0, 0, 0, 0]
    print()
    print('=' * 30 + ' test summary ' + '=' * 30)
    for path in files:
        try:
            tests, failures, errors, skipped = count(path)
        except ET.ParseError as error:
            print(f'error: cannot read {path}: {error}', file=sys.stderr)
            return 1
        passed = tests - failures - errors - skipped
        print(f'{path.stem:<24} {passed:5d} passed {failures + errors:5d} failed '
              f'{skipped:5d} skipped')
        grand = [g + c for g, c in zip(grand, (tests, failures, errors, skipped), strict=True)]
    tests, failures, errors, skipped = grand
    passed = tests - failures - errors - skipped
    took = f' in {args.seconds:.0f} s' if args.seconds is not None else ''
    print(f'{len(files)} suites{took}')
    print(f'total: {passed} passed, {failures + errors} failed, {skipped} skipped')
    if tests == 0:
        print('error: no test ran; check that the packages declare their tests', file=sys.stderr)
        return 1
    return 1 if failures or errors else 0


if __name__ == '__main__':
    sys.exit(main())
