"""The README and docs/ are self-contained and linked: every docs page is listed in the
README, every relative link resolves (file and heading), nothing points outside the
repository, and the README stays a first read (issue 12)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / 'README.md'
PAGES = sorted((ROOT / 'docs').glob('*.md'))
LINK = re.compile(r'\]\(([^)\s]+)\)')


def _prose(path: Path) -> str:
    """The text outside code fences."""
    return re.sub(r'^```.*?^```', '', path.read_text(encoding='utf-8'), flags=re.S | re.M)


def _anchors(path: Path) -> set[str]:
    """GitHub's heading anchors: lower case, punctuation dropped, spaces to hyphens."""
    heads = re.findall(r'^#+ (.*)$', _prose(path), flags=re.M)
    return {re.sub(r'[^\w\- ]', '', h.strip().lower()).replace(' ', '-') for h in heads}


def test_readme_lists_every_docs_page() -> None:
    linked = {m for m in LINK.findall(_prose(README)) if m.startswith('docs/')}
    missing = [p.name for p in PAGES if f'docs/{p.name}' not in {x.split('#')[0] for x in linked}]
    assert not missing, f'README does not link {missing}'


@pytest.mark.parametrize('path', [README, *PAGES], ids=lambda p: p.name)
def test_links_resolve_and_stay_in_the_repository(path: Path) -> None:
    text = _prose(path)
    assert '../shared' not in text and 'MODEL.md' not in text, f'{path.name}: outside reference'
    for link in LINK.findall(text):
        if link.startswith(('http://', 'https://', 'mailto:')):
            continue
        file, _, anchor = link.partition('#')
        target = (path.parent / file).resolve() if file else path
        assert target.is_relative_to(ROOT), f'{path.name}: {link} leaves the repository'
        assert target.exists(), f'{path.name}: {link} does not exist'
        if anchor and target.suffix == '.md':
            assert anchor in _anchors(target), f'{path.name}: no heading for {link}'


def test_readme_first_screen_and_size() -> None:
    text = README.read_text(encoding='utf-8')
    first = text.split('<!-- first screen ends here -->')[0]
    assert first.startswith('# tyre_ros\n') and 'scripts/demo' in first and 'scripts/test' in first
    size = len(text.encode())
    assert size <= 25_000, f'README is {size} bytes: move depth to docs/'
