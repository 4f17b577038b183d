"""The README block copied from a report: extraction, replacement between markers, bad input."""

import json

import pytest

from analysis.report_readme import BEGIN, END, main, readme_block, replace_block, update_readme
from relaxhover.errors import InputError

REPORT_MD = """# relaxhover report: minnie

Intro.

## Headline

- **physical** gyro sign: no optimum found.
- **paper** gyro sign: **optimum 3.94 m**.

| gyro sign | passive INDI/WLS [s] |
|---|---|
| paper | 1.00 |

## Metrics per scenario

| scenario | gyro sign |
|---|---|
| fig7 | paper |

Definitions: *x*: y

## Figures
"""


@pytest.fixture
def report_dir(tmp_path):
    d = tmp_path / "rep"
    d.mkdir()
    (d / "report.md").write_text(REPORT_MD)
    opts = {"vehicle": "minnie", "quick": False, "damping": 0.0019, "delays": [0.0, 0.5, 1.0]}
    (d / "summary.json").write_text(json.dumps({"options": opts, "versions": {"relaxhover": "9.9", "casadi": "3.8.2"}}))
    return d


def test_block_holds_headline_tables_and_provenance(report_dir):
    block = readme_block(report_dir)
    assert "- **paper** gyro sign: **optimum 3.94 m**." in block
    assert "| paper | 1.00 |" in block  # the survival table inside the headline section
    assert "| fig7 | paper |" in block  # the metrics table, without the definitions after it
    assert "Definitions" not in block and "## Figures" not in block
    assert "the full sweep" in block and "delays 0, 0.5, 1 s" in block and "relaxhover 9.9" in block


def test_replace_keeps_everything_outside_the_markers(report_dir, tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text(f"top\n{BEGIN}\nold numbers\n{END}\nbottom\n")
    assert update_readme(report_dir, readme) is True
    text = readme.read_text()
    assert text.startswith(f"top\n{BEGIN}\n") and text.endswith(f"{END}\nbottom\n")
    assert "old numbers" not in text and "optimum 3.94 m" in text
    assert update_readme(report_dir, readme) is False  # idempotent


@pytest.mark.parametrize("text", ["no markers\n", f"{END}\n{BEGIN}\n", f"{BEGIN}\n{BEGIN}\n{END}\n"])
def test_bad_markers_are_input_errors(text):
    with pytest.raises(InputError):
        replace_block(text, "x\n")


def test_cli_bad_report_folder_exits_2_with_one_line(tmp_path, capsys):
    readme = tmp_path / "README.md"
    readme.write_text(f"{BEGIN}\n{END}\n")
    assert main([str(tmp_path / "missing"), str(readme)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("report_readme:")
    assert readme.read_text() == f"{BEGIN}\n{END}\n"  # untouched


def test_project_readme_has_the_markers():
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    assert text.count(BEGIN) == 1 and text.count(END) == 1


def _scratch_meta(tmp_path, from_scratch=True):
    meta = {
        "from_scratch": from_scratch, "vehicle": "minnie", "failed": [2, 3, 4], "gyro_sign": "paper",
        "damping": [0.0019] * 3, "quick": True, "failure_mode": "brake", "starts": 3, "starts_converged": 2,
        "accuracy": {"loss_text": "4.2 +- 1.3 m", "digits": 1},
        "initialization": {"starts": [{"max_altitude_loss": 5.4}, {"max_altitude_loss": None},
                                      {"max_altitude_loss": 4.196}]},
        "versions": {"relaxhover": "9.9", "casadi": "3.8.2"},
    }  # fmt: skip
    path = tmp_path / "hover.meta.json"
    path.write_text(json.dumps(meta))
    return path


def test_scratch_block_states_the_command_and_every_start(tmp_path):
    from analysis.report_readme import scratch_block

    block = scratch_block(_scratch_meta(tmp_path))
    assert "`relaxhover ocp --gyro-sign paper --damping 0.0019 --quick --from-scratch --starts 3`" in block
    assert "best of 3 deterministic starts **4.2 +- 1.3 m**" in block
    assert "start losses 5.4, -, 4.2 m; 2 converged" in block
    with pytest.raises(InputError, match="not a from-scratch run"):
        scratch_block(_scratch_meta(tmp_path, from_scratch=False))


def test_update_fills_both_blocks(report_dir, tmp_path):
    from analysis.report_readme import BEGIN_SCRATCH, END_SCRATCH

    readme = tmp_path / "README.md"
    readme.write_text(f"top\n{BEGIN}\nold\n{END}\nmiddle\n{BEGIN_SCRATCH}\nold\n{END_SCRATCH}\nend\n")
    assert update_readme(report_dir, readme, _scratch_meta(tmp_path))
    text = readme.read_text()
    assert "old" not in text and "best of 3 deterministic starts" in text and "optimum 3.94 m" in text
    assert text.startswith("top\n") and "\nmiddle\n" in text and text.endswith("end\n")
