"""Controller as C: export the passive controller step, build it with make and call it from Python.

:func:`relaxhover.export.export_controller` writes the controller step of ``minnie`` as standalone C99 into
a temporary folder, with a Makefile and the test vectors of a closed-loop Fig. 7 run of the Python step
(paper gyro sign). The script runs ``make check`` there (gcc compiles the export and its example program,
which replays the test vectors), compiles the same C file into a shared library, calls its step function
``NAME_step`` once through ctypes from the hover state, and then drives it over the whole run, feeding
back its own controller state. It writes ``export_c.png`` (the duty commands of the C step and of the
Python step, and their difference) into the folder given as the first argument (default: the current
folder). Without gcc or make it prints why and exits with status 0, writing nothing.

Run it with ``python examples/export_c.py [OUT_DIR]``.
"""

import ctypes
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from relaxhover.export import export_controller, read_vectors_csv  # noqa: E402

PREFIX = "minnie_ctrl"


def columns(names: list[str], data: np.ndarray, block: str) -> np.ndarray:
    """Return the columns ``block.<name>`` of the test-vector table, in file order."""
    idx = [i for i, n in enumerate(names) if n.startswith(block + ".")]
    return np.ascontiguousarray(data[:, idx])


def main(out: Path) -> int:
    """Export, build, check and call the C step; write ``out/export_c.png``."""
    missing = [tool for tool in ("gcc", "make") if shutil.which(tool) is None]
    if missing:
        print(f"skipped: {' and '.join(missing)} not found (the export needs a C compiler and make)")
        return 0
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        res = export_controller(Path(tmp) / PREFIX, "minnie", prefix=PREFIX, check=False)
        n = res.sizes
        print(f"exported {PREFIX}: NX {n['nx']}, NM {n['nm']}, NS {n['ns']}, NU {n['nu']}; {', '.join(res.files)}")
        # the export's own check: compile with its Makefile and replay test_vectors.csv through the C step
        chk = subprocess.run(["make", "CC=gcc", "check"], cwd=res.out, capture_output=True, text=True)
        if chk.returncode != 0:
            print(f"make check failed (status {chk.returncode}):\n{chk.stdout}{chk.stderr}", file=sys.stderr)
            return 1
        print("make check: " + chk.stdout.strip().splitlines()[-1])

        # the same C file as a shared library, called through ctypes
        so = res.out / f"lib{PREFIX}.so"
        subprocess.run(["gcc", "-std=c99", "-O2", "-shared", "-fPIC", f"{PREFIX}.c", "-o", so.name, "-lm"],
                       cwd=res.out, check=True)  # fmt: skip
        lib = ctypes.CDLL(str(so))
        step = getattr(lib, f"{PREFIX}_step")
        step.restype = ctypes.c_int
        dbl = ctypes.POINTER(ctypes.c_double)
        step.argtypes = [dbl] * 5
        names, data = read_vectors_csv(res.out / "test_vectors.csv")
        t = data[:, names.index("t")]
        meas, sticks = columns(names, data, "meas"), columns(names, data, "sticks")
        u_py = columns(names, data, "u_cmd")

        def call(xc, k):
            """One C step at row ``k`` of the test vectors: ``(u_cmd, x_ctrl_next)``."""
            u, xn = np.empty(n["nu"]), np.empty(n["nx"])
            args = (np.ascontiguousarray(xc), np.ascontiguousarray(meas[k]), np.ascontiguousarray(sticks[k]), u, xn)
            rc = step(*(a.ctypes.data_as(dbl) for a in args))
            if rc != 0:
                raise RuntimeError(f"{PREFIX}_step returned {rc}")
            return u, xn

        hover = np.ctypeslib.as_array((ctypes.c_double * n["nx"]).in_dll(lib, f"{PREFIX}_x_ctrl_hover"))
        u0, _ = call(hover.copy(), 0)
        print(f"one call of {PREFIX}_step from the hover state: u_cmd = {np.round(u0, 4)}")

        # closed on its own state: every step gets the recorded measurements and the C step's previous state
        xc = columns(names, data, "x_ctrl")[0].copy()
        u_c = np.empty_like(u_py)
        for k in range(t.size):
            u_c[k], xc = call(xc, k)
    dev = np.max(np.abs(u_c - u_py), axis=1)
    print(f"{t.size} C steps fed back on their own state: max |u_C - u_Python| = {dev.max():.3g}")

    fig, (ax_u, ax_d) = plt.subplots(2, 1, sharex=True, figsize=(7, 5.5), height_ratios=(3, 1))
    for j in range(n["nu"]):
        ax_u.plot(t, u_c[:, j], color=f"C{j}", lw=1.2, label=f"motor {j + 1}, C")
        ax_u.plot(t, u_py[:, j], color="k", lw=0.6, ls="--", label="Python step" if j == 0 else None)
    ax_u.set_ylabel("duty command")
    ax_u.set_title(f"{PREFIX}_step (C, ctypes) on the test vectors: fig7, paper gyro sign")
    ax_u.legend(loc="lower right", fontsize="small", ncol=2)
    ax_d.plot(t, dev, color="C3", lw=0.8, label="max over the motors")
    ax_d.axhline(1e-12, color="0.5", lw=0.8, ls=":", label="tolerance 1e-12")
    ax_d.set_ylim(-0.1e-12, 1.2e-12)
    ax_d.set_ylabel("|C - Python|")
    ax_d.set_xlabel("time [s]")
    ax_d.legend(loc="center right", fontsize="small")
    for ax in (ax_u, ax_d):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    path = out / "export_c.png"
    fig.savefig(path, dpi=100)
    print(f"wrote {path}")
    if dev.max() > 1e-12:  # the tolerance of the export's double-precision check
        print(f"the C step deviates from the Python step by {dev.max():.3g} (> 1e-12)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1] if len(sys.argv) > 1 else ".")))
