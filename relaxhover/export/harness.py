"""Compile and drive an exported controller from Python: batch replay, closed loop in C, timing.

:func:`build_harness` compiles ``NAME.c`` together with a small harness into a shared library loaded
with ctypes. The harness has three entry points, each a loop in C (Python calls it once):

* ``NAME_replay(n, x_ctrl, meas, sticks, u_cmd, x_ctrl_next, diag)``: ``n`` independent steps on the
  rows of double arrays (converted to ``NAME_real`` per step);
* ``NAME_sil_run(n, x0, xc0, sticks, fail_time, fail_slew, ts, gyro_range, x_rec, u_rec)``: the closed
  loop of the C step with the plant of :func:`relaxhover.simulate.build_step_function` (same Heun
  sub-steps and failure factors, CasADi C code of the plant in ``NAME_plant.c``), recording ``x_k`` and
  ``u_cmd,k`` as the simulator does; the body rates the step reads are clipped to ``+-gyro_range``
  (rad/s, the gyro range of :mod:`relaxhover.sensors`; ``inf`` for none);
* ``NAME_bench(reps, n, ...)``: ``reps`` passes of the replay, wall time in seconds (``clock_gettime``).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
from pathlib import Path
from types import SimpleNamespace

import casadi as ca
import numpy as np

from ..errors import InputError

__all__ = [
    "STRICT_FLAGS",
    "find_compiler",
    "plant_step_function",
    "plant_source",
    "harness_source",
    "build_harness",
    "CHarness",
    "undefined_symbols",
    "text_size",
    "MATH_SYMBOLS",
]

#: flags the export must compile cleanly with
STRICT_FLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror")

_MATH_BASE = (
    "acos asin atan atan2 cos sin tan acosh asinh atanh cosh sinh tanh exp exp2 expm1 log log10 log1p log2 "
    "pow sqrt cbrt hypot erf erfc fabs floor ceil round trunc fmod fmin fmax copysign nearbyint rint lround "
    "lrint remainder frexp ldexp modf"
).split()
#: C99 <math.h> functions in double, float and long double form, plus ``sincos``/``sincosf``, which gcc
#: substitutes for a ``sin`` and a ``cos`` of the same argument (libm on glibc and newlib)
MATH_SYMBOLS = frozenset(
    _MATH_BASE + [s + "f" for s in _MATH_BASE] + [s + "l" for s in _MATH_BASE] + ["sincos", "sincosf"]
)


def find_compiler(cc: str | None = None) -> str | None:
    """Path of the C compiler (``cc``, ``$CC`` or gcc), or None."""
    return shutil.which(cc or os.environ.get("CC") or "gcc")


def _run(cmd, cwd=None):
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd))} failed:\n{proc.stderr.strip()}")
    return proc.stdout


def undefined_symbols(obj) -> list[str]:
    """Undefined symbols of an object file (``nm -u``)."""
    out = _run(["nm", "-u", str(obj)])
    return sorted({line.split()[-1] for line in out.splitlines() if line.strip()})


def text_size(obj) -> dict:
    """``size`` of an object file: ``text``, ``data``, ``bss`` bytes."""
    out = _run(["size", str(obj)]).splitlines()
    vals = out[1].split()
    return {"text": int(vals[0]), "data": int(vals[1]), "bss": int(vals[2])}


def plant_step_function(vehicle, gyro_sign: str, ts: float, plant_rate: float, name: str) -> ca.Function:
    """Plant over one controller step, exactly as in the simulator's closed-loop step.

    ``name(u_cmd[n], x[nx], t, fail_time[n], fail_slew[n]) -> x_next[nx]``: the ``m`` Heun sub-steps of
    :func:`relaxhover.simulate.build_step_function` with ``u_cmd`` held and the failure factors applied.

    Parameters
    ----------
    vehicle : Vehicle
        With the damping of the scenario already applied.
    gyro_sign : {"physical", "paper"}
        Gyroscopic sign of the plant (docs/model.md §M4).
    ts : float
        Controller sample time, s.
    plant_rate : float
        Heun rate, Hz.
    name : str
        Name of the Function (the C symbol of the plant code).

    Returns
    -------
    casadi.Function
        ``name(u_cmd, x, t, fail_time, fail_slew) -> x_next``: duty commands (dimensionless), plant state
        (:class:`relaxhover.plant.StateLayout`), time (s), per-motor failure times (s) and slews (1/s).
    """
    from ..plant import Plant
    from ..simulate import build_step_function, substeps_for

    plant = Plant(vehicle, gyro_sign=gyro_sign)
    n = plant.n_rotors
    xc = ca.SX.sym("u", n)
    # a pass-through "controller" whose state is the command: the simulator's step then is the plant alone
    stub_step = ca.Function("hold", [xc, ca.SX.sym("x", plant.nx), ca.SX.sym("s", 4)], [xc, xc, ca.SX(0, 1)])
    stub = SimpleNamespace(Ts=ts, nxc=n, step=stub_step)
    cl = build_step_function(plant, stub, substeps_for(plant_rate, ts))
    u = ca.SX.sym("u_cmd", n)
    x = ca.SX.sym("x", plant.nx)
    t = ca.SX.sym("t")
    ft = ca.SX.sym("fail_time", n)
    fs = ca.SX.sym("fail_slew", n)
    out = cl(u, x, t, ca.SX.zeros(4), ft, fs)
    return ca.Function(name, [u, x, t, ft, fs], [out[1]], ["u_cmd", "x", "t", "fail_time", "fail_slew"], ["x_next"])


def plant_source(fn: ca.Function) -> str:
    """CasADi C code of the plant Function (double precision, self-contained)."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{fn.name()}.c", {"with_header": False, "prefix": fn.name(), "casadi_int": "int"})
        cg.add(fn)
        cg.generate(tmp + os.sep)
        return (Path(tmp) / f"{fn.name()}.c").read_text()


