"""The closed-loop step with sensors and uncertain plant, and its fixed-size chunk Functions.

One controller step of ``Ts`` (see :mod:`relaxhover.simulate` for the timing) as one CasADi Function::

    loop_step(xc[nxc], x[nx], xs[nxs], t, sticks[4], fail_time[n], fail_slew[n], theta[nt], sens_par[np],
              noise[nn]) -> (xc_next, x_next, xs_next, rec)

The failure modes of the motors (brake, coast, prop-loss; docs/model.md §M11) are part of the plant's
structure (:class:`relaxhover.plant.ParametricPlant`), like the sensor structure: one step per combination.

``xs`` is the sensor state, ``sens_par`` its parameters (``SensorModel.n_par`` of them) and ``theta`` the
plant parameters of :class:`relaxhover.plant.ParametricPlant` (gyro factor, damping, relative factors); the
controller sees the measured state of :class:`relaxhover.sensors.SensorModel`. ``rec`` holds the records of
step k: ``"full"`` = ``[x_k, u_cmd, u_applied, f(t_k), diag, omega_meas]``, ``"light"`` = ``[x_k, wls_converged]``.

Cost linear in the duration
---------------------------
:class:`ChunkRunner` unrolls the step with ``mapaccum`` over a fixed number of controller steps (a chunk)
once per configuration and calls it repeatedly, carrying ``(xc, x, xs)``: one CasADi call per chunk, never
per step. A remainder of fewer steps gets its own (cheap) ``mapaccum`` of the same step. For a batch of runs
the chunk is mapped over the runs (``Function.map``): every run is evaluated by the
same code, so run i of a batch of 1000 equals the same run alone, bit for bit, and a chunked run equals an
unchunked one (the state is carried in double precision). With ``jit`` a block of :data:`JIT_BLOCK` steps
(``mapaccum``, a loop in C) is gcc-compiled once per configuration (:func:`relaxhover.jit.compile_function`,
cached on disk) and every chunk is a ``mapaccum`` of that block; a chunk that is not a whole number of
blocks takes its final state from the state history of the last block.

Batches run in ``threads`` Python threads, each evaluating a contiguous group of runs with one serial
``map`` (CasADi releases the GIL during the call).
"""

from __future__ import annotations

import json
import time
from collections import OrderedDict
from concurrent.futures import ThreadPoolExecutor

import casadi as ca
import numpy as np

from .errors import InputError
from .failures import failure_factor_expr
from .io import to_jsonable
from .jit import compile_function
from .metrics import METRIC_STATE
from .plant import ParametricPlant, Plant, StateLayout
from .sensors import SensorModel

__all__ = [
    "LOOP_LAYOUT",
    "LEGACY_LAYOUT",
    "METRICS_LAYOUT",
    "metric_update",
    "LOOP_INPUTS",
    "build_loop_step",
    "build_step_function",
    "build_run_function",
    "substeps_for",
    "ChunkRunner",
    "call_buffered",
    "DEFAULT_CHUNK",
    "get_runner",
]

#: Controller steps per chunk (1 s at 400 Hz).
DEFAULT_CHUNK = 400
#: Controller steps per gcc-compiled block (chunks are whole blocks; a partial last block is discarded).
JIT_BLOCK = 25

LOOP_INPUTS = ("xc", "x", "xs", "t", "sticks", "fail_time", "fail_slew", "theta", "sens_par", "noise")
#: Input layout of :func:`build_loop_step` for :class:`ChunkRunner`: accumulated (xc, x, xs), shared per
#: step (t, sticks: one grid and stick schedule for all runs of a batch), constant per run (fail_time,
#: fail_slew, theta, sens_par); the rest (noise) is per run and per step.
LOOP_LAYOUT = (3, (3, 4), (5, 6, 7, 8))
#: The same for :func:`relaxhover.simulate.build_step_function` ``(xc, x, t, sticks, fail_time, fail_slew)``.
LEGACY_LAYOUT = (2, (2, 3), (4, 5))
#: The layout of :func:`build_loop_step` with ``records="metrics"`` (running metrics ``xm`` carried too).
METRICS_LAYOUT = (4, (4, 5), (6, 7, 8, 9))


