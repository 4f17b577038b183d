"""Tests of analysis.spinup.evidence through ``relaxhover spinup-evidence``: input errors and the written files."""

import pytest

from analysis.spinup.family import FAMILY_TOL, SpinFamily


@pytest.mark.parametrize(
    "argv",
    [
        ["spinup-evidence", "--failed", "2,3"],
        ["spinup-evidence", "--failed", "2,3,9"],
        ["spinup-evidence", "--damping", "-1"],
        ["spinup-evidence", "--gyro-sign", "other"],
    ],
)
def test_cli_bad_input_exit_2_one_line(capsys, argv, tmp_path):
    from relaxhover.cli import main

    with pytest.raises(SystemExit) as exc_info:
        raise SystemExit(main([*argv, "--out", str(tmp_path / "ev")]))
    assert exc_info.value.code == 2
    _, err = capsys.readouterr()
    assert len(err.strip().splitlines()) == 1 and "error" in err
    assert not (tmp_path / "ev").exists()  # nothing written before the input is checked


def test_cli_out_is_a_file(capsys, tmp_path):
    from relaxhover.cli import main

    f = tmp_path / "file"
    f.write_text("x")
    assert main(["spinup-evidence", "--out", str(f)]) == 2
    assert "--out" in capsys.readouterr().err


@pytest.mark.slow
def test_cli_quick_writes_everything(capsys, tmp_path):
    from relaxhover.cli import main

    out = tmp_path / "ev"
    assert main(["spinup-evidence", "--quick", "--damping", "1e-3", "--out", str(out)]) == 0
    names = {p.name for p in out.iterdir()}
    for stem in ("spin_family", "spin_basins", "reachable_yaw"):
        assert {f"{stem}.npz", f"{stem}.meta.json", f"{stem}.png"} <= names
    assert {"summary.md", "summary.json"} <= names
    assert not [n for n in names if n.startswith(".spinup-")]  # the temporary folder is gone
    fam = SpinFamily.from_npz(out / "spin_family.npz")
    assert fam.residual.max() < FAMILY_TOL