def harness_source(prefix: str, meas_index, plant_nx: int, plant_name: str | None, gyro_index=()) -> str:
    """C text of the harness (see the module docstring); ``plant_name`` None leaves out ``NAME_sil_run``.

    ``gyro_index``: plant-state indices of the body rates (clipped to the gyro range in ``NAME_sil_run``).

    Parameters
    ----------
    prefix : str
        C name prefix of the export (``prefix_step``, ``PREFIX_NX``, ...).
    meas_index : sequence of int
        Plant-state indices (:class:`relaxhover.plant.StateLayout`) that form ``meas``, in order.
    plant_nx : int
        Size of the plant state.
    plant_name : str or None
        C symbol of the plant Function (:func:`plant_step_function`); None: no closed loop in C.
    gyro_index : sequence of int
        Plant-state indices of the body rates (FRD, rad/s).

    Returns
    -------
    str
        C source of the harness.
    """
    P = prefix.upper()
    idx = ", ".join(str(int(i)) for i in meas_index)
    gyro = {int(j) for j in gyro_index}
    is_gyro = ", ".join("1" if int(j) in gyro else "0" for j in meas_index)
    sil = ""
    if plant_name:
        sil = f"""
int {plant_name}(const double** arg, double** res, int* iw, double* w, int mem);

static const int meas_index[{P}_NM] = {{{idx}}};
static const int meas_is_gyro[{P}_NM] = {{{is_gyro}}};

int {prefix}_sil_run(int n, const double* x0, const double* xc0, const double* sticks, const double* ftime,
                     const double* fslew, double ts, double gyro_range, double* x_rec, double* u_rec) {{
  double x[{plant_nx}], xn[{plant_nx}], t, ud[{P}_NU];
  {prefix}_real xc[{P}_NX], xcn[{P}_NX], meas[{P}_NM], st[{P}_NS], u[{P}_NU];
  const double* arg[5];
  double* res[1];
  int k, i;
  for (i = 0; i < {plant_nx}; ++i) x[i] = x0[i];
  for (i = 0; i < {P}_NX; ++i) xc[i] = ({prefix}_real)xc0[i];
  for (k = 0; k < n; ++k) {{
    t = (double)k * ts;
    for (i = 0; i < {plant_nx}; ++i) x_rec[k * {plant_nx} + i] = x[i];
    for (i = 0; i < {P}_NM; ++i) {{
      double y = x[meas_index[i]];
      if (meas_is_gyro[i]) y = fmin(fmax(y, -gyro_range), gyro_range); /* the sensor model's clip */
      meas[i] = ({prefix}_real)y;
    }}
    for (i = 0; i < {P}_NS; ++i) st[i] = ({prefix}_real)sticks[k * {P}_NS + i];
    if ({prefix}_step(xc, meas, st, u, xcn)) return -1;
    for (i = 0; i < {P}_NU; ++i) u_rec[k * {P}_NU + i] = ud[i] = (double)u[i];
    arg[0] = ud; arg[1] = x; arg[2] = &t; arg[3] = ftime; arg[4] = fslew;
    res[0] = xn;
    if ({plant_name}(arg, res, 0, 0, 0)) return -2;
    for (i = 0; i < {plant_nx}; ++i) x[i] = xn[i];
    for (i = 0; i < {P}_NX; ++i) xc[i] = xcn[i];
  }}
  return 0;
}}
"""
    return f"""#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <time.h>
#include "{prefix}.h"

int {prefix}_replay(int n, const double* x_ctrl, const double* meas, const double* sticks, double* u_cmd,
                    double* x_ctrl_next, double* diag) {{
  {prefix}_real xc[{P}_NX], ms[{P}_NM], st[{P}_NS], u[{P}_NU], xn[{P}_NX], d[{P}_ND + 1];
  int k, i;
  for (k = 0; k < n; ++k) {{
    for (i = 0; i < {P}_NX; ++i) xc[i] = ({prefix}_real)x_ctrl[k * {P}_NX + i];
    for (i = 0; i < {P}_NM; ++i) ms[i] = ({prefix}_real)meas[k * {P}_NM + i];
    for (i = 0; i < {P}_NS; ++i) st[i] = ({prefix}_real)sticks[k * {P}_NS + i];
    if ({prefix}_step_diag(xc, ms, st, u, xn, d)) return -1;
    for (i = 0; i < {P}_NU; ++i) u_cmd[k * {P}_NU + i] = (double)u[i];
    for (i = 0; i < {P}_NX; ++i) x_ctrl_next[k * {P}_NX + i] = (double)xn[i];
    for (i = 0; i < {P}_ND; ++i) diag[k * {P}_ND + i] = (double)d[i];
  }}
  return 0;
}}

double {prefix}_bench(int reps, int n, const double* x_ctrl, const double* meas, const double* sticks,
                      double* u_cmd, double* x_ctrl_next, double* diag) {{
  struct timespec a, b;
  int r;
  clock_gettime(CLOCK_MONOTONIC, &a);
  for (r = 0; r < reps; ++r) {prefix}_replay(n, x_ctrl, meas, sticks, u_cmd, x_ctrl_next, diag);
  clock_gettime(CLOCK_MONOTONIC, &b);
  return (double)(b.tv_sec - a.tv_sec) + 1e-9 * (double)(b.tv_nsec - a.tv_nsec);
}}
{sil}"""


