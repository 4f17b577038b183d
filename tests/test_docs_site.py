"""The documentation site's navigation (mkdocs.yml) and the pages under docs/ match; no build.

`mkdocs build --strict` (``.ci/run``) checks links and renders the API pages; this test only catches, in
milliseconds, a nav entry whose page is missing and a new page that was not added to the nav.
"""

from pathlib import Path

import pytest

yaml = pytest.importorskip("yaml")

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def _config() -> dict:
    """Return mkdocs.yml parsed with ``yaml.safe_load`` (the file must stay free of ``!!python`` tags)."""
    return yaml.safe_load((ROOT / "mkdocs.yml").read_text(encoding="utf-8"))


def _nav_pages(entries) -> list[str]:
    """Flatten a mkdocs nav (strings, ``{title: page}`` and ``{title: [entries]}``) to its page paths."""
    pages = []
    for entry in entries:
        if isinstance(entry, str):
            pages.append(entry)
        elif isinstance(entry, dict):
            for value in entry.values():
                pages.extend([value] if isinstance(value, str) else _nav_pages(value))
        else:
            raise TypeError(f"unexpected nav entry {entry!r}")
    return [p for p in pages if not p.startswith(("http://", "https://"))]


def test_config_is_safe_yaml_with_docs_dir_and_nav():
    """mkdocs.yml parses with safe_load, points at docs/ and has a nav without duplicate pages."""
    cfg = _config()
    assert cfg["docs_dir"] == "docs"
    pages = _nav_pages(cfg["nav"])
    assert pages, "empty nav"
    assert len(pages) == len(set(pages)), f"pages listed twice: {sorted(p for p in pages if pages.count(p) > 1)}"


def test_every_nav_page_exists():
    """Every page of the nav is a Markdown file under docs/."""
    missing = [p for p in _nav_pages(_config()["nav"]) if not (DOCS / p).is_file()]
    assert not missing, f"nav pages missing under docs/: {missing}"


def test_every_page_is_in_the_nav():
    """Every Markdown page under docs/ (top level and subfolders) is reachable from the nav."""
    nav = set(_nav_pages(_config()["nav"]))
    pages = {p.relative_to(DOCS).as_posix() for p in DOCS.rglob("*.md") if "results" not in p.relative_to(DOCS).parts}
    assert "index.md" in pages, "docs/index.md (the home page) is missing"
    forgotten = sorted(pages - nav)
    assert not forgotten, f"pages under docs/ that mkdocs.yml's nav does not list: {forgotten}"


def test_relaxhover_api_page_names_every_export():
    """The relaxhover API page (an explicit member list) names every name of ``relaxhover.__all__``."""
    import ast
    import re

    tree = ast.parse((ROOT / "relaxhover" / "__init__.py").read_text(encoding="utf-8"))
    exports = next(
        ast.literal_eval(node.value)
        for node in tree.body
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "__all__" for t in node.targets)
    )
    page = (DOCS / "reference" / "api" / "relaxhover.md").read_text(encoding="utf-8")
    missing = [name for name in exports if not re.search(rf"\b{re.escape(name)}\b", page)]
    assert not missing, f"docs/reference/api/relaxhover.md does not list: {missing}"
