"""README's docs index (the ``docs/`` row of its Layout table) lists every doc in docs/."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def docs_index_links(readme: str) -> set[str]:
    rows = [line for line in readme.splitlines() if line.startswith("| `docs/` |")]
    assert len(rows) == 1, "README.md: expected one '| `docs/` |' row in the Layout table"
    return set(re.findall(r"\]\(docs/([^)#]+\.md)(?:#[^)]*)?\)", rows[0]))


def test_every_doc_is_in_the_readme_index_and_every_link_is_a_doc():
    listed = docs_index_links((ROOT / "README.md").read_text(encoding="utf-8"))
    docs = {p.name for p in (ROOT / "docs").glob("*.md")}
    assert sorted(docs - listed) == [], "docs missing from README's docs index"
    assert sorted(listed - docs) == [], "README's docs index links docs that do not exist"


def test_the_index_reader_takes_links_with_anchors_and_nothing_else():
    row = "| `docs/` | [a](docs/a.md), [b](docs/b.md#part), [c](docs/c.png) |"
    assert docs_index_links(f"# x\n{row}\nsee [d](docs/d.md)\n") == {"a.md", "b.md"}
