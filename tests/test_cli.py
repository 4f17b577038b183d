"""CLI frame and the equilibrium subcommand: JSON schema, exit codes, one-line errors."""

import json
import subprocess
import sys

import pytest

from relaxhover.cli import main

KEYS = {
    "vehicle": str, "failed": list, "gyro_sign": str, "objective": str, "exists": bool, "feasible": bool,
    "omega_body": list, "spin_rate": float, "thrust_axis_body": list, "tilt_deg": float, "rotor_speed": list,
    "thrust": list, "duty": list, "power": float, "residual": float,
}  # fmt: skip


def run_cli(capsys, *argv):
    """Run the CLI in-process; return (exit code, stdout, stderr)."""
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_equilibrium_json_keys_and_types(capsys):
    """``equilibrium --json`` prints exactly the documented keys with their types."""
    code, out, err = run_cli(capsys, "equilibrium", "--failed", "2,3,4", "--json")
    assert code == 0, err
    obj = json.loads(out)
    assert set(obj) == set(KEYS)
    for k, t in KEYS.items():
        assert isinstance(obj[k], t), k
    assert obj["failed"] == [2, 3, 4] and obj["vehicle"] == "minnie" and obj["gyro_sign"] == "physical"
    assert len(obj["omega_body"]) == 3 and len(obj["rotor_speed"]) == 4 and obj["rotor_speed"][1] == 0.0


def test_equilibrium_all_json_and_table(capsys):
    """``equilibrium --all`` covers every failure set, as JSON and as a table."""
    code, out, _ = run_cli(capsys, "equilibrium", "--all", "--json", "--gyro-sign", "paper", "--damping", "0.0019")
    assert code == 0
    objs = json.loads(out)
    assert len(objs) == 15 and all(set(o) == set(KEYS) for o in objs)
    assert all(o["gyro_sign"] == "paper" for o in objs)
    code, out, _ = run_cli(capsys, "equilibrium", "--failed", "2,4", "--thrust-ratio", "1/3=1.05")
    assert code == 0 and "2,4" in out and "residual" in out


@pytest.mark.parametrize(
    "argv",
    [
        ["equilibrium", "--failed", "5"],
        ["equilibrium", "--failed", "2,2"],
        ["equilibrium", "--failed", "1,2,3,4"],
        ["equilibrium", "--failed", "x"],
        ["equilibrium", "--vehicle", "does-not-exist.toml"],
        ["equilibrium", "--damping", "-1"],
        ["equilibrium", "--failed", "2,4", "--thrust-ratio", "2/1=1"],
        ["equilibrium", "--failed", "2,4", "--thrust-ratio", "1/3"],
        ["equilibrium", "--objective", "fastest"],
        ["equilibrium", "--all", "--failed", "2"],
    ],
)
def test_bad_input_exit_2_one_line(capsys, argv):
    """Bad input: exit 2 and one error line, no traceback."""
    with pytest.raises(SystemExit) as exc_info:  # argparse errors exit directly
        code = main(argv)
        raise SystemExit(code)
    assert exc_info.value.code == 2
    _, err = capsys.readouterr()
    assert len(err.strip().splitlines()) == 1 and "error" in err


def test_malformed_toml_through_subprocess_has_no_traceback(tmp_path):
    """A malformed vehicle file through a real subprocess: one line, exit 2, no traceback."""
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 'x'\nmass = [\n")
    proc = subprocess.run(
        [sys.executable, "-m", "relaxhover", "equilibrium", "--vehicle", str(bad)], capture_output=True, text=True
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert "bad.toml" in proc.stderr


def test_equilibrium_table_separates_the_columns_for_six_rotors(hexarotor):
    """The equilibrium table keeps every rotor speed and duty a separate field for any rotor count."""
    import numpy as np

    from relaxhover.cli.equilibrium import format_table
    from relaxhover.equilibrium import solve_equilibrium

    eq = solve_equilibrium(hexarotor, failed=(1,))
    row = format_table(hexarotor, [eq], "physical").splitlines()[2].split()
    i = next(k for k, tok in enumerate(row) if tok.endswith("d"))  # the tilt, e.g. "5.2d"; then the rotors
    speeds, duties = row[i + 1 : i + 7], row[i + 7 : i + 13]
    np.testing.assert_allclose([float(v) for v in speeds], eq.rotor_speed, atol=0.5)  # printed to 1 rad/s
    np.testing.assert_allclose([float(v) for v in duties], eq.duty, atol=5e-4)  # printed to 3 decimals
    assert row[i + 13].endswith("W")  # the power column follows


def test_result_files_get_the_umask_permissions(tmp_path):
    """Atomically written outputs are readable like plainly created files (0o666 minus the umask)."""
    import os
    import stat

    from relaxhover.io import atomic_write_bytes

    plain = tmp_path / "plain.bin"
    plain.write_bytes(b"x")
    out = atomic_write_bytes(tmp_path / "out.bin", b"x")
    assert stat.S_IMODE(os.stat(out).st_mode) == stat.S_IMODE(os.stat(plain).st_mode)


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "--duration", "1", "--out", "{bad}/x.npz"],
        ["simulate", "--duration", "1", "--plot", "{bad}/x.png"],
        ["ocp", "--quick", "--gyro-sign", "paper", "--out", "{bad}/x.npz"],
        ["ocp", "--quick", "--gyro-sign", "paper", "--plot", "{bad}/x.png"],
        ["report", "--quick", "--out", "{bad}/rep"],
        ["gains", "--plots", "{bad}/figs"],
        ["stability", "--failed", "2,4", "--plot", "{bad}/x.png"],
        ["sweep", "--vary", "delay=0:1:2", "--out", "{bad}/sweep"],
        ["export-controller", "--out", "{bad}/export"],
    ],
)
def test_unwritable_output_fails_before_any_work(capsys, tmp_path, argv):
    """An output path that cannot be created: exit 2 and one line, before the subcommand runs.

    The path lies under a regular file, which no user (root included) can create a folder in; the
    check runs before any solve, so each case takes milliseconds.
    """
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    argv = [a.replace("{bad}", str(blocker)) for a in argv]
    code, out, err = run_cli(capsys, *argv)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "error" in lines[0] and str(blocker) in lines[0]
    assert out == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file"]
