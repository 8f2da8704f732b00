"""README and docs/ link only files inside the repository (issue 13, item 4), and the design contract
names the topics the code declares."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from ehm.sim.schedule import PORTS

REPO = Path(__file__).resolve().parents[2]
DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")


@pytest.mark.parametrize("doc", DOCS, ids=[d.name for d in DOCS])
def test_links_point_to_files_inside_the_repository(doc):
    text = doc.read_text()
    assert "../shared" not in text and "/work/" not in text
    for target in LINK.findall(text):
        if re.match(r"[a-z]+://", target):
            continue
        path = (doc.parent / target).resolve()
        assert path.is_relative_to(REPO), f"{doc.name} links {target}, outside the repository"
        assert path.exists(), f"{doc.name} links {target}, which does not exist"


def test_design_contract_names_every_declared_topic():
    text = (REPO / "docs" / "design.md").read_text()
    missing = [p.topic for p in PORTS.values() if p.topic not in text]
    assert not missing, f"docs/design.md does not describe {missing}"


def test_readme_links_the_design_contract():
    assert "](docs/design.md)" in (REPO / "README.md").read_text()
