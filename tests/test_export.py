"""Tests of the standalone C export of the controller step (relaxhover.export, export-controller)."""

from __future__ import annotations

import json
import re
import shutil
import subprocess

import numpy as np
import pytest

from relaxhover.cli import main
from relaxhover.control import ControllerParams, PassiveController
from relaxhover.errors import InputError
from relaxhover.export import (
    COUNT_KINDS,
    FLOAT_TOLERANCE,
    STRICT_FLAGS,
    build_harness,
    closed_loop_vectors,
    cortex_m4f_estimate,
    export_controller,
    export_function,
    has_conditionals,
    op_counts,
    plant_states,
    plant_step_function,
    read_vectors_csv,
    remaining_double_literals,
    step_op_counts,
    undefined_symbols,
    validate_prefix,
    wls_cost_cases,
)
from relaxhover.export.harness import MATH_SYMBOLS, find_compiler

GCC = find_compiler("gcc")
needs_gcc = pytest.mark.skipif(GCC is None, reason="gcc is not installed: the C export cannot be compiled")
PREFIX = "rhx"


@pytest.fixture(scope="module")
def ctrl():
    """Build the default controller of minnie."""
    return PassiveController("minnie")


@pytest.fixture(scope="module")
def exported(tmp_path_factory, ctrl):
    """Export minnie's controller (no self-check), shared by the tests."""
    out = tmp_path_factory.mktemp("export") / "ctrl"
    res = export_controller(out, "minnie", prefix=PREFIX, check=False)
    return res


@pytest.fixture(scope="module")
def fig7_plant(ctrl):
    """Build the Fig. 7 vehicle (Gamma 0.0019) and the simulator's plant over one controller step."""
    from relaxhover.scenarios import get_scenario

    veh = ctrl.vehicle.with_damping(get_scenario("fig7").damping)
    return veh, plant_step_function(veh, "paper", ctrl.Ts, 1200.0, "rhx_plant")


@pytest.fixture(scope="module")
def h_double(exported, fig7_plant, tmp_path_factory):
    """Compile the export with the strict flags (-O2), with the Fig. 7 plant for the closed loop."""
    if GCC is None:
        pytest.skip("gcc is not installed: the C export cannot be compiled")
    return build_harness(
        exported.out,
        tmp_path_factory.mktemp("h_double"),
        prefix=PREFIX,
        sizes=exported.sizes,
        meas_index=exported.meas_index,
        plant=fig7_plant[1],
    )


@pytest.fixture(scope="module")
def h_float(exported, tmp_path_factory):
    """Compile the export with the strict flags (-O2) and -DRHX_REAL=float."""
    if GCC is None:
        pytest.skip("gcc is not installed: the C export cannot be compiled")
    return build_harness(
        exported.out,
        tmp_path_factory.mktemp("h_float"),
        prefix=PREFIX,
        sizes=exported.sizes,
        meas_index=exported.meas_index,
        real="float",
    )


def _split(data, s):
    o = 2
    parts = []
    for n in (s["nx"], s["nm"], s["ns"], s["nu"], s["nx"], s["nd"]):
        parts.append(data[:, o : o + n])
        o += n
    assert o == data.shape[1]
    return parts


@pytest.fixture(scope="module")
def vectors(exported):
    """Read the CSV test vectors, split into the arrays."""
    cols, data = read_vectors_csv(exported.out / "test_vectors.csv")
    return cols, _split(data, exported.sizes)


def test_prefix_validation():
    """C prefixes must be identifiers that cannot clash with C or CasADi names."""
    assert validate_prefix("my_ctrl2") == "my_ctrl2"
    for bad in ("2ctrl", "a-b", "int", "casadi_x", "x_", "", "a" * 41):
        with pytest.raises(InputError):
            validate_prefix(bad)


