"""The documentation against the tree: the top-level README's length, its command table and map of
the code, and every relative link of every README."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from app.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
MAX_README_LINES = 200
"""The top-level README's length limit [lines]: everything else lives beside its code."""
MAPPED_TOP_FOLDERS = ("static", "data", "tests")
"""Folders the map must name besides the packages under app/ and controllers/."""
FOLDER = re.compile(r"`((?:[\w.-]+/)+)`")
"""A folder as the map names it: a backticked path ending in '/'."""
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
"""A Markdown link or image and its target."""


def section(text: str, title: str) -> str:
    """The body of the level-2 section ``## title`` (up to the next level-2 heading)."""
    match = re.search(rf"^## {re.escape(title)}\n(.*?)(?=^## |\Z)", text, flags=re.M | re.S)
    assert match, f"no section '## {title}'"
    return match.group(1)


def map_mismatches(map_text: str, root: Path) -> tuple[list[str], list[str]]:
    """(folders the map names that do not exist, folders that must be in the map and are not).

    Must be in the map: every package folder (one with ``__init__.py``) under ``app/`` and
    ``controllers/``, and the top folders of ``MAPPED_TOP_FOLDERS``."""
    named = set(FOLDER.findall(map_text))
    missing = sorted(folder for folder in named if not (root / folder).is_dir())
    required = {f"{name}/" for name in MAPPED_TOP_FOLDERS if (root / name).is_dir()}
    for top in ("app", "controllers"):
        for init in (root / top).rglob("__init__.py"):
            required.add(init.parent.relative_to(root).as_posix() + "/")
    unmapped = sorted(required - named)
    return missing, unmapped


def broken_links(markdown: Path) -> list[str]:
    """The relative link and image targets of one Markdown file that name no file or folder."""
    broken = []
    for target in LINK.findall(markdown.read_text()):
        if re.match(r"[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
            continue  # a URL (http:, mailto:) or an anchor on the same page
        path = target.split("#", 1)[0]
        if not (markdown.parent / path).exists():
            broken.append(target)
    return broken


def readmes() -> list[Path]:
    """Every README of the project (the top-level one and those beside the code)."""
    found = [README]
    for top in ("app", "controllers", "static", "tests"):
        found += sorted((ROOT / top).rglob("README.md"))
    return found


def commands() -> list[str]:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    return list(sub.choices)


def test_the_readme_is_at_most_200_lines():
    lines = README.read_text().splitlines()
    assert len(lines) <= MAX_README_LINES, f"README.md has {len(lines)} lines, at most {MAX_README_LINES}"


def test_the_command_table_has_one_line_per_command():
    rows = re.findall(r"^\| `racelab ([\w-]+)` \|", section(README.read_text(), "Commands"), flags=re.M)
    assert sorted(rows) == sorted(commands())


def test_the_map_of_the_code_matches_the_tree():
    missing, unmapped = map_mismatches(section(README.read_text(), "Map of the code"), ROOT)
    assert not missing, f"the map names folders that do not exist: {missing}"
    assert not unmapped, f"package folders missing from the map: {unmapped}"


def test_the_map_check_finds_a_missing_and_an_unmapped_folder(tmp_path):
    for package in ("app/race", "app/server/routers", "controllers"):
        (tmp_path / package).mkdir(parents=True)
        (tmp_path / package / "__init__.py").write_text("")
    (tmp_path / "app" / "inputs" / "devices").mkdir(parents=True)  # a folder, no package
    (tmp_path / "static").mkdir()
    text = "- `controllers/`: the core\n- `app/race/`, `app/viz/`: gone\n- `static/` and `tests/`\n"
    missing, unmapped = map_mismatches(text, tmp_path)
    assert missing == ["app/viz/", "tests/"]
    assert unmapped == ["app/server/routers/"]  # data/ and tests/ are not in this tree
    assert map_mismatches(text + "`app/server/routers/` `app/viz/`", tmp_path)[1] == []


@pytest.mark.parametrize("markdown", readmes(), ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_relative_link_of_a_readme_resolves(markdown):
    assert broken_links(markdown) == []


def test_the_link_check_finds_a_broken_link(tmp_path):
    (tmp_path / "app").mkdir()
    (tmp_path / "app" / "README.md").write_text("x")
    page = tmp_path / "README.md"
    page.write_text(
        "[ok](app/README.md#anchor) ![fig](data/fig.png) [web](https://example.org) [here](#top)\n"
        "[gone](app/missing.md) [folder](app/)\n"
    )
    assert broken_links(page) == ["data/fig.png", "app/missing.md"]
