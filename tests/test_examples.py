"""The examples run, and the README shows the quickstart as it is in ``examples/``."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(script: str, cwd: Path, *args: str) -> subprocess.CompletedProcess:
    """Run ``examples/<script>`` with the Agg backend in ``cwd``; fail with its stderr if it exits non-zero."""
    env = os.environ | {"MPLBACKEND": "Agg"}
    out = subprocess.run([sys.executable, str(ROOT / "examples" / script), *args], cwd=cwd, env=env,
                         capture_output=True, text=True, timeout=600)  # fmt: skip
    assert out.returncode == 0, out.stdout + out.stderr
    return out


def _assert_png(path: Path):
    """``path`` is a non-empty PNG file."""
    assert path.is_file(), f"{path.name} was not written"
    assert path.stat().st_size > 0 and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_readme_shows_the_quickstart_file():
    """The README's Python block is ``examples/quickstart.py`` without its docstring (one source)."""
    code = (ROOT / "examples" / "quickstart.py").read_text().split("\n", 2)[2]
    assert f"```python\n{code}```" in (ROOT / "README.md").read_text()


def test_quickstart_runs(tmp_path):
    """``examples/quickstart.py`` runs and writes its result files (arrays and metadata)."""
    env = os.environ | {"MPLBACKEND": "Agg"}
    out = subprocess.run([sys.executable, str(ROOT / "examples" / "quickstart.py")], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=600)  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "lost: False" in out.stdout  # the double failure is survived (docs/user-guide.md)
    assert (tmp_path / "double.npz").is_file() and (tmp_path / "double.meta.json").is_file()


def test_own_vehicle_runs(tmp_path):
    """``examples/own_vehicle.py`` flies its own vehicle file and writes its figure into the given folder."""
    out = _run("own_vehicle.py", tmp_path, "figures")
    assert "minnie-heavier" in out.stdout and "lost: True" not in out.stdout
    _assert_png(tmp_path / "figures" / "own_vehicle.png")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["figures"]  # the vehicle file went to a temporary folder


@pytest.mark.slow
def test_optimum_delayed_failure_runs(tmp_path):
    """``examples/optimum_delayed_failure.py`` solves the optimum after the delayed third failure and plots it."""
    out = _run("optimum_delayed_failure.py", tmp_path)
    assert "re-simulation passed" in out.stdout
    _assert_png(tmp_path / "optimum_delayed_failure.png")


def test_small_sweep_runs(tmp_path):
    """``examples/small_sweep.py`` runs its 8-cell sweep on two workers and writes the heat map."""
    out = _run("small_sweep.py", tmp_path)
    assert "8 cells x 1 sample = 8 runs" in out.stdout
    _assert_png(tmp_path / "small_sweep.png")


def test_export_c_runs(tmp_path):
    """``examples/export_c.py`` exports, builds and calls the C step (skipped where gcc or make is missing)."""
    out = _run("export_c.py", tmp_path)
    if out.stdout.startswith("skipped:"):
        pytest.skip(out.stdout.strip())
    assert "all outputs match" in out.stdout  # make check; the script itself exits 1 above 1e-12
    _assert_png(tmp_path / "export_c.png")