def substeps_for(plant_rate: float, ts: float) -> int:
    """Return the plant Heun steps per controller step; ``plant_rate * ts`` must be a positive integer.

    Parameters
    ----------
    plant_rate : float
        Plant integration rate, Hz.
    ts : float
        Controller sample time, s.

    Returns
    -------
    int
        ``plant_rate * ts`` (InputError when it is not a positive integer to 1e-9).
    """
    try:
        rate = float(plant_rate)
    except (TypeError, ValueError):
        raise InputError(f"plant rate must be a number in Hz, got {plant_rate!r}") from None
    m = rate * ts
    if not np.isfinite(m) or m < 0.5 or abs(m - round(m)) > 1e-9 * max(1.0, m):
        raise InputError(
            f"plant rate {rate:g} Hz is not a positive integer multiple of the controller rate {1 / ts:g} Hz"
        )
    return int(round(m))


def build_step_function(plant: Plant, controller, substeps: int) -> ca.Function:
    """Build the per-controller-step SX Function of the closed loop.

    ``cl_step(xc[nxc], x[nx], t, sticks[4], fail_time[n], fail_slew[n])
    -> (xc_next, x_next, x_k, u_cmd, u_applied, factor, diag)``

    ``x_k``, ``u_cmd``, ``u_applied = u_cmd * f(t)^2`` and ``factor = f(t)`` are the records at ``t``.

    Parameters
    ----------
    plant : Plant
        The nominal plant (its gyro sign and damping are built in).
    controller : object
        The controller, with ``Ts`` (sample time, s), ``nxc`` and ``step`` (``ca.Function``
        ``(xc, x, sticks) -> (u, xc', diag)``).
    substeps : int
        Heun steps per controller step.

    Returns
    -------
    casadi.Function
        ``cl_step`` with the signature above (SX for an SX controller, else MX).
    """
    n, nx = plant.n_rotors, plant.nx
    ts = float(controller.Ts)
    h = ts / substeps
    # SX (inlined, one flat instruction list) for an SX controller; MX for an MX controller (e.g. one that
    # short-circuits work with MX if_else / conditional Functions), which SX cannot call
    is_sx = controller.step.is_a("SXFunction")
    sym = ca.SX.sym if is_sx else ca.MX.sym
    xc = sym("xc", int(controller.nxc))
    x = sym("x", nx)
    t = sym("t")
    sticks = sym("sticks", 4)
    ftime = sym("fail_time", n)
    fslew = sym("fail_slew", n)
    u_cmd, xc_next, diag = controller.step(xc, x, sticks)
    heun = plant.heun(h, 1)
    xj = x
    fac0 = None
    for j in range(substeps):
        fac = failure_factor_expr(t + j * h, ftime, fslew)
        if j == 0:
            fac0 = fac
        xj = heun(xj, u_cmd * fac**2)
    # cse: merge the expressions that controller and plant build separately (e.g. M_bg): fewer operations
    return ca.Function(
        "cl_step",
        [xc, x, t, sticks, ftime, fslew],
        [ca.densify(e) for e in (xc_next, xj, x, u_cmd, u_cmd * fac0**2, fac0, diag)],
        ["xc", "x", "t", "sticks", "fail_time", "fail_slew"],
        ["xc_next", "x_next", "x_k", "u_cmd", "u_applied", "factor", "diag"],
        {"cse": True} if is_sx else {},
    )


