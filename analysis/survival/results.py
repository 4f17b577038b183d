"""Running a sweep and its results: the tidy per-run table, ``summary.json``, files and progress.

Output folder (written into a temporary sibling folder and renamed into place only when complete; an
existing sweep folder is replaced, any other existing non-empty folder is refused before work starts):

* ``sweep.npz`` + ``sweep.meta.json``: one array per column of the run table, the plan in the metadata;
* ``sweep.csv``: the same table, one row per run (floats written with ``repr``: they read back exactly);
* ``summary.json``: per grid cell the survival probability, its 95 % Wilson interval, the altitude-loss
  quantiles and the lost reasons (:mod:`analysis.survival.stats`), and the same over all runs;
* ``survival_<sign>_<controller>[...].png``: heat maps of the survival probability over delay x damping.

Columns: ``run``, ``cell``, ``sample``, ``seed``; the settings of every dimension (``delay`` s,
``damping_x/y/z`` N m s/rad, ``gyro_sign``, ``controller``, sensor settings); ``factor_<parameter>[_i]`` for
each uncertain parameter (``_x/_y/_z`` inertia axes, ``_1.._n`` rotors); the metrics of
:data:`analysis.survival.runs.ROW_METRICS` (m, rad/s, s); ``lost``, ``lost_kind`` and ``lost_reason``.
"""

from __future__ import annotations

import csv
import io
import os
import shutil
import sys
import tempfile
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from analysis.survival.runs import ROW_METRICS, SweepContext, run_chunk
from analysis.survival.stats import cell_statistics, lost_kind
from relaxhover.errors import InputError

__all__ = ["SweepResult", "run_sweep", "compute_summary", "Progress", "prepare_output", "PARAM_COLUMNS"]

PARAM_COLUMNS = (
    "delay",
    "damping_x",
    "damping_y",
    "damping_z",
    "gyro_sign",
    "failure_mode",
    "controller",
    "gyro_range",
    "gyro_noise",
    "gyro_bias",
    "gyro_delay",
    "accel_range",
    "accel_noise",
    "attitude",
    "attitude_gain",
)
_INT_COLUMNS = ("run", "cell", "sample", "seed")
_STR_COLUMNS = ("gyro_sign", "failure_mode", "controller", "attitude", "lost_kind", "lost_reason")
_BOOL_COLUMNS = ("lost",)


def _factor_columns(plan) -> list[tuple[str, str, int]]:
    """``(column, parameter, element)`` for every uncertain parameter of ``plan``."""
    from analysis.survival.plan import sample_factors

    out = []
    f = sample_factors(0, 0, {}, plan.vehicle.n_rotors)
    for key in plan.uncertainty:
        n = f[key].size
        names = ("x", "y", "z") if key == "inertia" else [str(i + 1) for i in range(n)]
        out += [(f"factor_{key}" + ("" if n == 1 else f"_{names[i]}"), key, i) for i in range(n)]
    return out


def _table(plan, rows: list[dict]) -> dict[str, np.ndarray]:
    points = plan.points()
    cols: dict[str, np.ndarray] = {
        "run": np.array([p.index for p in points], dtype=np.int64),
        "cell": np.array([p.cell for p in points], dtype=np.int64),
        "sample": np.array([p.sample for p in points], dtype=np.int64),
        "seed": np.array([p.seed for p in points], dtype=np.int64),
    }
    for c in PARAM_COLUMNS:
        vals = [p.params[c] for p in points]
        cols[c] = np.array(vals, dtype=str) if c in _STR_COLUMNS else np.array(vals, dtype=float)
    for col, key, i in _factor_columns(plan):
        cols[col] = np.array([p.factors[key][i] for p in points], dtype=float)
    for m in ROW_METRICS:
        cols[m] = np.array([r[m] for r in rows], dtype=float)
    cols["lost"] = np.array([r["lost"] for r in rows], dtype=bool)
    cols["lost_kind"] = np.array([lost_kind(r["lost_reason"]) for r in rows], dtype=str)
    cols["lost_reason"] = np.array([r["lost_reason"] for r in rows], dtype=str)
    return cols


