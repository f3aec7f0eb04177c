"""Every relative link in the Markdown files and every design citation in the code resolves."""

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
