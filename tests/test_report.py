"""The comparison report: files, summary vs npz, HTML figure references, serial == parallel, failures."""

import json
import math
import shutil

import numpy as np
import pytest

import ocp
from analysis.report.build import ReportConfig, run_report
from analysis.report.summary import altitude_loss_after, settle_time
from relaxhover.cli import main
from relaxhover.io import load_npz
from relaxhover.simulate import SimulationResult

# A small but complete configuration: one gyro sign, two delays (0: simultaneous, 1 s: Fig. 7)
SMALL = dict(quick=True, gyro_signs=("paper",), delays=(0.0, 1.0), gammas=(5e-4, 1e-3, 2e-3, 4e-3), quiet=True)

pytestmark = pytest.mark.slow


def numbers(obj):
    """All numbers/booleans of a summary except timings and paths, in a canonical order."""
    if isinstance(obj, dict):
        return {k: numbers(v) for k, v in obj.items() if k not in ("timing", "versions", "wall_time_s")}
    if isinstance(obj, list):
        return [numbers(v) for v in obj]
    return obj


@pytest.fixture(scope="module")
def serial_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("rep_serial")
    summary = run_report(ReportConfig(out=str(out), workers=1, **SMALL))
    return out, summary


def test_files_exist_and_html_references_figures(serial_report):
    out, summary = serial_report
    for name in ("report.md", "report.html", "summary.json"):
        assert (out / name).is_file()
    assert summary["figures"], "no figures"
    html = (out / "report.html").read_text()
    md = (out / "report.md").read_text()
    for fig in summary["figures"]:
        assert (out / fig).is_file() and (out / fig).stat().st_size > 1000
        assert fig in html and fig in md
    for rel in summary["files"].values():
        assert (out / rel).is_file()
    assert not list(out.rglob("*.tmp"))


def test_html_page_renders_lists_emphasis_tables_and_captions(serial_report):
    from test_report_render import HtmlOutline, assert_no_raw_markdown

    out, summary = serial_report
    page = HtmlOutline((out / "report.html").read_text())
    headline = page.lists_after["Headline"]
    assert [h.split()[0] for h in headline] == list(summary["delay_sweep"])  # one item per gyro sign
    assert all(" gyro sign (failure mode brake): simultaneous triple failure: passive " in h for h in headline)
    assert all("best possible response: " in h for h in headline)
    assert set(summary["delay_sweep"]) <= set(page.strong)
    assert set(summary["definitions"]) <= set(page.em)
    assert page.tables >= 4  # survival, metrics, equilibria, delay sweep (and the survivability maps)
    assert_no_raw_markdown(page)
    embedded = [img for img in page.images if img["src"].startswith("data:image/png;base64,")]
    assert sorted(img["title"] for img in embedded) == sorted(summary["figures"])
    for fig in summary["figures"]:
        assert fig in page.links
    for cap in page.captions:  # every figure says what it shows, then links its file
        text, _, link = cap.rpartition(" (")
        assert len(text.split()) >= 12 and link.startswith("figures/"), cap


def test_summary_equals_numbers_recomputed_from_npz(serial_report):
    out, _ = serial_report
    summary = json.loads((out / "summary.json").read_text())
    t1 = summary["options"]["first_failure_s"]
    for g, sw in summary["delay_sweep"].items():
        for d, p_loss, o_loss in zip(sw["delay"], sw["passive_loss_after_third"], sw["optimal_loss"], strict=True):
            sim = SimulationResult.from_npz(out / f"results/delay_{d:.2f}_{g}.npz")
            i0 = int(np.argmin(np.abs(sim.t - (t1 + d))))
            z = sim.position_ned[i0:, 2]
            expect = max(0.0, float(np.max(z - z[0])))
            np.testing.assert_allclose(p_loss, expect, rtol=1e-12)  # same arithmetic on the same floats
            if not summary["ocp"][g][f"{d:.2f}"]["converged"]:  # an honest "no optimum found" entry
                _, meta = load_npz(out / f"results/ocp_{d:.2f}_{g}.npz")
                assert meta["converged"] is False and meta["error"] and o_loss is None
                continue
            opt = ocp.OcpResult.from_npz(out / f"results/ocp_{d:.2f}_{g}.npz")
            zo = opt.arrays()["position_ned"][:, 2]
            np.testing.assert_allclose(o_loss, max(0.0, float(np.max(zo - zo[0]))), rtol=1e-12)
        triple = next(r for r in summary["metrics_table"] if r["scenario"] == "triple" and r["gyro_sign"] == g)
        assert triple["optimal_loss"] == sw["optimal_loss"][0]
        sim = SimulationResult.from_npz(out / f"results/sim_triple_{g}.npz")
        peak = np.degrees(np.max(np.abs(sim.omega_body), axis=0))
        np.testing.assert_allclose(triple["passive_peak_rates_deg_s"], peak, rtol=1e-12)