def test_meas_is_what_the_step_reads(ctrl):
    """Meas is the structural dependency of the step; the composed Function is the step."""
    ef = export_function(ctrl, "probe_eval")
    lay = ctrl.plant_layout
    # the controller reads rates, velocity, attitude and position, never rotor speeds (passive FTC)
    expect = list(range(lay.rotor_speed.start))
    assert ef.meas_index.tolist() == expect
    assert (ef.nx, ef.ns, ef.nu, ef.nd) == (ctrl.nxc, 4, ctrl.n, len(ctrl.diag_names))
    # invariant: the composed Function equals the step on random inputs with random rotor speeds
    rng = np.random.default_rng(1)
    xc = ctrl.initial_state(np.r_[0, 0, 0, 0.1, -0.2, 0.3, 1, 0, 0, 0, 0, 0, 0, 500, 500, 500, 500])
    xp = np.r_[rng.normal(size=6), 0.9, 0.1, 0.2, 0.3, rng.normal(size=3), rng.uniform(100, 900, 4)]
    st = rng.uniform(-1, 1, 4)
    a = ctrl.step(xc, xp, st)
    b = ef.function(xc, xp[ef.meas_index], st)
    for x, y in zip(a, b, strict=True):
        # same operations in the same order: bit-identical
        assert np.array_equal(np.asarray(x), np.asarray(y))


def test_op_counts_and_estimate(ctrl):
    """The walk of the early-exit step follows the WLS iterations used; kinds add up; estimate follows the table."""
    cap = ctrl.wls_max_iter
    assert ctrl.params.wls_early_exit and has_conditionals(ctrl.step)  # the default allocation
    counts = {}
    for k in (1, 2, 3, cap - 1, cap):
        trace = []
        c = step_op_counts(ctrl, k, trace)
        assert sum(c[kind] for kind in COUNT_KINDS) == c["total"]
        assert c["other"] == 0  # every op kind of the step, its calls and conditionals has a cycle cost
        # the path: the first iteration is in the step; k - 1 nested iterations, then (below the cap) the
        # conditional that sees convergence and passes the state through
        assert trace.count("wls_iteration") == k - 1
        assert trace.count("wls_keep") == (1 if k < cap else 0)
        assert c["branch"] == (k if k < cap else cap - 1)
        counts[k] = c
    # invariant: every further iteration adds the same operations (the last has no pass-through)
    for kind in COUNT_KINDS:
        assert counts[3][kind] - counts[2][kind] == counts[2][kind] - counts[1][kind], kind
    assert counts[cap]["flops"] - counts[cap - 1]["flops"] == counts[2]["flops"] - counts[1]["flops"] > 0
    # the step's own instruction list is part of every path: its call node is the only call of the step
    assert counts[1]["total"] > ctrl.step.n_instructions()
    # a path that does not match the conditionals is an error, not a number
    with pytest.raises(ValueError):
        op_counts(ctrl.step)  # no condition for the first conditional
    with pytest.raises(ValueError):
        op_counts(ctrl.step, [True, True])  # one condition too many
    with pytest.raises(ValueError):
        step_op_counts(ctrl, cap + 1)
    # typical: the mean of the counts over the recorded iterations (closed form of the mean)
    cases = wls_cost_cases(ctrl, [1, 1, 2])
    assert cases["typical"]["counts"]["total"] == pytest.approx((2 * counts[1]["total"] + counts[2]["total"]) / 3)
    assert cases["best"]["counts"] == counts[1] and cases["worst"]["counts"] == counts[cap]
    # the estimate follows the table; the cost grows with the iterations
    single, double = cortex_m4f_estimate(counts[cap], "single"), cortex_m4f_estimate(counts[cap], "double")
    assert double["cycles"] > 10 * single["cycles"] > 0
    assert single["time_us"] == pytest.approx(single["cycles"] / 168.0)
    assert cortex_m4f_estimate(counts[1])["cycles"] < cortex_m4f_estimate(counts[2])["cycles"] < single["cycles"]


def test_op_counts_of_the_unrolled_step():
    """With the unrolled WLS the step is one flat instruction list: every path costs the same."""
    ctrl = PassiveController("minnie", ControllerParams(wls_early_exit=False))
    assert not has_conditionals(ctrl.step)
    c = op_counts(ctrl.step)
    # closed form: a flat SX Function executes each of its instructions once
    assert c["total"] == ctrl.step.n_instructions() and c["other"] == c["call"] == c["branch"] == c["copy"] == 0
    assert step_op_counts(ctrl, 1) == step_op_counts(ctrl, ctrl.wls_max_iter) == c


