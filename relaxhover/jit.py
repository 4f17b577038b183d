"""Low-level CasADi numerics shared by the simulator, the OCP and the analyses: the RK4 step and gcc "jit".

:func:`rk4_interval` is the one classical Runge-Kutta step of the package (input held over the step);
:meth:`relaxhover.plant.Plant.rk4`, the OCP transcription (:mod:`ocp.transcription`), its warm starts and
the spin-up analyses all build their step functions from it.

:func:`compile_function` generates C for a Function, compiles it to a shared object with gcc and loads it
with ``casadi.external``. Builds are cached under ``~/.cache/relaxhover/jit`` (or ``$RELAXHOVER_CACHE/jit``)
by a hash of the serialized Function, the compiler, the flags, the CasADi version and the CPU; writes go
through a temporary folder and ``os.replace`` so concurrent or interrupted builds never leave a partial
file. Without a compiler (or if gcc fails) it warns and returns the Function unchanged (CasADi VM).
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import tempfile
import time
import warnings
from pathlib import Path

import casadi as ca

__all__ = ["JIT_FLAGS", "compile_function", "default_cache_dir", "branchless_select", "rk4_interval"]


def rk4_interval(xdot, x, u, h, substeps: int):
    """Integrate ``x_dot = xdot(x, u)`` over one interval ``h`` by ``substeps`` classical RK4 steps, ``u`` held.

    Parameters
    ----------
    xdot : callable
        ``xdot(x, u) -> x_dot`` (a CasADi Function or any callable on CasADi/NumPy values).
    x : casadi.SX or casadi.MX or ndarray
        State at the start of the interval.
    u : casadi.SX or casadi.MX or ndarray or None
        Input, held constant over the interval (passed through to ``xdot``).
    h : float or casadi.SX
        Interval length, s (symbolic allowed).
    substeps : int
        Number of RK4 steps of ``h / substeps`` each.

    Returns
    -------
    same type as ``x``
        State at the end of the interval.
    """
    dt = h / substeps
    for _ in range(substeps):
        k1 = xdot(x, u)
        k2 = xdot(x + dt / 2 * k1, u)
        k3 = xdot(x + dt / 2 * k2, u)
        k4 = xdot(x + dt * k3, u)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def default_cache_dir() -> Path:
    """``$RELAXHOVER_CACHE`` or ``~/.cache/relaxhover``, subfolder ``jit``."""
    base = os.environ.get("RELAXHOVER_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "relaxhover")
    return Path(base) / "jit"


#: gcc flags of the jit build: no fast-math and no FMA contraction, so the compiled code performs the same
#: IEEE operations as the CasADi VM (the tests and the benchmark find bit-identical runs); -fno-math-errno
#: only drops errno updates; -fno-semantic-interposition lets gcc inline CasADi's exported helpers (sq,
#: fabs) instead of calling them through the PLT. ``-march=native`` ties the build to this CPU (in the key).
JIT_FLAGS = ("-O3", "-march=native", "-ffp-contract=off", "-fno-math-errno", "-fno-semantic-interposition")

# CasADi emits every SX if_else as ``a = (c ? x : 0)`` on doubles, which gcc compiles to data-dependent
# branches (the WLS alone has thousands per step). This rewrite turns them into a bit-mask select with the
# same semantics (c != 0, NaN counts as true; x passed bit for bit): no branches, identical results.
_SELECT_RE = re.compile(r"\((a\d+|w\[\d+\])\?(a\d+|w\[\d+\]):0\)")
_SELECT_HELPER = """#include <stdint.h>
#include <string.h>
static inline double casadi_ifz(double c, double x) {
  uint64_t m = -(uint64_t)(c != 0), b;
  memcpy(&b, &x, sizeof b);
  b &= m;
  memcpy(&x, &b, sizeof b);
  return x;
}
"""
_CODEGEN_TAG = "branchless-select-1"


def branchless_select(src: str) -> str:
    """Rewrite the ``(c?x:0)`` selects of CasADi-generated C into the branch-free ``casadi_ifz(c,x)``.

    Parameters
    ----------
    src : str
        C source from ``casadi.CodeGenerator``.

    Returns
    -------
    str
        The source with every select replaced and the helper inserted before ``#define casadi_real``;
        ``src`` unchanged when it has no select.
    """
    out = _SELECT_RE.sub(r"casadi_ifz(\1,\2)", src)
    i = out.find("#define casadi_real")
    return out if i < 0 or out == src else out[:i] + _SELECT_HELPER + out[i:]


def _cpu_id() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith(("model name", "flags")):
                    return line.strip()
    except OSError:
        pass
    import platform

    return platform.machine() + platform.processor()


def compile_function(
    fn: ca.Function, cache_dir=None, cc: str | None = None, flags=JIT_FLAGS, jacobian: ca.Function | None = None
):
    """Compile ``fn`` to C with gcc and load it as a CasADi external, cached by content hash.

    Returns ``(function, info)`` with ``info = {"jit": bool, "cached": bool, "compile_s": float, "path"}``.
    Without a compiler (or if compilation fails) warns and returns ``fn`` itself (VM fallback).

    ``jacobian``: the Jacobian of ``fn`` in CasADi's signature (``fn.jacobian()``'s inputs and outputs),
    named ``jac_<name>``; compiled into the same library, it is the external's ``jacobian()``, so that the
    external can be used in an expression that CasADi differentiates (an external without derivatives
    cannot be).

    Parameters
    ----------
    fn : casadi.Function
        The Function to compile (its name names the library).
    cache_dir : str or Path, optional
        Folder of the compiled libraries; default :func:`default_cache_dir`.
    cc : str, optional
        C compiler command; default ``$CC`` or ``gcc``.
    flags : sequence of str, default :data:`JIT_FLAGS`
        Compiler flags (part of the cache key).
    jacobian : casadi.Function, optional
        Jacobian of ``fn`` named ``jac_<name>``, compiled into the same library (see above).

    Returns
    -------
    function : casadi.Function
        The loaded external, or ``fn`` itself when no library could be built.
    info : dict
        ``jit`` (bool: a compiled library is used), ``cached`` (bool: it was in the cache), ``compile_s``
        (float, s: wall time of the lookup and build), ``path`` (str of the ``.so`` or None).
    """
    cc = cc or os.environ.get("CC") or "gcc"
    exe = shutil.which(cc)
    if exe is None:
        msg = f"jit: no C compiler {cc!r} found, running in the CasADi VM"
        warnings.warn(msg, RuntimeWarning, stacklevel=2)
        return fn, {"jit": False, "cached": False, "compile_s": 0.0, "path": None}
    hasher = hashlib.sha256()
    hasher.update(fn.serialize().encode())
    hasher.update(f"{ca.__version__}|{exe}|{' '.join(flags)}|{_cpu_id()}|{_CODEGEN_TAG}".encode())
    if jacobian is not None:
        if jacobian.name() != f"jac_{fn.name()}":
            raise ValueError(f"the Jacobian of {fn.name()!r} must be named 'jac_{fn.name()}', got {jacobian.name()!r}")
        hasher.update(jacobian.serialize().encode())
    key = hasher.hexdigest()[:20]
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    name = f"{fn.name()}_{key}"
    so = cache / f"{name}.so"
    t0 = time.perf_counter()
    cached = so.is_file()
    if not cached:
        try:
            cache.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(dir=cache) as tmp:
                cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
                cg.add(fn)
                if jacobian is not None:
                    cg.add(jacobian)
                cg.generate(tmp + os.sep)
                c_file = Path(tmp) / f"{name}.c"
                c_file.write_text(branchless_select(c_file.read_text()))
                tmp_so = Path(tmp) / f"{name}.so"
                subprocess.run(
                    [exe, *flags, "-fPIC", "-shared", str(Path(tmp) / f"{name}.c"), "-o", str(tmp_so), "-lm"],
                    check=True,
                    capture_output=True,
                    text=True,
                )
                os.replace(tmp_so, so)
        except (OSError, subprocess.CalledProcessError) as exc:
            detail = getattr(exc, "stderr", "") or str(exc)
            warnings.warn(
                f"jit: compilation failed ({detail.strip().splitlines()[-1] if detail.strip() else exc}); "
                "running in the CasADi VM",
                RuntimeWarning,
                stacklevel=2,
            )
            return fn, {"jit": False, "cached": False, "compile_s": time.perf_counter() - t0, "path": None}
    ext = ca.external(fn.name(), str(so))
    return ext, {"jit": True, "cached": cached, "compile_s": time.perf_counter() - t0, "path": str(so)}
