"""Every relative link of the Markdown files, every cited file and design citation resolves."""

from pathlib import Path
import re
import subprocess

import pytest


ROOT = Path(__file__).resolve().parents[1]
LINK = re.compile(r'!?\[[^\]]*\]\(([^)\s]+)\)')


def tracked(pattern):
    """The files of the repository (git's index) whose names match ``pattern``."""
    out = subprocess.run(['git', 'ls-files', '-z', '--', pattern], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout
    return sorted(ROOT / name for name in out.split('\0') if name)


MARKDOWN = tracked('*.md')


@pytest.mark.parametrize('page', MARKDOWN, ids=[str(p.relative_to(ROOT)) for p in MARKDOWN])
def test_every_relative_link_of_a_page_names_a_file_that_exists(page):
    missing = []
    for target in LINK.findall(page.read_text(encoding='utf-8')):
        if re.match(r'^[a-z]+:', target) or target.startswith('#'):
            continue   # a web address, or an anchor on the same page
        path = target.split('#', 1)[0]
        if not (page.parent / path).exists():
            missing.append(target)
    assert not missing, f'{page.relative_to(ROOT)} links to missing files: {missing}'


def test_the_code_cites_the_design_document_of_this_repository():
    """Comments and docstrings cite docs/design.md, which is in the repository, and no outside
    DESIGN.md a cloner cannot open."""
    assert (ROOT / 'docs' / 'design.md').is_file()
    outside = [f'{p.relative_to(ROOT)}:{n}'
               for p in tracked('*.py') + tracked('*.yaml') + MARKDOWN
               if p != Path(__file__).resolve()
               for n, line in enumerate(p.read_text(encoding='utf-8').splitlines(), 1)
               if re.search(r'(?<![\w/])DESIGN\.md', line)]
    assert not outside, f'cite docs/design.md instead of DESIGN.md: {outside}'


#: A repository path cited in a file: under one of the repository's top folders.
CITED = re.compile(r'(?<![\w./-])((?:docs|benchmarks|src|scripts|tests|requirements|\.ci)/'
                   r'[\w./+-]*[\w/])')
#: Written by the command that cites it (``--json FILE``), not a file of the repository.
OUTPUT = re.compile(r'(--json|--out|--output|--markdown|out=|Path\()\s*\'?$')
#: Cited on purpose though gone: each with its reason.
GONE = {
    'docs/data/generalization/models/gnn_general_v1.pt':
        'history: the README of heldout_v2 says this byte-identical copy was removed',
    'docs/data/generalization/models/boids_general_v1.yaml':
        'history: the README of heldout_v2 says this copy was removed',
}


def cited_paths(text):
    """Yield (line number, path) of each repository path ``text`` cites, outputs left out."""
    for number, line in enumerate(text.splitlines(), 1):
        line = line.replace('\\.', '.')   # a path in a regular expression
        for match in CITED.finditer(line):
            if not OUTPUT.search(line[:match.start()]):
                yield number, match.group(1).rstrip('.')


def test_every_file_cited_in_code_and_docs_exists():
    """A path like ``docs/noise.md`` or ``benchmarks/pipeline.json`` in any tracked source,
    script, config or page names a file or folder of the repository (what a command writes,
    after ``--json`` or ``--output``, is not cited)."""
    sources = [p for p in tracked('*') if p.suffix in ('.py', '.md', '.yaml', '.yml', '.toml',
                                                       '.cfg', '.txt', '.sh', '')
               and p.is_file() and p.name != '.gitignore'   # it lists what is not tracked
               and p != Path(__file__).resolve()]
    missing = [f'{p.relative_to(ROOT)}:{n}: {path}'
               for p in sources
               for n, path in cited_paths(p.read_text(encoding='utf-8', errors='replace'))
               if not (ROOT / path).exists() and path not in GONE]
    assert not missing, 'cited files that do not exist:\n' + '\n'.join(missing)
    back = [path for path in GONE if (ROOT / path).exists()]
    assert not back, f'these exist again: drop them from GONE: {back}'


def test_the_citation_scan_finds_a_missing_file_and_skips_outputs():
    text = ('see `docs/noise.md` and docs/no_such_page.md;\n'
            'python benchmarks/bench_soak.py --out benchmarks/results/soak\n'
            r"(r'^python benchmarks/bench_tracker\.py\b')")
    assert list(cited_paths(text)) == [
        (1, 'docs/noise.md'), (1, 'docs/no_such_page.md'), (2, 'benchmarks/bench_soak.py'),
        (3, 'benchmarks/bench_tracker.py')]
