"""The user guide's generated command-line output (tools/docgen/pages/guide.py): what the render keeps and drops."""

import json
import re
import subprocess
import sys

import pytest

from tools.docgen import ROOT, registry, render
from tools.docgen.pages.guide import (
    API_CODE,
    HEXA,
    api_block,
    clean_output,
    cli_block,
    equilibrium_json,
    equilibrium_reading,
    failed_command_block,
    first_optimum_delay,
    ocp_loss,
    report_lines,
    shown_command,
)

FRAGMENTS, SOURCES = registry()


def test_machine_dependent_lines_and_temporary_folders_are_dropped():
    out = (
        "relaxhover simulate: minnie\n"
        "  outcome: recovered\n"
        "  run time 0.01 s (807x real time), build 0.09 s, jit\n"
        "  wrote /tmp/tmpab_12/fig7.npz\n"
        "plots written to /var/folders/ab/T/tmpq/gainplots\n"
    )
    assert clean_output(out) == (
        "relaxhover simulate: minnie\n  outcome: recovered\n  wrote fig7.npz\nplots written to gainplots\n"
    )
    ocp = "max altitude loss 3.94 +- 0.11 m over 6 s; Solve_Succeeded in 60 it, 10.0 s; stored"
    assert clean_output(ocp) == "max altitude loss 3.94 +- 0.11 m over 6 s; Solve_Succeeded in 60 it; stored"
    assert ocp_loss(ocp) == "3.94 +- 0.11 m"


def test_a_block_shows_the_command_as_typed_and_its_output():
    cmd = f"relaxhover simulate --vehicle {HEXA} --out {{tmp}}/run.npz"
    assert shown_command(cmd) == "relaxhover simulate --vehicle hexa.toml --out run.npz"
    block = cli_block(cmd, "relaxhover gains")("a\n  run time 1 s\nwrote /tmp/t/run.npz\n", "b\n")
    assert block == (
        "```\n$ relaxhover simulate --vehicle hexa.toml --out run.npz\na\nwrote run.npz\n\n$ relaxhover gains\nb\n```"
    )


def test_a_failing_command_shows_its_exit_code_and_a_passing_one_is_refused():
    render_failed = failed_command_block("relaxhover ocp --quick")
    assert render_failed("relaxhover ocp: solver failed: x\nexit code 1\n") == (
        "```\n$ relaxhover ocp --quick\nrelaxhover ocp: solver failed: x\n$ echo $?\n1\n```"
    )
    with pytest.raises(ValueError, match="expected a failing command"):
        render_failed("all good\nexit code 0\n")


def _equilibrium():
    return {
        "vehicle": "minnie",
        "failed": [2, 3, 4],
        "exists": True,
        "omega_body": [3.0, -4.0, -12.0],
        "spin_rate": 13.0,
        "tilt_deg": 22.61986494804043,
        "rotor_speed": [2000.4, 0.0, 0.0, 0.0],
        "duty": [0.625, 0.0, 0.0, 0.0],
        "power": 80.04,
        "residual": 1.23456e-13,
    }


def test_equilibrium_reading_and_json_view():
    assert equilibrium_reading(_equilibrium()) == (
        "13.00 rad/s (r = -12.00 rad/s), its thrust axis tilted 22.6 deg from the body z axis, rotor 1 at "
        "2000 rad/s and 62.5 % duty, using 80.0 W of aerodynamic power"
    )
    view = equilibrium_json(_equilibrium())
    assert '  "omega_body": [3.0, -4.0, -12.0],' in view and '  "tilt_deg": 22.62,' in view
    assert '  "residual": 1.235e-13\n}' in view and view.startswith("```\n$ relaxhover equilibrium")


def test_report_lines_are_what_relaxhover_report_prints(tmp_path, monkeypatch, capsys):
    """The rendered lines equal the command's own last lines for the stored summary (no duplicate drifts)."""
    import analysis.report.build
    from relaxhover.cli import main

    summary = SOURCES["report.summary"].load()
    monkeypatch.setattr(analysis.report.build, "run_report", lambda cfg: summary)
    assert main(["report", "--out", str(tmp_path / "rep")]) == 0
    printed = capsys.readouterr().out
    lines = report_lines(summary).split("\n")
    assert lines[:3] == ["```", "$ relaxhover report --out rep", "..."] and lines[-1] == "```"
    assert "\n".join(lines[3:-1]) + "\n" == printed


def test_first_optimum_delay():
    sw = {"delay_sweep_modes": {"physical": {"brake": {"optimal_bracket": {"optimum_from": 1.5}}}}}
    assert first_optimum_delay(sw) == "1.5 s"
    sw["delay_sweep_modes"]["physical"]["brake"]["optimal_bracket"] = {"optimum_from": None}
    with pytest.raises(ValueError):
        first_optimum_delay(sw)


def test_the_hexarotor_file_of_the_guide_is_the_one_the_commands_read():
    guide = (ROOT / "docs" / "user-guide.md").read_text()
    blocks = re.findall(r"```toml\n(.*?)```", guide, re.S)
    assert (ROOT / HEXA).read_text() in blocks


def test_api_block_renders_the_code_and_its_output():
    eq = {"exists": True, "spin_rate": 39.1009, "rotor_speed": [1424.8, 0.0, 1396.8, 0.0]}
    block = api_block(eq, {"summary": {"max_altitude_loss": 0.39687, "lost": False}})
    assert block.startswith(f"```python\n{API_CODE}```\n\n```\nTrue 39.10 rad/s [1425.    0. 1397.    0.]\n")
    assert block.endswith("SimulationResult 0.397 m False\n```")


@pytest.mark.slow
def test_the_python_example_prints_what_the_guide_shows(tmp_path):
    """Run the guide's Python block: its output is the generated output block (rendered from the CLI's JSON)."""
    text = render(FRAGMENTS["guide.api"], SOURCES)
    shown = text.split("```\n\n```\n", 1)[1].rsplit("```", 1)[0]
    out = subprocess.run([sys.executable, "-c", API_CODE], cwd=tmp_path, capture_output=True, text=True, check=True)
    assert out.stdout == shown


def test_the_stored_json_sources_parse():
    for name in ("guide.eq_234_json", "guide.api_eq", "guide.api_sim"):
        assert isinstance(json.loads((ROOT / SOURCES[name].path).read_text()), dict)
