"""Merge JUnit XML files into one, a <testsuite> of each under <testsuites>.

    python scripts/lib/junit_merge.py OUT.xml IN.xml [IN.xml ...]

Writes OUT only when every input exists and parses (a pytest that was killed wrote none, and
its run must not pass for complete); exit status 1, with the reason on stderr, otherwise.
"""

import os
from pathlib import Path
import sys
import xml.etree.ElementTree as ET


def merged(paths):
    """Return the <testsuites> element holding every <testsuite> of the files at ``paths``."""
    root = ET.Element('testsuites')
    for path in paths:
        top = ET.parse(path).getroot()
        root.extend([top] if top.tag == 'testsuite' else top.findall('testsuite'))
    return root


def main(argv=None):
    """Merge the files named on the command line; return the exit status."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) < 2:
        print('usage: junit_merge.py OUT.xml IN.xml [IN.xml ...]', file=sys.stderr)
        return 2
    out, inputs = Path(args[0]), [Path(a) for a in args[1:]]
    try:
        root = merged(inputs)
    except (OSError, ET.ParseError) as error:
        print(f'junit_merge: {out.name} not written: {error}', file=sys.stderr)
        return 1
    partial = out.with_name(f'.{out.name}.{os.getpid()}')
    ET.ElementTree(root).write(partial, encoding='utf-8', xml_declaration=True)
    partial.replace(out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