def compute_summary(plan_dict: dict, cols: dict) -> dict:
    """``summary.json`` of a sweep from its plan (:meth:`SweepPlan.to_dict`) and run table.

    Parameters
    ----------
    plan_dict : dict
        :meth:`~analysis.survival.plan.SweepPlan.to_dict` of the plan (``vary``, ``base``, ``samples``,
        ``uncertainty``, ``seed``, ``scenario``).
    cols : dict of str -> ndarray
        The run table (module docstring); ``cell``, ``lost``, ``max_altitude_loss`` (m) and ``lost_kind``
        are used.

    Returns
    -------
    dict
        ``grid``, the plan's base values and Monte Carlo, per cell and ``overall`` the statistics of
        :func:`analysis.survival.stats.cell_statistics`, and the ``definitions``.
    """
    vary = [(name, list(values)) for name, values in plan_dict["vary"]]
    shape = [len(v) for _, v in vary]
    n_cells = int(np.prod(shape, dtype=int))
    cells = []
    for c in range(n_cells):
        sel = cols["cell"] == c
        idx = np.unravel_index(c, shape) if vary else ()
        params = {name: values[i] for (name, values), i in zip(vary, idx, strict=True)}
        st = cell_statistics(cols["lost"][sel], cols["max_altitude_loss"][sel], cols["lost_kind"][sel])
        cells.append({"cell": c, "params": params, **st})
    return {
        "grid": [[name, values] for name, values in vary],
        "base": plan_dict["base"],
        "samples": plan_dict["samples"],
        "uncertainty": plan_dict["uncertainty"],
        "seed": plan_dict["seed"],
        "cells": cells,
        "overall": cell_statistics(cols["lost"], cols["max_altitude_loss"], cols["lost_kind"]),
        "definitions": {
            "scenario": plan_dict["scenario"],
            "survival_probability": "fraction of the runs of a cell that are not lost (relaxhover.metrics)",
            "wilson95": "95 % Wilson score interval of the survival probability",
            "altitude_loss_quantiles": "empirical quantiles (inverted CDF) of max_t z(t) - z(0), m; "
            "a non-finite run counts as infinite (null)",
        },
    }


@dataclass(frozen=True, eq=False)
class SweepResult:
    """The outcome of a sweep.

    Attributes
    ----------
    columns : dict of str -> (n_runs,) ndarray
        The run table (see the module docstring), rows in run-index order.
    meta : dict
        ``plan`` (:meth:`SweepPlan.to_dict`), ``executor``, ``timing``, ``versions``.
    summary : dict
        Content of ``summary.json``.
    """

    columns: dict
    meta: dict
    summary: dict

    def to_npz(self, path) -> Path:
        """Write the table to ``path`` (.npz) and the metadata to ``path.meta.json`` (atomic)."""
        from relaxhover.io import save_npz

        return save_npz(path, self.columns, self.meta)

    @classmethod
    def from_npz(cls, path) -> SweepResult:
        """Load a result written by :meth:`to_npz` (the summary is recomputed from the table)."""
        from relaxhover.io import load_npz

        cols, meta = load_npz(path)
        if "plan" not in meta or "lost" not in cols:
            raise InputError(f"{path}: not a relaxhover sweep result")
        return cls(cols, meta, compute_summary(meta["plan"], cols))

    def csv_text(self) -> str:
        """Return the run table as CSV text (header + one row per run)."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        names = list(self.columns)
        w.writerow(names)
        cols = [self.columns[n] for n in names]
        for i in range(len(cols[0]) if cols else 0):
            w.writerow([_cell(c[i]) for c in cols])
        return buf.getvalue()

    def to_csv(self, path) -> Path:
        """Write :meth:`csv_text` atomically."""
        from relaxhover.io import atomic_write_text

        return atomic_write_text(path, self.csv_text())


def _cell(v) -> str:
    if isinstance(v, np.bool_ | bool):
        return "True" if v else "False"
    if isinstance(v, np.integer):
        return str(int(v))
    if isinstance(v, np.floating | float):
        return repr(float(v))
    return str(v)


def read_csv(path) -> dict[str, np.ndarray]:
    """Read a ``sweep.csv`` back into columns with the dtypes of :attr:`SweepResult.columns`."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    names, body = rows[0], rows[1:]
    out = {}
    for j, n in enumerate(names):
        vals = [r[j] for r in body]
        if n in _INT_COLUMNS:
            out[n] = np.array([int(v) for v in vals], dtype=np.int64)
        elif n in _BOOL_COLUMNS:
            out[n] = np.array([v == "True" for v in vals], dtype=bool)
        elif n in _STR_COLUMNS:
            out[n] = np.array(vals, dtype=str)
        else:
            out[n] = np.array([float(v) for v in vals], dtype=float)
    return out