def test_export_folder_and_header(exported, ctrl):
    """Files, sizes, documented elements, no libc, hover state = initial_state."""
    files = set(exported.files)
    assert {
        f"{PREFIX}.c",
        f"{PREFIX}.h",
        "example_main.c",
        "Makefile",
        "CMakeLists.txt",
        "test_vectors.csv",
        "README.md",
        "export.json",
    } <= files
    h = (exported.out / f"{PREFIX}.h").read_text()
    c = (exported.out / f"{PREFIX}.c").read_text()
    assert f"#define RHX_NX {ctrl.nxc} " in h and "#define RHX_NU 4 " in h and "#define RHX_NM 13 " in h
    assert f"int {PREFIX}_step(const {PREFIX}_real x_ctrl[RHX_NX], const {PREFIX}_real meas[RHX_NM]" in h
    assert "#define RHX_TS 0.0025" in h and "#define RHX_RATE_HZ 400.0" in h
    # every element of every array is listed; the elements of the state blocks and diagnostics this version of
    # the controller has all carry a unit (a block added later is listed with "?" until it is described)
    rows = {}
    for line in h.splitlines():
        m = re.match(r" \*   \[\s*\d+\] (\S+)\s+(\S+)", line)
        if m:
            rows.setdefault(m.group(1), m.group(2))
    for name in ctrl.state_names + ctrl.diag_names + ctrl.plant_layout.names[:13]:
        assert name in rows, name
    known = (
        "sf_y sf_yd om_prev v_prev v_ref s_ref pos_delay_y pos_delay_yd lean_y lean_yd r_ref psi_ref vert_y "
        "vert_yd att_delay_y att_delay_yd x_ref u0_delay u0_y u0_yd du_prev"
    ).split()
    for name in ctrl.state_names:
        if name.split(".")[0] in known:
            assert rows[name] != "?", name
    for name in ctrl.diag_names + ctrl.plant_layout.names[:13]:
        assert rows[name] != "?", name
    for bad in ("malloc", "calloc", "free(", "printf", "stdio.h", "stdlib.h", "int main("):
        assert bad not in c
    # a float build does no double arithmetic: every literal in an expression is cast
    assert remaining_double_literals(c) == []
    man = json.loads((exported.out / "export.json").read_text())
    assert np.array_equal(man["x_ctrl_hover"], exported.manifest["x_ctrl_hover"])
    # hover constant in the C file equals PassiveController.initial_state of the trim
    from relaxhover.trim import hover_trim

    trim = hover_trim(ctrl.vehicle)
    assert np.array_equal(man["x_ctrl_hover"], ctrl.initial_state(trim.state, trim.duty))
    # nothing left behind next to the folder
    assert [p.name for p in exported.out.parent.iterdir()] == [exported.out.name]


def test_vectors_are_a_closed_loop_run(exported, vectors, ctrl):
    """The vectors chain step to step and contain the failures."""
    cols, (xc, meas, st, u, xn, diag) = vectors
    assert xc.shape == (2000, ctrl.nxc)
    assert cols[:3] == ["k", "t", f"x_ctrl.{ctrl.state_names[0]}"]
    # the controller state chains from step to step, starting at the hover trim
    assert np.array_equal(xc[1:], xn[:-1])
    assert np.array_equal(xc[0], exported.manifest["x_ctrl_hover"])
    assert exported.manifest["vectors"]["rerun_max_abs_deviation"] == {"u_cmd": 0.0, "diag": 0.0}
    # the run contains the failures: after 2 s three rotors are cut and the vehicle spins up
    r = meas[:, 5]
    assert np.max(np.abs(r[:400])) < 1e-6 < 5 < np.max(np.abs(r))
    it = diag[:, ctrl.diag_names.index("wls_iterations")]
    assert it.max() > 1


@needs_gcc
@pytest.mark.slow
def test_strict_compile_and_only_math_symbols(h_double, h_float):
    """Strict compile in both precisions; only maths symbols are undefined."""
    # build_harness compiled RHX.c with gcc -std=c99 -O2 -Wall -Wextra -Werror (it raises on any warning)
    assert tuple(STRICT_FLAGS) == ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror")
    for h, real in ((h_double, "double"), (h_float, "float")):
        obj = h.core_object
        assert obj is not None and obj.is_file()
        undefined = undefined_symbols(obj)
        # no libc beyond the maths library: no malloc, memcpy, printf, ... (the step allocates nothing)
        assert undefined and set(undefined) <= MATH_SYMBOLS, undefined
        if real == "float":
            assert "sqrtf" in undefined and "sqrt" not in undefined
        defined = subprocess.run(["nm", "--defined-only", str(obj)], capture_output=True, text=True).stdout
        assert " main" not in defined and f"{PREFIX}_step" in defined