_DP = ctypes.POINTER(ctypes.c_double)


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(_DP)


class CHarness:
    """ctypes front end of a compiled harness library (see :func:`build_harness`).

    Parameters
    ----------
    so_path : str or Path
        Shared library of the harness.
    prefix : str
        C name prefix of the export.
    nx, nm, ns, nu, nd : int
        Sizes of the controller state, measurement, sticks, command and diagnostics vectors.
    plant_nx : int, optional
        Size of the plant state if the library has ``NAME_sil_run``, else None.
    """

    def __init__(self, so_path, prefix: str, nx: int, nm: int, ns: int, nu: int, nd: int, plant_nx=None):
        self.path = str(so_path)
        self.lib = ctypes.CDLL(self.path)
        self.prefix = prefix
        self.nx, self.nm, self.ns, self.nu, self.nd, self.plant_nx = nx, nm, ns, nu, nd, plant_nx
        self.core_object = None  # object file of NAME.c (set by build_harness)
        self._replay = getattr(self.lib, f"{prefix}_replay")
        self._replay.restype = ctypes.c_int
        self._bench = getattr(self.lib, f"{prefix}_bench")
        self._bench.restype = ctypes.c_double

    @staticmethod
    def _rows(a, cols):
        a = np.ascontiguousarray(a, dtype=float)
        if a.ndim != 2 or a.shape[1] != cols:
            raise ValueError(f"expected an (N, {cols}) array, got {a.shape}")
        return a

    def _io(self, x_ctrl, meas, sticks):
        xc = self._rows(x_ctrl, self.nx)
        ms = self._rows(meas, self.nm)
        st = self._rows(sticks, self.ns)
        n = xc.shape[0]
        if ms.shape[0] != n or st.shape[0] != n:
            raise ValueError("x_ctrl, meas and sticks need the same number of rows")
        return n, xc, ms, st, np.empty((n, self.nu)), np.empty((n, self.nx)), np.empty((n, max(self.nd, 1)))

    def replay(self, x_ctrl, meas, sticks):
        """Run the C step on every row: ``(u_cmd, x_ctrl_next, diag)`` arrays.

        Parameters
        ----------
        x_ctrl : (N, nx) array_like
            Controller states.
        meas : (N, nm) array_like
            Measurements (plant-state entries ``meas_index``: FRD body velocity m/s, FRD body rates rad/s,
            quaternion q_bg, NED position m).
        sticks : (N, ns) array_like
            Stick inputs in [-1, 1], dimensionless.

        Returns
        -------
        u_cmd : (N, nu) ndarray
            Duty commands (dimensionless).
        x_ctrl_next : (N, nx) ndarray
            Next controller states.
        diag : (N, nd) ndarray
            Diagnostics.
        """
        n, xc, ms, st, u, xn, d = self._io(x_ctrl, meas, sticks)
        rc = self._replay(ctypes.c_int(n), _ptr(xc), _ptr(ms), _ptr(st), _ptr(u), _ptr(xn), _ptr(d))
        if rc != 0:
            raise RuntimeError(f"{self.prefix}_replay returned {rc}")
        return u, xn, d[:, : self.nd]

    def bench(self, x_ctrl, meas, sticks, reps: int) -> float:
        """Wall time per step, s, over ``reps`` passes of the rows.

        Parameters
        ----------
        x_ctrl, meas, sticks : (N, nx), (N, nm), (N, ns) array_like
            Step inputs, as in :meth:`replay`.
        reps : int
            Number of passes over the N rows.

        Returns
        -------
        float
            Mean wall time of one step, s (``clock_gettime(CLOCK_MONOTONIC)``).
        """
        n, xc, ms, st, u, xn, d = self._io(x_ctrl, meas, sticks)
        secs = self._bench(
            ctypes.c_int(reps), ctypes.c_int(n), _ptr(xc), _ptr(ms), _ptr(st), _ptr(u), _ptr(xn), _ptr(d)
        )
        return secs / (reps * n)

    def closed_loop(self, n_steps: int, x0, xc0, sticks, fail_time, fail_slew, ts: float, gyro_range_deg_s=None):
        """Run the closed loop in C (``NAME_sil_run``): recorded plant states ``(n, nx)`` and commands ``(n, nu)``.

        ``gyro_range_deg_s``: the step reads the body rates clipped to this range (the gyro range of
        :class:`relaxhover.sensors.SensorConfig`, deg/s); None: the true rates.

        Parameters
        ----------
        n_steps : int
            Number of controller steps.
        x0 : (plant_nx,) array_like
            Initial plant state (:class:`relaxhover.plant.StateLayout`).
        xc0 : (nx,) array_like
            Initial controller state.
        sticks : (n_steps, ns) array_like
            Stick inputs of every step, in [-1, 1].
        fail_time : (nu,) array_like
            Failure time of each motor, s (:func:`relaxhover.failures.failure_arrays`).
        fail_slew : (nu,) array_like
            Falling slew of each motor's failure factor, 1/s.
        ts : float
            Controller sample time, s: step k runs at ``t = k ts`` (the time of the failure factors).
        gyro_range_deg_s : float, optional
            Gyro range, deg/s; None: no clipping.

        Returns
        -------
        x_rec : (n_steps, plant_nx) ndarray
            Plant state at the start of each step.
        u_rec : (n_steps, nu) ndarray
            Duty command of each step (dimensionless).
        """
        rg = np.inf if gyro_range_deg_s is None else float(np.deg2rad(gyro_range_deg_s))
        if self.plant_nx is None:
            raise RuntimeError("this harness was built without a plant")
        fn = getattr(self.lib, f"{self.prefix}_sil_run")
        fn.restype = ctypes.c_int
        x0 = np.ascontiguousarray(x0, dtype=float).reshape(self.plant_nx)
        xc0 = np.ascontiguousarray(xc0, dtype=float).reshape(self.nx)
        st = self._rows(sticks, self.ns)
        if st.shape[0] != n_steps:
            raise ValueError("sticks need one row per step")
        ft = np.ascontiguousarray(fail_time, dtype=float).reshape(self.nu)
        fs = np.ascontiguousarray(fail_slew, dtype=float).reshape(self.nu)
        x_rec = np.empty((n_steps, self.plant_nx))
        u_rec = np.empty((n_steps, self.nu))
        rc = fn(
            ctypes.c_int(n_steps),
            _ptr(x0),
            _ptr(xc0),
            _ptr(st),
            _ptr(ft),
            _ptr(fs),
            ctypes.c_double(ts),
            ctypes.c_double(rg),
            _ptr(x_rec),
            _ptr(u_rec),
        )
        if rc != 0:
            raise RuntimeError(f"{self.prefix}_sil_run returned {rc}")
        return x_rec, u_rec


