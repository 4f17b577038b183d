"""The examples run, and the README shows the quickstart as it is in ``examples/``."""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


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