def build_run_function(step: ca.Function, n_steps: int, chunk: int = 64) -> tuple[ca.Function, int]:
    """Unroll ``step`` over (at least) ``n_steps`` controller steps in one Function (xc and x accumulated).

    Nested ``mapaccum``: an inner ``mapaccum`` over ``chunk`` steps, mapped-accumulated ``ceil(n/chunk)``
    times (it builds faster than one flat ``mapaccum`` over all steps and evaluates the same). The run is
    padded to a multiple of ``chunk``; returns ``(function, n_padded)`` and the caller drops the samples
    beyond ``n_steps``. Building is the "cold" cost of a run; :func:`run_closed_loop` caches the result per
    (step Function, steps).

    Parameters
    ----------
    step : casadi.Function
        Per-controller-step Function whose first two inputs and outputs are the carried ``(xc, x)``
        (:func:`build_step_function`).
    n_steps : int
        Controller steps of the run.
    chunk : int, default 64
        Steps of the inner ``mapaccum``.

    Returns
    -------
    function : casadi.Function
        The unrolled run (inputs per step along the columns).
    n_padded : int
        Steps it evaluates, a multiple of the inner chunk length and >= ``n_steps``.
    """
    n_steps = int(n_steps)
    k = max(1, min(int(chunk), n_steps))
    n_chunks = -(-n_steps // k)
    if n_chunks == 1:
        return step.mapaccum("cl_run", k, 2), k
    return step.mapaccum("cl_chunk", k, 2).mapaccum("cl_run", n_chunks, 2), k * n_chunks


def build_loop_step(plant: ParametricPlant, controller, substeps: int, sensors: SensorModel, records="full"):
    """Build the closed-loop step Function (signature in the module docstring).

    Parameters
    ----------
    plant : ParametricPlant
        The uncertain plant (parameters ``theta`` and failure modes).
    controller : object
        The controller, with ``Ts`` (sample time, s), ``nxc``, ``step`` (``(xc, x, sticks) -> (u, xc',
        diag)``) and ``diag_names``; it is called on the measured state.
    substeps : int
        Heun steps per controller step.
    sensors : SensorModel
        Sensor transformation (its structure is built in).
    records : {"full", "light", "metrics"}
        ``"metrics"``: no records; the running metrics ``xm`` are a fourth carried state (input after
        ``xs``, output ``xm_next``).

    Returns
    -------
    casadi.Function
        ``loop_step`` (module docstring; with ``"metrics"`` inputs ``(xc, x, xs, xm, ...)`` and outputs
        ``(xc_next, x_next, xs_next, xm_next)``).
    """
    n, nx = plant.n_rotors, plant.nx
    lay = plant.layout
    ts = float(controller.Ts)
    h = ts / substeps
    is_sx = controller.step.is_a("SXFunction")
    sym = ca.SX.sym if is_sx else ca.MX.sym
    xc = sym("xc", int(controller.nxc))
    x = sym("x", nx)
    xs = sym("xs", sensors.nxs)
    t = sym("t")
    sticks = sym("sticks", 4)
    ftime = sym("fail_time", n)
    fslew = sym("fail_slew", n)
    theta = sym("theta", plant.n_theta)
    par = sym("sens_par", sensors.n_par)
    noise = sym("noise", max(1, sensors.n_noise))
    xm = sym("xm", len(METRIC_STATE)) if records == "metrics" else None
    # failure factors of the plant steps (sampled at each step's start, held over it); the plant takes them
    # itself when a failure mode other than brake changes its equations (docs/model.md §M11)
    facs = [failure_factor_expr(t + j * h, ftime, fslew) for j in range(substeps)]
    fac0 = facs[0]
    modal = plant.mode_dependent
    f_spec = plant.specific_force(x, theta, fac0 if modal else None) if sensors.accel else None
    x_meas, d_next, om_meas = sensors.measure(x, xs, par, noise, f_spec)
    u_cmd, xc_next, diag = controller.step(xc, x_meas, sticks)
    xj = x
    om_sample = x[lay.omega_body] if sensors.sample_substep == 0 else None
    for j, fac in enumerate(facs):
        xj = plant.heun_expr(xj, plant.applied_duty(u_cmd, fac), theta, h, fac if modal else None)
        if j + 1 == sensors.sample_substep:
            om_sample = xj[lay.omega_body]
    xs_next = sensors.next_state(xs, om_sample, par, noise, d_next)
    if records == "full":
        rec = ca.vertcat(x, u_cmd, plant.applied_duty(u_cmd, fac0), fac0, diag, om_meas)
    elif records in ("light", "metrics"):
        names = list(getattr(controller, "diag_names", []))
        conv = diag[names.index("wls_converged")] if "wls_converged" in names else 1.0
        rec = ca.vertcat(x, conv)
    else:
        raise ValueError(f"records must be 'full', 'light' or 'metrics', got {records!r}")
    if records == "metrics":
        xm_next = metric_update(xm, x, t, conv, lay, ts)
        return ca.Function(
            "loop_step",
            [xc, x, xs, xm, t, sticks, ftime, fslew, theta, par, noise],
            [ca.densify(e) for e in (xc_next, xj, xs_next, xm_next)],
            ["xc", "x", "xs", "xm", *LOOP_INPUTS[3:]],
            ["xc_next", "x_next", "xs_next", "xm_next"],
            {"cse": True} if is_sx else {},
        )
    return ca.Function(
        "loop_step",
        [xc, x, xs, t, sticks, ftime, fslew, theta, par, noise],
        [ca.densify(e) for e in (xc_next, xj, xs_next, rec)],
        list(LOOP_INPUTS),
        ["xc_next", "x_next", "xs_next", "rec"],
        {"cse": True} if is_sx else {},
    )


def metric_update(xm, x, t, conv, lay, ts: float):
    """Running-metric state after sample ``t`` (:data:`relaxhover.metrics.METRIC_STATE`), symbolic.

    The same quantities as :func:`relaxhover.metrics.summarize`: the NED z velocity and thrust axis from
    the normalised quaternion, maxima, first times and counts over the finite samples, the longest
    interval with the thrust axis below the horizon, and sums over the last-second window.

    Parameters
    ----------
    xm : casadi expression, (len(METRIC_STATE),)
        Running-metric state before sample ``t``.
    x : casadi expression, (nx,)
        True plant state at ``t`` (:class:`relaxhover.plant.StateLayout`; NED position in m, FRD rates in
        rad/s, FRD velocity in m/s).
    t : casadi expression
        Time of the sample, s.
    conv : casadi expression or float
        WLS convergence flag of the step (1 converged, 0 not).
    lay : StateLayout
        Plant state layout.
    ts : float
        Controller sample time, s (length of one sample in the inverted-interval lengths).

    Returns
    -------
    casadi expression, (len(METRIC_STATE),)
        Running-metric state after sample ``t``.
    """
    m = {name: xm[i] for i, name in enumerate(METRIC_STATE)}
    pos, om, v_b, q = x[lay.position_ned], x[lay.omega_body], x[lay.velocity_body], x[lay.quaternion_bg]
    qn = q / ca.norm_2(q)
    q0, q1, q2, q3 = qn[0], qn[1], qn[2], qn[3]
    m02 = 2 * (q1 * q3 - q0 * q2)
    m12 = 2 * (q2 * q3 + q0 * q1)
    m22 = q0**2 - q1**2 - q2**2 + q3**2
    vz = m02 * v_b[0] + m12 * v_b[1] + m22 * v_b[2]
    axis_z = -m22
    total = ca.sum1(pos) + ca.sum1(om) + ca.sum1(v_b) + vz + axis_z
    valid = m["ok"] * ((total - total) == 0)  # 0 from the first NaN/inf sample on

    def upd(new, old):
        return ca.if_else(valid, new, old)

    dz = pos[2] - m["z0"]
    hor = ca.sqrt((pos[0] - m["x0"]) ** 2 + (pos[1] - m["y0"]) ** 2)
    a = ca.fabs(om)
    sat = ca.fmax(ca.fmax(a[0], a[1]), a[2]) > m["sat_threshold"]
    inv = valid * (axis_z > 0)
    is_open = m["inv_start_t"] >= 0
    length = m["inv_last_t"] - m["inv_start_t"] + ts
    better = is_open * (1 - inv) * (length > m["inv_best_len"])
    win = valid * (t >= m["window_start"])
    new = dict(m)
    new.update(
        ok=valid,
        n_ok=m["n_ok"] + valid,
        max_dz=upd(ca.fmax(m["max_dz"], dz), m["max_dz"]),
        last_dz=upd(dz, m["last_dz"]),
        first_loss_t=ca.if_else(valid * (m["first_loss_t"] < 0) * (dz > m["loss_limit"]), t, m["first_loss_t"]),
        max_hor=upd(ca.fmax(m["max_hor"], hor), m["max_hor"]),
        max_p=upd(ca.fmax(m["max_p"], a[0]), m["max_p"]),
        max_q=upd(ca.fmax(m["max_q"], a[1]), m["max_q"]),
        max_r=upd(ca.fmax(m["max_r"], a[2]), m["max_r"]),
        first_sat_t=ca.if_else(valid * (m["first_sat_t"] < 0) * sat, t, m["first_sat_t"]),
        n_sat=m["n_sat"] + valid * sat,
        n_notconv=m["n_notconv"] + valid * (conv < 0.5),
        inv_start_t=ca.if_else(inv, ca.if_else(is_open, m["inv_start_t"], t), -1.0),
        inv_last_t=ca.if_else(inv, t, m["inv_last_t"]),
        inv_best_len=ca.if_else(better, length, m["inv_best_len"]),
        inv_best_start=ca.if_else(better, m["inv_start_t"], m["inv_best_start"]),
        win_sum_norm=m["win_sum_norm"] + ca.if_else(win, ca.norm_2(om), 0.0),
        win_n=m["win_n"] + win,
        win_sum_vz=m["win_sum_vz"] + ca.if_else(win, vz, 0.0),
    )
    return ca.vertcat(*[new[k] for k in METRIC_STATE])


def call_buffered(fn: ca.Function, args) -> list[np.ndarray]:
    """Evaluate ``fn`` on NumPy arrays through CasADi's zero-copy ``Function.buffer``.

    CasADi matrices are column-major, so an (rows, N) argument or result is a C-ordered (N, rows) array.
    Every argument must have the full input size.

    Parameters
    ----------
    fn : casadi.Function
        Function to evaluate (numeric inputs and outputs).
    args : sequence of array_like
        One array per input of ``fn``, each with ``fn.nnz_in(i)`` entries (layout above).

    Returns
    -------
    list of ndarray
        One array per output, shape ``(size2_out, size1_out)``.
    """
    args = [np.ascontiguousarray(a, dtype=float) for a in args]
    outs = [np.empty((fn.size2_out(i), fn.size1_out(i))) for i in range(fn.n_out())]
    dense = all(fn.sparsity_in(i).is_dense() for i in range(fn.n_in())) and all(
        fn.sparsity_out(i).is_dense() for i in range(fn.n_out())
    )
    if not dense:  # a sparse signature: plain call, densified
        res = fn(*[ca.DM(a.reshape(fn.size2_in(i), fn.size1_in(i)).T) for i, a in enumerate(args)])
        return [np.asarray(ca.densify(r)).T for r in res]
    buf, trigger = fn.buffer()
    for i, a in enumerate(args):
        if a.size != fn.nnz_in(i):
            raise ValueError(f"argument {i} of {fn.name()} has {a.size} entries, expected {fn.nnz_in(i)}")
        buf.set_arg(i, memoryview(a))
    for i, o in enumerate(outs):
        buf.set_res(i, memoryview(o))
    trigger()
    return outs


class ChunkRunner:
    """Fixed-size chunk Functions of one step Function, and the chunked evaluation of a batch of runs.

    Parameters
    ----------
    step : casadi.Function
        :func:`build_loop_step` result (or another step with the ``layout`` below).
    chunk : int
        Controller steps per chunk.
    jit : bool
        gcc-compile a block of :data:`JIT_BLOCK` steps (cached on disk by content hash; VM fallback with a
        warning).
    cache_dir : path, optional
        jit cache folder.
    layout : tuple
        ``(n_accum, shared, per_run)``: the first ``n_accum`` inputs/outputs are the carried state, inputs
        ``shared`` are per step and common to all runs, inputs ``per_run`` are constant over a run, all
        others are per run and per step (:data:`LOOP_LAYOUT`, :data:`LEGACY_LAYOUT`).
    """

    def __init__(self, step, chunk: int = DEFAULT_CHUNK, jit: bool = False, cache_dir=None, layout=LOOP_LAYOUT):
        self.chunk = int(chunk)
        self.n_accum, self.shared, self.per_run = int(layout[0]), tuple(layout[1]), tuple(layout[2])
        self.info = {"jit": False, "cached": False, "compile_s": 0.0, "path": None}
        self.step = step
        self.block = None
        if jit:
            # compile a block of JIT_BLOCK steps (a C loop: no CasADi call overhead per step); chunks are
            # mapaccums of the block; outputs: the accumulated state histories
            block, self.info = compile_function(step.mapaccum("loop_block", JIT_BLOCK, self.n_accum), cache_dir)
            if self.info["jit"]:
                self.block = block
        self._fns: OrderedDict = OrderedDict()

    def _chunk_fn(self, k: int) -> ca.Function:
        """One run over ``k`` steps: per-run inputs (n, 1), per-step inputs (n, k); returns final states."""
        if self.block is not None:
            return self._block_chunk_fn(k)
        st, na = self.step, self.n_accum
        acc = st.mapaccum("loop_acc", k, na)
        syms, args = [], []
        for i in range(st.n_in()):
            rows = st.size1_in(i)
            if i < na or i in self.per_run:
                sym = ca.MX.sym(st.name_in(i), rows, 1)
                args.append(sym if i < na else ca.repmat(sym, 1, k))
            else:
                sym = ca.MX.sym(st.name_in(i), rows, k)
                args.append(sym)
            syms.append(sym)
        res = acc(*args)
        outs = [res[i][:, k - 1] for i in range(na)] + list(res[na:])
        names_in = [st.name_in(i) for i in range(st.n_in())]
        names_out = [st.name_out(i) for i in range(st.n_out())]
        return ca.Function(f"loop_chunk{k}", syms, outs, names_in, names_out)

    def _block_chunk_fn(self, k: int) -> ca.Function:
        """Build a Function of ``k`` steps from ``ceil(k / JIT_BLOCK)`` compiled blocks.

        The state after exactly ``k`` steps is
        taken from the state history (the steps of the last block beyond ``k`` run on repeated inputs and are
        discarded).
        """
        st, na, blk = self.step, self.n_accum, self.block
        nb = -(-k // JIT_BLOCK)
        pad = nb * JIT_BLOCK - k
        # the block with final states as accumulators (for the outer mapaccum) and the histories as outputs
        bsyms = [ca.MX.sym(blk.name_in(i), blk.sparsity_in(i)) for i in range(blk.n_in())]
        bres = list(blk(*bsyms))
        hist = bres[:na] if pad else []  # state histories, only needed to stop inside the last block
        wrap = ca.Function("loop_block_acc", bsyms, [bres[i][:, JIT_BLOCK - 1] for i in range(na)] + bres[na:] + hist)
        outer = wrap.mapaccum("loop_blocks", nb, na)
        syms, args = [], []
        for i in range(st.n_in()):
            rows = st.size1_in(i)
            if i < na or i in self.per_run:
                sym = ca.MX.sym(st.name_in(i), rows, 1)
                args.append(sym if i < na else ca.repmat(sym, 1, nb * JIT_BLOCK))
            else:
                sym = ca.MX.sym(st.name_in(i), rows, k)
                args.append(ca.horzcat(sym, ca.repmat(sym[:, k - 1], 1, pad)) if pad else sym)
            syms.append(sym)
        res = outer(*args)
        n_rec = st.n_out() - na
        outs = [res[na + n_rec + i][:, k - 1] if pad else res[i][:, nb - 1] for i in range(na)]
        outs += [r[:, :k] if pad else r for r in res[na : na + n_rec]]
        names_in = [st.name_in(i) for i in range(st.n_in())]
        names_out = [st.name_out(i) for i in range(st.n_out())]
        return ca.Function(f"loop_chunk{k}", syms, outs, names_in, names_out)

    def batch_fn(self, k: int, runs: int, threads: int = 1) -> ca.Function:
        """``k``-step chunk mapped over ``runs`` runs (shared per-step inputs not mapped), cached in-process.

        Parameters
        ----------
        k : int
            Controller steps of the chunk.
        runs : int
            Number of runs evaluated by one call.
        threads : int, default 1
            CasADi threads of the map (> 1: a ``"thread"`` map, else serial).

        Returns
        -------
        casadi.Function
            The chunk Function (per-run inputs and outputs concatenated along the columns).
        """
        key = (k, runs, threads)
        if key not in self._fns:
            base = self._base(k)
            if runs == 1:
                fn = base
            else:
                opts = {"max_num_threads": int(threads)} if threads > 1 else {}
                mode = "thread" if threads > 1 else "serial"
                fn = base.map(f"loop_batch{k}", mode, runs, list(self.shared), [], opts)
            self._fns[key] = fn
            while len(self._fns) > 16:
                self._fns.popitem(last=False)
        return self._fns[key]

    def _base(self, k):
        key = ("base", k)
        if key not in self._fns:
            self._fns[key] = self._chunk_fn(k)
        return self._fns[key]

    def run(self, state, per_run, shared, per_step_source=None, on_records=None, threads: int = 1) -> dict:
        """Evaluate ``N`` controller steps for ``R`` runs, chunk by chunk (one CasADi call per chunk).

        Parameters
        ----------
        state : list of ``n_accum`` arrays (R, size)
            Initial carried states (not modified).
        per_run : list of arrays (R, size), in the order of ``layout[2]``
        shared : list of arrays (N, size), in the order of ``layout[1]`` (e.g. t (N,), sticks (N, 4))
        per_step_source : callable ``(steps) -> list of arrays (R, steps, size)``, optional
            The next block of the remaining inputs (e.g. noise) for every run, called once per chunk in
            time order.
        on_records : callable ``(start, records)``, optional
            Receives each chunk's remaining outputs as arrays (R, steps, size), first sample ``start``.
        threads : int
            Python threads; the runs are split into that many contiguous groups.

        Returns
        -------
        dict
            ``state`` (final carried states), ``run_s`` (wall), ``cpu_s`` (process CPU time, all threads)
            and ``build_s``, in s.
        """
        cur = [np.ascontiguousarray(a, dtype=float) for a in state]
        runs = cur[0].shape[0]
        n_total = len(shared[0])
        na, n_in = self.n_accum, self.step.n_in()
        other = [i for i in range(na, n_in) if i not in self.shared and i not in self.per_run]
        run_s = build_s = cpu_s = 0.0
        # runs split into contiguous groups, one serial map per group, evaluated in Python threads (CasADi
        # releases the GIL during the call; its own "thread" map costs more CPU time with a jit step)
        n_groups = max(1, min(int(threads), runs))
        bounds = np.linspace(0, runs, n_groups + 1).round().astype(int)
        groups = [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
        pool = ThreadPoolExecutor(max_workers=n_groups) if n_groups > 1 else None
        per_run_idx = set(range(na)) | set(self.per_run) | set(other)

        def part(args, a, b):
            return [x[a:b] if i in per_run_idx else x for i, x in enumerate(args)]

        start = 0
        while start < n_total:
            k = min(self.chunk, n_total - start)
            tb = time.perf_counter()
            fns = [self.batch_fn(k, b - a, 1) for a, b in groups]
            build_s += time.perf_counter() - tb
            args = [None] * n_in
            args[:na] = cur
            for i, a in zip(self.shared, shared, strict=True):
                args[i] = a[start : start + k]
            for i, a in zip(self.per_run, per_run, strict=True):
                args[i] = a
            if other:
                for i, a in zip(other, per_step_source(k), strict=True):
                    args[i] = a
            tr, tc = time.perf_counter(), time.process_time()
            if pool is None:
                out = call_buffered(fns[0], args)
            else:
                jobs = [pool.submit(call_buffered, f, part(args, a, b)) for f, (a, b) in zip(fns, groups, strict=True)]
                outs = [j.result() for j in jobs]
                out = [np.concatenate([o[i] for o in outs], axis=0) for i in range(len(outs[0]))]
            run_s += time.perf_counter() - tr
            cpu_s += time.process_time() - tc
            cur = [o.reshape(runs, -1) for o in out[:na]]
            if on_records is not None:
                on_records(start, [o.reshape(runs, k, -1) for o in out[na:]])
            start += k
        if pool is not None:
            pool.shutdown()
        return {"state": cur, "run_s": run_s, "cpu_s": cpu_s, "build_s": build_s}


# In-process cache of runners per configuration (strong references keep the controller ids valid).
_RUNNERS: OrderedDict = OrderedDict()
_RUNNERS_SIZE = 8


def get_runner(
    vehicle,
    controller,
    substeps,
    sensor_structure,
    *,
    records="full",
    jit=False,
    cache_dir=None,
    chunk=DEFAULT_CHUNK,
    failure_modes=None,
):
    """Return the cached ``(ChunkRunner, SensorModel, ParametricPlant, info)`` of one configuration.

    The key is the nominal vehicle (without its damping, a numeric input), the controller object, the plant
    substeps, the sensor structure, the record kind, jit, the chunk size and the per-motor failure modes
    (:func:`relaxhover.failures.failure_modes`; None = all ``brake``); never the duration.
    ``info["compile_s_now"]`` is the gcc time spent in this call (0 when cached).

    Parameters
    ----------
    vehicle : Vehicle
        Nominal vehicle of the plant.
    controller : object with ``Ts``, ``nxc``, ``step`` and ``diag_names``
        The controller (see :func:`build_loop_step`; ``Ts`` in s); part of the key by identity.
    substeps : int
        Plant Heun steps per controller step.
    sensor_structure : tuple
        :meth:`relaxhover.sensors.SensorConfig.structure`.
    records : {"full", "light", "metrics"}, default "full"
        Records of each step (:func:`build_loop_step`).
    jit : bool, default False
        gcc-compile the step blocks (:class:`ChunkRunner`).
    cache_dir : str or Path, optional
        jit cache folder (default :func:`relaxhover.jit.default_cache_dir`).
    chunk : int, default DEFAULT_CHUNK
        Controller steps per chunk.
    failure_modes : tuple of str, optional
        Per-motor failure mode; None = all ``brake``.

    Returns
    -------
    runner : ChunkRunner
    sensors : SensorModel
    plant : ParametricPlant
    info : dict
        The runner's jit ``info`` (:func:`relaxhover.jit.compile_function`) plus ``compile_s_now`` (s) and
        ``reused_in_process`` (bool).
    """
    pplant = ParametricPlant(vehicle, failure_modes)
    vdict = vehicle.to_dict()
    vdict.pop("rotational_damping", None)
    key = (
        json.dumps(to_jsonable(vdict), sort_keys=True),
        id(controller),
        int(substeps),
        tuple(sensor_structure),
        records,
        bool(jit),
        str(cache_dir),
        int(chunk),
        pplant.failure_modes,
    )
    if key in _RUNNERS:
        _RUNNERS.move_to_end(key)
        entry = _RUNNERS[key]
        info = dict(entry[1].info, compile_s_now=0.0, reused_in_process=True)
        info["cached"] = info["cached"] or info["jit"]
        return entry[1], entry[2], entry[3], info
    sensors = SensorModel(sensor_structure, StateLayout(vehicle.n_rotors), float(controller.Ts), int(substeps))
    step = build_loop_step(pplant, controller, int(substeps), sensors, records=records)
    layout = METRICS_LAYOUT if records == "metrics" else LOOP_LAYOUT
    runner = ChunkRunner(step, chunk=chunk, jit=jit, cache_dir=cache_dir, layout=layout)
    _RUNNERS[key] = (controller, runner, sensors, pplant)
    while len(_RUNNERS) > _RUNNERS_SIZE:
        _RUNNERS.popitem(last=False)
    return runner, sensors, pplant, dict(runner.info, compile_s_now=runner.info["compile_s"], reused_in_process=False)
