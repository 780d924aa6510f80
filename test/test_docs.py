"""The README is a front door and every relative link in it and in docs/*.md resolves (files and
#anchors, as GitHub renders them); docs/parameters.md is checked in test_parameters.py."""

import re

import pytest

from conftest import REPO

LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
FENCE = re.compile(r"^```.*?^```", re.MULTILINE | re.DOTALL)
DOCUMENTS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]


def anchors(path) -> set[str]:
    """GitHub's heading anchors: lower case, punctuation dropped, spaces to hyphens, repeats numbered."""
    seen, result = {}, set()
    for line in FENCE.sub("", path.read_text()).splitlines():
        match = re.match(r"^#{1,6}\s+(.*?)\s*$", line)
        if not match:
            continue
        slug = re.sub(r"[^\w\- ]", "", match.group(1).lower()).replace(" ", "-")
        count = seen.get(slug, 0)
        seen[slug] = count + 1
        result.add(slug if count == 0 else f"{slug}-{count}")
    return result


def links(path) -> list[str]:
    text = FENCE.sub("", path.read_text())
    text = re.sub(r"`[^`\n]*`", "", text)  # inline code is not a link
    return LINK.findall(text)


def test_anchor_rules_match_githubs():
    path = REPO / "docs" / "lab.md"
    assert {"tugwar-lab", "live-view-in-foxglove", "the-same-experiment-as-separate-processes"} <= anchors(path)


@pytest.mark.parametrize("document", DOCUMENTS, ids=lambda path: path.name)
def test_every_relative_link_resolves(document):
    broken = []
    found = links(document)
    for target in found:
        if re.match(r"^[a-z]+:", target):
            continue  # http(s), mailto: not checked offline
        file_part, _, anchor = target.partition("#")
        linked = (document.parent / file_part).resolve() if file_part else document
        if not linked.exists():
            broken.append(f"{target}: no such file")
        elif anchor and linked.suffix == ".md" and anchor not in anchors(linked):
            broken.append(f"{target}: no heading #{anchor} in {linked.name}")
        elif REPO not in linked.parents and linked != REPO:
            broken.append(f"{target}: outside the repository")
    assert not broken, f"{document.name}: {broken}"
    if document.name == "README.md":
        assert len(found) >= 7


def test_readme_is_a_front_door():
    text = (REPO / "README.md").read_text()
    assert len(text.splitlines()) <= 200
    assert text.count("![") == 1, "one picture"
    assert "bash scripts/lab" in text and "bash scripts/test" in text
    for name in ("model", "lab", "parameters", "recording", "benchmarks", "install", "paper-notes"):
        assert f"(docs/{name}.md)" in text, f"the README does not point to docs/{name}.md"


@pytest.mark.parametrize("document", DOCUMENTS, ids=lambda path: path.name)
def test_no_document_points_outside_the_repository(document):
    assert "shared/" not in document.read_text(), f"{document.name} points at shared/, not in the repository"