@needs_gcc
@pytest.mark.slow
def test_c_step_matches_the_python_step(exported, vectors, ctrl, h_double):
    """The C step equals the Python step on all 2000 vectors (double)."""
    _, (xc, meas, st, u, xn, diag) = vectors
    cu, cxn, cd = h_double.replay(xc, meas, st)
    # oracle: the Python step Function itself on the full plant states (mapped, one call)
    xp = np.zeros((xc.shape[0], exported.sizes["plant_nx"]))
    xp[:, exported.meas_index] = meas
    pu, pxn, pd = (np.asarray(a).T for a in ctrl.step.map(xc.shape[0])(xc.T, xp.T, st.T))
    # same IEEE operations in C and in the CasADi VM: bit-identical (1e-12 is the stated bound)
    for c, p, e in ((cu, pu, u), (cxn, pxn, xn), (cd, pd, diag)):
        assert np.max(np.abs(c - p)) <= 1e-12
        assert np.array_equal(p, e)  # the CSV holds the Python step's outputs exactly


@needs_gcc
@pytest.mark.slow
def test_float_build_within_stated_tolerance(vectors, h_float):
    """The float build reproduces the vectors within FLOAT_TOLERANCE."""
    _, (xc, meas, st, u, xn, diag) = vectors
    cu, cxn, cd = h_float.replay(xc, meas, st)
    worst = 0.0
    for c, e in ((cu, u), (cxn, xn), (cd, diag)):
        worst = max(worst, float(np.max(np.abs(c - e) / (1.0 + np.max(np.abs(e), axis=0)))))
    # FLOAT_TOLERANCE (1e-3 of each output's scale) covers float rounding amplified by the filters
    assert worst <= FLOAT_TOLERANCE
    assert worst > 1e-8  # it really ran in single precision
    assert np.max(np.abs(cu - u)) < 1e-3  # duty commands within 0.1 % duty


@needs_gcc
@pytest.mark.slow
def test_closed_loop_of_the_c_step_reproduces_simulate(ctrl, fig7_plant, h_double, tmp_path, capsys):
    """The closed loop in C reproduces relaxhover simulate --scenario fig7 --gyro-sign paper --gyro-range 2000."""
    from relaxhover.failures import failure_arrays
    from relaxhover.scenarios import get_scenario
    from relaxhover.simulate import SimulationResult
    from relaxhover.trim import hover_trim

    npz = tmp_path / "fig7.npz"
    argv = ["simulate", "--scenario", "fig7", "--gyro-sign", "paper", "--gyro-range", "2000", "--out", str(npz)]
    assert main(argv) == 0
    capsys.readouterr()
    ref = SimulationResult.from_npz(npz)
    veh = fig7_plant[0]
    trim = hover_trim(veh)
    ft, fs = failure_arrays(get_scenario("fig7").failures, ctrl.n)
    n = ref.t.size
    xc0 = ctrl.initial_state(trim.state, trim.duty)
    # the command's sensor model: the gyro clips at its range (2000 deg/s, exceeded in the spin-up);
    # the harness models that clip and nothing else, so every other sensor effect must be off
    sens = ref.meta["sensors"]
    assert sens["gyro_range_deg_s"] == 2000.0 and ref.summary["gyro_saturated_time"] > 0
    assert sens["gyro_noise"] == 0 and sens["gyro_delay_s"] == 0 and not any(sens["gyro_bias"])
    assert sens["accel_range_g"] is None and sens["accel_noise"] == 0
    # the whole 10 s loop runs in C: the C step and the simulator's plant (CasADi C code of its Heun step)
    x_rec, u_rec = h_double.closed_loop(
        n, trim.state, xc0, np.zeros((n, 4)), ft, fs, ctrl.Ts, gyro_range_deg_s=sens["gyro_range_deg_s"]
    )
    # 1e-9: the stated bound; the C loop performs the simulator's IEEE operations, so it is bit for bit
    assert np.max(np.abs(x_rec - plant_states(ref))) <= 1e-9
    assert np.max(np.abs(u_rec - ref.duty_command)) <= 1e-9
    assert not ref.summary["lost"]  # the reference run recovers, so the comparison covers the whole flight


