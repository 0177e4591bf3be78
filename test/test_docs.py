"""The documentation's links resolve, and the README stays a front door.

Every relative link and image in README.md and docs/*.md must name a file (or folder) of
the repository; a ``file.md#anchor`` or ``#anchor`` link must name a heading of that file,
slugged as GitHub renders it (lower case, punctuation dropped, spaces to hyphens, a
repeated heading gets ``-1``, ``-2``, ...). README.md has at most 300 lines. Plain text
parsing: no ROS, milliseconds.
"""

from __future__ import annotations

import re
import sys
import unicodedata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README_MAX_LINES = 300

FENCE = re.compile(r"^\s*(```|~~~)")
HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$")
LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\[\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
INLINE_CODE = re.compile(r"(`+)(?:(?!\1).)+\1")
EXTERNAL = re.compile(r"^[a-zA-Z][a-zA-Z0-9+.-]*:")      # http:, https:, mailto:, ...


def doc_files() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def prose_lines(text: str) -> list[tuple[int, str]]:
    """(line number, line) outside fenced code blocks."""
    out, fenced = [], False
    for number, line in enumerate(text.splitlines(), 1):
        if FENCE.match(line):
            fenced = not fenced
            continue
        if not fenced:
            out.append((number, line))
    return out


def heading_text(raw: str) -> str:
    """A heading's rendered text: links to their text, code and emphasis marks dropped."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", raw)
    text = text.replace("`", "")
    text = re.sub(r"(\*\*|__|\*)", "", text)
    return re.sub(r"<[^>]+>", "", text)


def github_slug(text: str) -> str:
    """GitHub's heading anchor (github-slugger): lower case; letters, digits, marks, ``-``
    and ``_`` kept, other punctuation and symbols dropped; each space becomes ``-``."""
    kept = []
    for char in text.strip().lower():
        category = unicodedata.category(char)
        if char in "-_" or category[0] in "LNM":
            kept.append(char)
        elif char == " ":
            kept.append("-")
    return "".join(kept)


def anchors(path: Path) -> set[str]:
    """Every heading anchor of ``path``, duplicates numbered as GitHub numbers them."""
    seen: dict[str, int] = {}
    result = set()
    for _, line in prose_lines(path.read_text(encoding="utf-8")):
        match = HEADING.match(line)
        if not match:
            continue
        slug = github_slug(heading_text(match.group(2)))
        if slug in seen:
            seen[slug] += 1
            slug = f"{slug}-{seen[slug]}"
        else:
            seen[slug] = 0
        result.add(slug)
    return result


def links(path: Path) -> list[tuple[int, str]]:
    """(line number, target) of every inline link and image outside code."""
    found = []
    for number, line in prose_lines(path.read_text(encoding="utf-8")):
        for match in LINK.finditer(INLINE_CODE.sub("", line)):
            found.append((number, match.group(1)))
    return found


def broken_links(path: Path) -> list[str]:
    problems = []
    for number, target in links(path):
        if EXTERNAL.match(target):
            continue
        file_part, _, anchor = target.partition("#")
        linked = path if not file_part else (path.parent / file_part).resolve()
        where = f"{path.relative_to(ROOT)}:{number}: {target}"
        if not linked.exists():
            problems.append(f"{where}: no such file")
        elif ROOT not in linked.parents and linked != ROOT:
            problems.append(f"{where}: outside the repository")
        elif anchor and linked.suffix == ".md" and anchor not in anchors(linked):
            problems.append(f"{where}: no heading with anchor #{anchor} in {linked.name}")
    return problems


@pytest.mark.parametrize("path", doc_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves(path):
    problems = broken_links(path)
    assert not problems, "\n".join(problems)


def test_readme_is_a_front_door():
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) <= README_MAX_LINES, f"README.md has {len(lines)} lines"


def test_the_checker_catches_broken_links_and_anchors(tmp_path, monkeypatch):
    """The checks above can fail: a missing file or image, a missing anchor and a link out
    of the tree are reported; good links, a repeated heading's anchor and links in code
    or to the web are not."""
    repo = tmp_path / "repo"
    monkeypatch.setattr(sys.modules[__name__], "ROOT", repo)
    (repo / "docs").mkdir(parents=True)
    (tmp_path / "elsewhere.md").write_text("# Elsewhere\n")
    (repo / "docs" / "a.md").write_text("# Title\n\n## Step 2–3: `run` it\n\n## Title\n")
    page = repo / "README.md"
    page.write_text(
        "[ok](docs/a.md) [ok anchor](docs/a.md#step-23-run-it) [dup](docs/a.md#title-1)\n"
        "[missing](docs/b.md) [bad anchor](docs/a.md#step-2-3) [out](../elsewhere.md)\n"
        "![img](docs/missing.png) `[code](docs/none.md)` [web](https://example.org/x)\n"
        "```\n[fenced](docs/none.md)\n```\n[self](#nothing-here)\n")
    problems = [p.split(": ", 1)[1] for p in broken_links(page)]
    assert problems == [
        "docs/b.md: no such file",
        "docs/a.md#step-2-3: no heading with anchor #step-2-3 in a.md",
        "../elsewhere.md: outside the repository",
        "docs/missing.png: no such file",
        "#nothing-here: no heading with anchor #nothing-here in README.md"]


def test_github_slugs():
    assert github_slug(heading_text("ACO (eqs. 2–7)")) == "aco-eqs-27"
    assert github_slug(heading_text("The time model (L_k of eq. 5)")) == \
        "the-time-model-l_k-of-eq-5"
    assert github_slug(heading_text("Replay, report, RViz and `truss-cell run`")) == \
        "replay-report-rviz-and-truss-cell-run"
    assert github_slug(heading_text("Scale: 10 robots, 240 struts")) == "scale-10-robots-240-struts"
    assert github_slug(heading_text("A run's **report**")) == "a-runs-report"
