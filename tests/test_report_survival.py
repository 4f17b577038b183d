"""Tests of the survivability section of the report (tiny studies, in-process executor)."""

import numpy as np

from analysis.report.survival import SurvivalConfig, survival_section
from analysis.survival.executors import SerialExecutor
from analysis.survival.results import read_csv

_CFG = SurvivalConfig(
    delays=(0.5, 1.0), dampings=(0.0019, 0.003), samples=2, uncertainty={"mass": 0.05}, duration=3.0, jit=False
)


def test_section_files_tables_and_cache(tmp_path):
    sec = survival_section(tmp_path, config=_CFG, executor=SerialExecutor())
    assert sec.figures == ["figures/survival_maps.png", "figures/survival_montecarlo.png"]
    for f in sec.figures:
        assert (tmp_path / f).stat().st_size > 1000
    assert sec.summary["computed"] == {"map": True, "montecarlo": True}
    assert sec.markdown.startswith("## Survivability")
    # the tables of the section are the sweep's run table: 2 gyros x 2 signs x 2 dampings x 2 delays
    cols = read_csv(tmp_path / "survival" / "map" / "sweep.csv")
    assert cols["run"].size == 16
    for key, tab in sec.summary["map"]["survived_by_cell"].items():
        sign, gyro = key.split("/")
        sel = (cols["gyro_sign"] == sign) & (np.isinf(cols["gyro_range"]) == (gyro == "ideal"))
        for i, gam in enumerate(_CFG.dampings):
            for j, d in enumerate(_CFG.delays):
                row = sel & (cols["damping_x"] == gam) & (cols["delay"] == d)
                assert row.sum() == 1
                assert tab["survived"][i][j] == int(not cols["lost"][row][0])
    mc = read_csv(tmp_path / "survival" / "montecarlo" / "sweep.csv")
    for sign, c in sec.summary["montecarlo"].items():
        sel = mc["gyro_sign"] == sign
        assert c["runs"] == 2 and c["survived"] == int(np.sum(~mc["lost"][sel]))
    # unchanged plan and code: reused, same section
    again = survival_section(tmp_path, config=_CFG, executor=SerialExecutor())
    assert again.summary["computed"] == {"map": False, "montecarlo": False}
    assert again.markdown == sec.markdown