class Progress:
    """Progress of a sweep: a tqdm bar on a terminal, plain log lines otherwise, or nothing.

    Parameters
    ----------
    total : int
        Runs.
    mode : {"auto", "bar", "log", "off"} or callable
        ``auto``: a bar when ``stream`` is a terminal and tqdm is installed, else log lines; a callable
        receives the log lines instead.
    stream : file-like, optional
        Where the bar or the log lines go (default ``sys.stderr``).
    label : str
        Description of the bar and prefix of the log lines.
    """

    def __init__(self, total: int, mode="auto", stream=None, label="relaxhover sweep"):
        self.total, self.done, self.lost = int(total), 0, 0
        self.stream = stream or sys.stderr
        self.label = label
        self.t0 = time.perf_counter()
        self._bar = None
        self._emit = mode if callable(mode) else None
        self._next = 0.0
        if mode == "auto":
            mode = "bar" if getattr(self.stream, "isatty", lambda: False)() else "log"
        if mode == "bar":
            try:
                from tqdm import tqdm

                self._bar = tqdm(total=self.total, unit="run", desc=label, file=self.stream, dynamic_ncols=True)
            except ImportError:
                mode = "log"
        self.mode = "callback" if self._emit else mode

    def update(self, n_runs: int, n_lost: int = 0):
        """Count ``n_runs`` more finished runs (``n_lost`` of them lost).

        Parameters
        ----------
        n_runs : int
            Runs finished since the last call.
        n_lost : int
            How many of them are lost.
        """
        self.done += n_runs
        self.lost += n_lost
        if self._bar is not None:
            self._bar.update(n_runs)
            self._bar.set_postfix(lost=self.lost, refresh=False)
            return
        if self.mode == "off":
            return
        frac = self.done / max(self.total, 1)
        if frac + 1e-12 >= self._next or self.done == self.total:
            self._next = min(1.0, np.floor(frac * 10 + 1e-9) / 10 + 0.1)
            msg = (
                f"{self.label}: {self.done}/{self.total} runs ({100 * frac:.0f} %), {self.lost} lost, "
                f"{time.perf_counter() - self.t0:.1f} s"
            )
            if self._emit is not None:
                self._emit(msg)
            else:
                print(msg, file=self.stream, flush=True)

    def close(self):
        """Finish the bar."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None


def prepare_output(out) -> Path:
    """Check that ``out`` can be written and create the temporary sibling folder the sweep writes into.

    Raises InputError when ``out`` is a file, a non-empty folder that is not a sweep output, or its parent
    folder is missing or not writable.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not (out / "sweep.npz").exists():
        raise InputError(f"--out {out}: folder exists and is not a sweep output; choose another folder")
    parent = out.absolute().parent
    if not parent.is_dir():
        raise InputError(f"--out {out}: parent folder {parent} does not exist")
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=parent))
    except OSError as exc:
        raise InputError(f"--out {out}: cannot write in {parent} ({exc.strerror or exc})") from None
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)  # mkdtemp creates 0700; the published folder gets the usual permissions
    return tmp


def _commit_output(tmp: Path, out: Path):
    out = Path(out)
    if out.exists():
        old = out.with_name(f".{out.name}.old-{uuid.uuid4().hex[:8]}")
        os.rename(out, old)
        os.rename(tmp, out)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.rename(tmp, out)


def run_sweep(plan, executor=None, out=None, progress="auto", plots: bool = True) -> SweepResult:
    """Run every point of ``plan`` and (optionally) write the output folder ``out``.

    Parameters
    ----------
    plan : SweepPlan
        The sweep (:func:`analysis.survival.plan.make_plan`).
    executor : executor of :mod:`analysis.survival.executors`, optional
        Default: a local process pool over every CPU (closed afterwards; a given executor is left open).
    out : str or Path, optional
        Output folder; checked (and a temporary sibling created) before any run starts.
    progress : "auto", "bar", "log", "off" or callable
        See :class:`Progress`.
    plots : bool
        Write the heat maps.

    Returns
    -------
    SweepResult
        The run table in run-index order, its metadata and summary.

    Raises
    ------
    InputError
        If ``out`` cannot be written (:func:`prepare_output`), before any run starts.
    """
    from analysis.survival.executors import make_executor, run_tasks
    from analysis.survival.plan import base_failure_times
    from relaxhover.io import versions, write_json

    tmp = prepare_output(out) if out is not None else None
    own = executor is None
    try:
        executor = make_executor() if own else executor
        _, _, double, third = base_failure_times()
        # one thread per batch call inside a pool of workers (the pool uses the cores), else every CPU
        threads = None if executor.name == "serial" else 1
        ctx = SweepContext(
            plan.vehicle,
            plan.duration,
            plan.first_failure_s,
            double,
            third,
            plan.plant_rate,
            plan.jit,
            plan.criteria,
            threads,
        )
        chunks = plan.chunks()
        arglist = [(ctx, plan.points(c)) for c in chunks]
        bar = Progress(plan.n_runs, progress)
        t0 = time.perf_counter()
        try:
            results = run_tasks(
                run_chunk,
                arglist,
                executor,
                on_result=lambda i, rows, *_: bar.update(len(rows), sum(r["lost"] for r in rows)),
            )
        finally:
            bar.close()
        wall = time.perf_counter() - t0
        rows = [r for chunk in results for r in chunk]
        cols = _table(plan, rows)
        plan_dict = plan.to_dict()
        meta = {
            "kind": "relaxhover.sweep",
            "plan": plan_dict,
            "executor": executor.describe(),
            "timing": {"wall_s": wall, "runs": plan.n_runs, "chunks": len(chunks)},
            "versions": versions(),
        }
        result = SweepResult(cols, meta, compute_summary(plan_dict, cols))
        if tmp is not None:
            result.to_npz(tmp / "sweep.npz")
            result.to_csv(tmp / "sweep.csv")
            write_json(tmp / "summary.json", result.summary)
            if plots:
                from analysis.survival.plots import save_heatmaps

                save_heatmaps(result.summary, tmp)
            _commit_output(tmp, Path(out))
            tmp = None
        return result
    finally:
        if own and executor is not None:
            executor.close()
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