def test_serial_and_parallel_give_identical_numbers(serial_report, tmp_path):
    """Workers recompute every equilibrium, sweep and closed-loop run; the (slow) OCP results are seeded
    from the serial run's cache (same keys), so this compares the parallel execution of all other tasks."""
    out_serial, serial = serial_report
    par = tmp_path / "par"
    (par / ".cache").mkdir(parents=True)
    for name, key in serial["cache_keys"].items():
        if name.startswith("ocp_"):
            for suffix in (".npz", ".meta.json"):
                shutil.copy(out_serial / ".cache" / f"{key}{suffix}", par / ".cache" / f"{key}{suffix}")
    parallel = run_report(ReportConfig(out=str(par), workers=2, **SMALL))
    computed = {k: v["computed"] for k, v in parallel["timing"]["stages"].items()}
    assert computed["ocp"] == 0 and computed["passive"] > 0 and computed["equilibria"] > 0
    assert json.dumps(numbers(parallel), sort_keys=True) == json.dumps(numbers(serial), sort_keys=True)


def test_failed_worker_leaves_previous_report_intact(serial_report, monkeypatch, capsys):
    out, _ = serial_report
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file() and ".cache" not in p.parts}
    monkeypatch.setenv("RELAXHOVER_FAIL_TASK_KIND", "ocp")
    # the default quick settings need new OCP tasks, which the injected fault makes fail in the worker
    argv = ["report", "--out", str(out), "--quick", "--workers", "2", "--quiet"]
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 1
    assert len(err.strip().splitlines()) == 1 and "injected failure" in err
    after = {p: p.read_bytes() for p in out.rglob("*") if p.is_file() and ".cache" not in p.parts}
    assert after == before


def test_metric_helpers_closed_form():
    t = np.linspace(0, 2, 201)
    z = np.where(t < 1, 0.0, (t - 1) ** 2)  # sinks 1 m after t = 1
    assert altitude_loss_after(t, z, 1.0) == pytest.approx(1.0)
    omega = np.zeros((t.size, 3))
    omega[:, 2] = np.where(t < 1.5, 10.0, 50.0)
    assert settle_time(t, omega, np.zeros(t.size), 1.0, 50.0) == pytest.approx(0.5)
    assert settle_time(t, omega, np.zeros(t.size), 1.0, 20.0) is None
    assert math.isinf(altitude_loss_after(t, np.full(t.size, np.nan), 1.0))


def test_simultaneous_benchmark_overlay_for_the_paper_sign(serial_report):
    """The simultaneous triple failure (delay 0) has a converged optimum for the paper sign (the bundled
    warm start, found by the pulse strategy); the report overlays it with the passive run and the metrics
    row carries both losses and their ratio."""
    out, summary = serial_report
    entry = summary["ocp"]["paper"]["0.00"]
    assert entry["converged"], entry.get("error")
    assert "figures/ocp_vs_passive_paper.png" in summary["figures"]
    row = next(r for r in summary["metrics_table"] if r["gyro_sign"] == "paper" and r["scenario"] == "triple")
    assert row["optimal_loss"] == pytest.approx(entry["max_altitude_loss"])
    passive = row["passive_loss_after_last_failure"]
    assert 0 < row["optimal_loss"] < passive
    assert row["ratio"] == pytest.approx(passive / row["optimal_loss"])


def test_delay_sweep_has_lqr_and_optimal_survival_columns(serial_report):
    """Every delay has a failure-aware LQR run next to the passive and the optimal one, and the headline gives
    each controller's smallest survived delay (None where it survives none of the sweep)."""
    out, summary = serial_report
    sw = summary["delay_sweep"]["paper"]
    assert len(sw["lqr_lost"]) == len(sw["lqr_loss_after_third"]) == len(sw["delay"])
    ok_opt = [d for d, o in zip(sw["delay"], sw["optimal_loss"], strict=True) if o is not None]
    assert sw["smallest_survived_delay_optimal"] == (min(ok_opt) if ok_opt else None)
    ok_lqr = [d for d, lost in zip(sw["delay"], sw["lqr_lost"], strict=True) if not lost]
    assert sw["smallest_survived_delay_lqr"] == (min(ok_lqr) if ok_lqr else None)
    assert "failure-aware LQR" in (out / "report.md").read_text()


def test_summary_json_keys_are_documented(serial_report):
    """Every key the small report writes has its row in docs/reference/summary-json.md, with its type."""
    from tools.summary_schema import check

    out, _ = serial_report
    assert check(json.loads((out / "summary.json").read_text()), complete=False) == []