@needs_gcc
@pytest.mark.slow
def test_make_check_replays_the_vectors(exported, tmp_path):
    """The Makefile (both precisions) and the CMake fragment build example_main, whose replay passes."""
    if shutil.which("make") is None:
        pytest.skip("make is not installed")
    work = tmp_path / "build"
    shutil.copytree(exported.out, work)
    # no `make clean` between the precisions: each builds into its own folder, so the float check replays a
    # float build (the replay names the precision it was compiled with)
    for real in ("double", "float"):
        # -O0: this checks the Makefile and the replay program; the -O2 build is checked by the harness tests
        flags = "CFLAGS=-std=c99 -O0 -Wall -Wextra -Werror"
        proc = subprocess.run(["make", f"REAL={real}", flags, "check"], cwd=work, capture_output=True, text=True)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        assert "all outputs match" in proc.stdout
        assert f"({real})" in proc.stdout, proc.stdout
        assert (work / f"build-{real}" / "example_main").exists()
    if shutil.which("cmake") is not None:
        # the CMake fragment as a stand-alone project (no build type: -O0, fast to compile)
        bdir = tmp_path / "cmake"
        for cmd in (["cmake", "-S", str(work), "-B", str(bdir)], ["cmake", "--build", str(bdir)]):
            proc = subprocess.run(cmd, capture_output=True, text=True)
            assert proc.returncode == 0, proc.stdout + proc.stderr
        proc = subprocess.run(
            [str(bdir / "example_main"), str(work / "test_vectors.csv")], capture_output=True, text=True
        )
        assert proc.returncode == 0 and "all outputs match" in proc.stdout, proc.stdout


def test_vectors_reject_too_few_steps(ctrl):
    """Fewer than two steps is an input error."""
    with pytest.raises(InputError):
        closed_loop_vectors(ctrl, "minnie", [0], steps=1)


# ------------------------------------------------------------------------------------------------ CLI


def _one_line_error(capsys, argv):
    code = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and "error" in err[0]
    return err[0]


def test_cli_unknown_vehicle(capsys, tmp_path):
    """Unknown vehicle: one line, exit 2, nothing written."""
    msg = _one_line_error(capsys, ["export-controller", "--vehicle", "nosuch", "--out", str(tmp_path / "o")])
    assert "nosuch" in msg
    assert not (tmp_path / "o").exists()


def test_cli_invalid_params(capsys, tmp_path):
    """Parameters failing validation or unknown keys: one line, exit 2."""
    bad = tmp_path / "p.toml"
    bad.write_text("k_n = -3.0\n")
    msg = _one_line_error(capsys, ["export-controller", "--params", str(bad), "--out", str(tmp_path / "o")])
    assert "k_n" in msg
    unknown = tmp_path / "q.toml"
    unknown.write_text("[controller]\nno_such_gain = 1.0\n")
    assert "no_such_gain" in _one_line_error(capsys, ["export-controller", "--params", str(unknown)])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.toml", "q.toml"]


def test_cli_unwritable_out(capsys, tmp_path, monkeypatch):
    """Unwritable, missing or occupied --out: one line, exit 2, no partial folder."""
    blocker = tmp_path / "file"
    blocker.write_text("x")
    _one_line_error(capsys, ["export-controller", "--out", str(blocker / "sub")])
    _one_line_error(capsys, ["export-controller", "--out", str(blocker)])
    _one_line_error(capsys, ["export-controller", "--out", str(tmp_path / "missing" / "sub")])
    full = tmp_path / "full"
    full.mkdir()
    (full / "keep").write_text("x")
    _one_line_error(capsys, ["export-controller", "--out", str(full)])
    empty = tmp_path / "empty"
    empty.mkdir()
    monkeypatch.chdir(empty)
    _one_line_error(capsys, ["export-controller", "--out", "."])  # never the current folder
    empty.rmdir()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "full"]
    assert [p.name for p in full.iterdir()] == ["keep"]