def build_harness(
    export_dir,
    build_dir,
    *,
    prefix: str,
    sizes: dict,
    meas_index,
    flags=STRICT_FLAGS,
    real: str = "double",
    plant: ca.Function | None = None,
    cc: str | None = None,
) -> CHarness:
    """Compile ``export_dir/prefix.c`` with ``flags`` plus the harness into ``build_dir`` and load it.

    Parameters
    ----------
    export_dir : str or Path
        Export folder with ``prefix.c`` and ``prefix.h``.
    build_dir : str or Path
        Folder for the objects, the harness source and the library (created).
    prefix : str
        C name prefix of the export.
    sizes : dict
        ``nx``, ``nm``, ``ns``, ``nu``, ``nd``, ``plant_nx``.
    meas_index : sequence of int
        Plant-state indices that form ``meas``, in order.
    flags : sequence of str
        Compiler flags of ``prefix.c`` (default :data:`STRICT_FLAGS`).
    real : {"double", "float"}
        ``NAME_REAL`` of the build.
    plant : casadi.Function, optional
        :func:`plant_step_function` result; adds ``NAME_sil_run``.
    cc : str, optional
        C compiler (default ``$CC`` or gcc, :func:`find_compiler`).

    Returns
    -------
    CHarness
        The loaded library; ``core_object`` is the object file of ``prefix.c``.

    Raises
    ------
    InputError
        No C compiler found.
    RuntimeError
        A compiler or linker command failed.
    """
    exe = find_compiler(cc)
    if exe is None:
        raise InputError("no C compiler found (set CC)")
    export_dir, build_dir = Path(export_dir), Path(build_dir)
    build_dir.mkdir(parents=True, exist_ok=True)
    P = prefix.upper()
    tag = f"{real}_{hashlib.sha256(' '.join(flags).encode()).hexdigest()[:8]}"
    defs = [f"-D{P}_REAL={real}", f"-I{export_dir}"]
    obj = build_dir / f"{prefix}_{tag}.o"
    _run([exe, *flags, "-fPIC", *defs, "-c", str(export_dir / f"{prefix}.c"), "-o", str(obj)])
    objs = [obj]
    hsrc = build_dir / f"{prefix}_harness.c"
    from ..plant import StateLayout

    gyro_index = range(sizes["plant_nx"])[StateLayout(sizes["nu"]).omega_body]
    hsrc.write_text(harness_source(prefix, meas_index, sizes["plant_nx"], plant.name() if plant else None, gyro_index))
    hobj = build_dir / f"{prefix}_harness_{tag}.o"
    _run([exe, "-std=c99", "-O2", "-fPIC", *defs, "-c", str(hsrc), "-o", str(hobj)])
    objs.append(hobj)
    if plant is not None:
        psrc = build_dir / f"{plant.name()}.c"
        psrc.write_text(plant_source(plant))
        pobj = build_dir / f"{plant.name()}_{tag}.o"
        # the plant is the simulator's reference: same IEEE operations as the CasADi VM (no contraction)
        _run([exe, "-std=c99", "-O1", "-ffp-contract=off", "-fPIC", "-c", str(psrc), "-o", str(pobj)])
        objs.append(pobj)
    so = build_dir / f"lib{prefix}_harness_{tag}.so"
    _run([exe, "-shared", *map(str, objs), "-o", str(so), "-lm"])
    harness = CHarness(
        so,
        prefix,
        sizes["nx"],
        sizes["nm"],
        sizes["ns"],
        sizes["nu"],
        sizes["nd"],
        sizes["plant_nx"] if plant is not None else None,
    )
    harness.core_object = obj
    return harness
