"""research/ scripts use the public API only, so a refactor of the package cannot break them silently.

The scripts are exploratory (not installed, not run here: each takes minutes). Every name they import from
``relaxhover``, ``ocp`` or ``analysis`` must exist and be public (listed in its module's ``__all__``); a
rename or a removal fails here instead of at the next research run.
"""

import ast
import importlib
from pathlib import Path

import pytest

RESEARCH = Path(__file__).resolve().parents[1] / "research"
SCRIPTS = sorted(RESEARCH.rglob("*.py"))
PACKAGES = ("relaxhover", "ocp", "analysis")


def _imports(path):
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] in PACKAGES:
            for alias in node.names:
                yield node.module, alias.name
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] in PACKAGES:
                    yield alias.name, None


def test_there_are_research_scripts():
    assert SCRIPTS


@pytest.mark.parametrize("path", SCRIPTS, ids=lambda p: str(p.relative_to(RESEARCH)))
def test_a_research_script_imports_public_names_only(path):
    for module, name in _imports(path):
        mod = importlib.import_module(module)
        if name is None:
            continue
        if hasattr(mod, "__path__") and importlib.util.find_spec(f"{module}.{name}") is not None:
            continue  # a submodule
        assert hasattr(mod, name), f"{path.name}: {module}.{name} does not exist"
        assert name in getattr(mod, "__all__", ()), f"{path.name}: {module}.{name} is not public (__all__)"