def test_cli_bad_options(capsys, tmp_path):
    """Bad prefix, step count or scenario: one line, exit 2, nothing written."""
    _one_line_error(capsys, ["export-controller", "--prefix", "9x", "--out", str(tmp_path / "o")])
    _one_line_error(capsys, ["export-controller", "--steps", "1", "--out", str(tmp_path / "o")])
    _one_line_error(capsys, ["export-controller", "--scenario", "nosuch", "--out", str(tmp_path / "o")])
    assert list(tmp_path.iterdir()) == []


def test_failure_mid_export_leaves_nothing(tmp_path, monkeypatch):
    """An error after work has started removes the temporary folder."""
    import relaxhover.export.package as pkg

    def boom(*a, **k):
        raise RuntimeError("interrupted")

    monkeypatch.setattr(pkg, "closed_loop_vectors", boom)
    with pytest.raises(RuntimeError):
        export_controller(tmp_path / "o", check=False, prefix=PREFIX)
    assert list(tmp_path.iterdir()) == []


def test_cli_small_export(capsys, tmp_path):
    """A short export through the CLI with --json."""
    out = tmp_path / "c"
    code = main(["export-controller", "--out", str(out), "--steps", "20", "--no-check", "--prefix", "tiny", "--json"])
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["sizes"]["nu"] == 4 and doc["vectors"]["steps"] == 20
    _, data = read_vectors_csv(out / "test_vectors.csv")
    assert data.shape[0] == 20
    assert (out / "tiny.h").is_file() and (out / "tiny.c").is_file()


@needs_gcc
@pytest.mark.slow
def test_export_of_a_hexarotor(hexarotor, tmp_path):
    """Sizes, names and the hover state follow the vehicle: a six-rotor export compiles and replays."""
    out = tmp_path / "hexa"
    res = export_controller(out, hexarotor, prefix="hexa", scenario="hover", steps=40, check=False)
    ctrl = PassiveController(hexarotor)
    assert res.sizes["nu"] == 6 and res.sizes["nx"] == ctrl.nxc and res.sizes["plant_nx"] == 19
    h = (out / "hexa.h").read_text()
    assert "#define HEXA_NU 6 " in h and " du_6 " in h and " x_ref.6 " in h
    _, data = read_vectors_csv(out / "test_vectors.csv")
    xc, meas, st, u, xn, diag = _split(data, res.sizes)
    harness = build_harness(
        out,
        tmp_path / "b",
        prefix="hexa",
        sizes=res.sizes,
        meas_index=res.meas_index,
        flags=("-std=c99", "-O0", "-Wall", "-Wextra", "-Werror"),  # -O0 for build time; same IEEE operations
    )
    cu, cxn, cd = harness.replay(xc, meas, st)
    assert np.max(np.abs(cu - u)) <= 1e-12 and np.max(np.abs(cxn - xn)) <= 1e-12


@needs_gcc
@pytest.mark.slow
def test_export_of_the_unrolled_allocation(tmp_path):
    """wls_early_exit = False exports the branch-free unrolled WLS; it compiles, replays and has no calls."""
    out = tmp_path / "unrolled"
    params = ControllerParams(wls_early_exit=False)
    res = export_controller(out, "minnie", params, prefix="unr", scenario="fig7", steps=40, check=False)
    man = json.loads((out / "export.json").read_text())
    assert man["wls_early_exit"] is False and man["work"]["sz_w"] == 0
    # one flat list: the same cost in every case
    assert man["cost_cases"]["best"]["ops"] == man["cost_cases"]["worst"]["ops"] == res.ops
    assert "unrolls" in (out / "unr.h").read_text()
    _, data = read_vectors_csv(out / "test_vectors.csv")
    xc, meas, st, u, xn, diag = _split(data, res.sizes)
    harness = build_harness(
        out,
        tmp_path / "b",
        prefix="unr",
        sizes=res.sizes,
        meas_index=res.meas_index,
        flags=("-std=c99", "-O0", "-Wall", "-Wextra", "-Werror"),  # -O0 for build time; same IEEE operations
    )
    cu, cxn, cd = harness.replay(xc, meas, st)
    # same IEEE operations in C and in the CasADi VM: the stated 1e-12 bound (bit for bit in practice)
    assert np.max(np.abs(cu - u)) <= 1e-12 and np.max(np.abs(cxn - xn)) <= 1e-12 and np.max(np.abs(cd - diag)) <= 1e-12
    assert set(undefined_symbols(harness.core_object)) <= MATH_SYMBOLS
