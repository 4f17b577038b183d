"""``export_controller``: write the C export of the passive controller into a folder, atomically.

The folder is built in a temporary sibling of the target and renamed into place only when complete, so a
failure leaves nothing behind. Contents: ``NAME.c``, ``NAME.h``, ``example_main.c``, ``Makefile``,
``CMakeLists.txt``, ``test_vectors.csv``, ``README.md`` and ``export.json`` (sizes, element names, the
run of the test vectors, operation counts, the self-check).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from ..errors import InputError
from ..io import to_jsonable
from .codegen import code_work_sizes, export_function, generate_core_source, validate_prefix
from .cost import cortex_m4f_estimate, has_conditionals, wls_cost_cases
from .header import array_docs, header_source, wrapper_source
from .templates import cmakelists, example_main, makefile
from .vectors import closed_loop_vectors, write_vectors_csv

__all__ = ["FLOAT_TOLERANCE", "ExportResult", "export_controller", "prepare_output_dir"]

#: single-precision replay tolerance on ``|c - e| / (1 + max_k |e|)`` per output element (docs/export.md):
#: it covers float rounding (6e-8) amplified by the high-gain reference filters and the allocation
FLOAT_TOLERANCE = 1e-3


@dataclass(frozen=True, eq=False)
class ExportResult:
    """What :func:`export_controller` wrote.

    Attributes
    ----------
    out : Path
        The export folder.
    prefix : str
    files : list of str
        File names in ``out``.
    sizes : dict
        ``nx``, ``nm``, ``ns``, ``nu``, ``nd``, ``plant_nx``.
    meas_index : list of int
        Plant-state indices of ``meas``.
    work : dict
        Work sizes of the generated code (``sz_arg``, ``sz_res``, ``sz_iw``, ``sz_w``) and
        ``registers`` (the Function's real work registers, local variables of the step).
    ops : dict
        :func:`relaxhover.export.op_counts` of the step in its worst case (the WLS iteration cap).
    check : dict or None
        Self-check (compile with the strict flags, ``nm``, replay of the vectors), None if skipped.
    manifest : dict
        Contents of ``export.json``.
    """

    out: Path
    prefix: str
    files: list
    sizes: dict
    meas_index: list
    work: dict
    ops: dict
    check: dict | None
    manifest: dict = field(default_factory=dict)


def prepare_output_dir(out, overwrite: bool = False) -> Path:
    """Check that ``out`` can be created and return a fresh temporary folder next to it.

    Parameters
    ----------
    out : str or Path
        Target folder of the export.
    overwrite : bool
        Accept an existing non-empty ``out`` (it is replaced later).

    Returns
    -------
    Path
        A new empty folder ``.<name>.*.tmp`` in the parent of ``out``.

    Raises
    ------
    InputError
        ``out`` exists (and not ``overwrite``) or is not a folder, or its parent is missing or not writable.
    """
    out = Path(out).absolute()
    parent = out.parent
    cwd = Path.cwd().absolute()
    if out.name in ("", ".", "..") or cwd == out or out in cwd.parents:
        raise InputError(f"--out {out}: give a new folder, not the current folder or one of its parents")
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: exists and is not a folder")
    if out.exists() and any(out.iterdir()) and not overwrite:
        raise InputError(f"--out {out}: folder exists and is not empty (use --force to replace it)")
    if not parent.is_dir():
        raise InputError(f"--out {out}: parent folder {parent} does not exist")
    try:
        return Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=parent))
    except OSError as exc:
        raise InputError(f"--out {out}: cannot write in {parent} ({exc.strerror or exc})") from None


def _replace_dir(tmp: Path, out: Path) -> None:
    old = None
    if out.exists():
        old = out.with_name(f".{out.name}.old-{os.getpid()}")
        os.replace(out, old)
    os.replace(tmp, out)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _self_check(folder: Path, prefix: str, tol_float: float) -> dict:
    """Compile with the strict flags in a scratch folder, inspect symbols and size, replay the vectors."""
    from .harness import MATH_SYMBOLS, STRICT_FLAGS, find_compiler, text_size, undefined_symbols

    cc = find_compiler()
    if cc is None:
        return {"skipped": "no C compiler found"}
    P = prefix.upper()
    out = {"compiler": cc, "flags": " ".join(STRICT_FLAGS)}
    with tempfile.TemporaryDirectory() as tmp:
        for real in ("double", "float"):
            obj = Path(tmp) / f"{prefix}_{real}.o"
            exe = Path(tmp) / f"example_{real}"
            defs = [f"-D{P}_REAL={real}", f"-I{folder}"]
            cmds = [
                [cc, *STRICT_FLAGS, *defs, "-c", str(folder / f"{prefix}.c"), "-o", str(obj)],
                [cc, *STRICT_FLAGS, *defs, str(folder / "example_main.c"), str(obj), "-o", str(exe), "-lm"],
            ]
            for cmd in cmds:
                proc = subprocess.run(cmd, capture_output=True, text=True)
                if proc.returncode != 0:
                    raise RuntimeError(f"exported code does not compile ({real}):\n{proc.stderr.strip()}")
            undefined = undefined_symbols(obj)
            t0 = time.perf_counter()
            proc = subprocess.run([str(exe), str(folder / "test_vectors.csv")], capture_output=True, text=True)
            out[real] = {
                "undefined_symbols": undefined,
                "only_math": all(s in MATH_SYMBOLS for s in undefined),
                "size": text_size(obj),
                "replay": proc.stdout.strip().splitlines(),
                "replay_ok": proc.returncode == 0,
                "replay_s": time.perf_counter() - t0,
            }
    return out


def _cost_text(man: dict) -> str:
    """Bullets of the export README on work sizes, operation counts and the Cortex-M4F estimate."""
    s, w, ops = man["sizes"], man["work"], man["ops"]
    cap = man["wls_iterations"]
    if w["sz_w"] > 0:
        work = (
            f"- Work: {w['sz_arg']} argument and {w['sz_res']} result pointers, {w['sz_iw']} integers and a work\n"
            f"  array of {w['sz_w']} reals, all on the stack of the step (about "
            f"{8 * (w['sz_w'] + 3 * s['nx']) + 4 * (w['sz_arg'] + w['sz_res'])} B in double\n"
            "  with 32-bit pointers, plus the local variables of the generated functions)."
        )
    else:
        work = (
            f"- Work: {w['sz_arg']} argument and {w['sz_res']} result pointers, {w['sz_iw']} integers, no work\n"
            f"  array; the {w['registers']} real registers of the step are local variables (stack about\n"
            f"  {(w['registers'] + 3 * s['nx']) * 8} B in double, half in float)."
        )
    kinds = (
        f"{ops['add']} add/sub, {ops['mul']} mul, {ops['div']} div, {ops['sqrt']} sqrt, {ops['compare']} compare, "
        f"{ops['select']} select, {ops['minmax']} min/max, {ops['transcendental']} transcendental"
    )
    if man.get("wls_early_exit"):
        cc = man["cost_cases"]
        typ = cc.get("typical")
        count = (
            f"- Data-dependent cost: the WLS allocation stops at convergence (at most {cap} active-set\n"
            f"  iterations). Worst case ({cap} iterations): {round(ops['total'])} instructions, "
            f"{round(ops['flops'])} arithmetic\n  ({kinds}); best case (1 iteration): "
            f"{round(cc['best']['ops']['total'])} instructions"
            + (
                f"; the test-vector run used {typ['iterations']:.2f} iterations on average (at most "
                f"{typ['max_iterations']})."
                if typ
                else "."
            )
        )
    else:
        count = (
            f"- Fixed cost, no data-dependent branches: {ops['total']} instructions, {ops['flops']} arithmetic\n"
            f"  ({kinds}); the WLS allocation unrolls {cap} active-set iterations and dominates the count."
        )
    rows = []
    for case in ("best", "typical", "worst"):
        c = man["cost_cases"].get(case)
        if c is None:
            continue
        m4s, m4d = c["cortex_m4f"]["single"], c["cortex_m4f"]["double"]
        mean = " on average over the test vectors" if case == "typical" else ""
        rows.append(
            f"| {case} ({c['iterations']:.3g}{mean}) | {m4s['time_us']:.0f} us "
            f"({100 * m4s['fraction_of_period']:.0f} %) | {m4d['time_us']:.0f} us "
            f"({100 * m4d['fraction_of_period']:.0f} %) |"
        )
    table = "\n".join(
        [
            f"- Cortex-M4F at 168 MHz (estimate from the counts, assumptions in relaxhover's docs/export.md; "
            f"share of the {1e3 * man['ts']:g} ms period):",
            "",
            "| WLS iterations | single precision | double precision (software) |",
            "|---|---|---|",
            *rows,
        ]
    )
    return "\n".join([work, count, table])


def _readme(prefix: str, man: dict) -> str:
    P = prefix.upper()
    s = man["sizes"]
    chk = man.get("check") or {}
    lines_chk = []
    for real in ("double", "float"):
        c = chk.get(real)
        if c:
            lines_chk.append(
                f"- `{real}`: text {c['size']['text']} B, data {c['size']['data']} B; undefined symbols "
                f"{', '.join(c['undefined_symbols']) or 'none'}; replay: {c['replay'][0] if c['replay'] else '-'}"
            )
    check_txt = "\n".join(lines_chk) or f"- not run ({chk.get('skipped', 'disabled')})"
    vec = man["vectors"]
    return f"""# `{prefix}`: passive INDI + WLS fault-tolerant controller in C

Generated by `relaxhover export-controller` (relaxhover {man["relaxhover"]}, CasADi {man["casadi"]}) for the
vehicle `{man["vehicle"]}`; controller parameters: {man["params_source"]}. The C code is CasADi's code
generation of the very step Function that `relaxhover simulate` runs (Beyer et al., EuroGNC 2022), with
every vehicle and controller parameter as a constant.

## Calling it

```c
#include "{prefix}.h"
{prefix}_real xc[{P}_NX], meas[{P}_NM], sticks[{P}_NS], u[{P}_NU];
for (int i = 0; i < {P}_NX; ++i) xc[i] = {prefix}_x_ctrl_hover[i];   /* start in hover */
/* every {1e3 * man["ts"]:g} ms ({1 / man["ts"]:g} Hz): */
{prefix}_step(xc, meas, sticks, u, xc);   /* x_ctrl_next may alias x_ctrl */
```

- `meas[{s["nm"]}]`: {", ".join(man["names"]["meas"])} (body velocity FRD m/s, body rates FRD rad/s,
  quaternion q_bg scalar first NED -> FRD, NED position m; true values, the controller filters them).
- `sticks[{s["ns"]}]`: {", ".join(man["names"]["sticks"])} in [-1, 1].
- `u_cmd[{s["nu"]}]`: duty-cycle commands of the motors; `x_ctrl[{s["nx"]}]`: the controller state.
- `{prefix}_step_diag(..., diag)` also writes the {s["nd"]} diagnostics ({", ".join(man["names"]["diag"][:4])}, ...).

`{prefix}.h` documents every element (name, unit, frame, hover value), the block offsets
(`{P}_XC_*`), the indices (`{P}_MEAS_*`, `{P}_DIAG_*`), the call rate and the work sizes.

## Building

- `make` (double, into `build-double/`), `make REAL=float` (single precision, into `build-float/`),
  `make [REAL=float] check` replays `test_vectors.csv` through the C step of that precision and exits
  non-zero on a mismatch.
- CMake: `add_subdirectory(<this folder>)` and `target_link_libraries(app PRIVATE {prefix})`;
  `-D{P}_SINGLE=ON` for single precision.
- Any C99 compiler; the code compiles with `gcc -std=c99 -O2 -Wall -Wextra -Werror`. Single
  precision: `-D{P}_REAL=float` (float arithmetic, float maths through `<tgmath.h>`).

## Resources and timing

- No dynamic memory, no global mutable state, re-entrant; only `<math.h>`/`<tgmath.h>` functions.
{_cost_text(man)}

Self-check at export time (strict flags, `nm -u`, replay of the vectors):

{check_txt}

## Test vectors

`test_vectors.csv`: {vec["steps"]} steps of the closed-loop scenario `{vec["scenario"]}` (failures
{", ".join(vec["failures"]) or "none"}, gyro sign {vec["gyro_sign"]}, plant {vec["plant_rate_hz"]:g} Hz) from the Python
step Function. Columns: `k, t`, then `x_ctrl.*`, `meas.*`, `sticks.*` (inputs) and `u_cmd.*`,
`x_ctrl_next.*`, `diag.*` (expected outputs); 17 significant digits. Double precision reproduces them
to 1e-12 (in practice bit for bit); single precision to `|c - e| <= {man["float_tolerance"]:g} (1 + max|e|)`,
the scale being the largest magnitude of that output over the file.

## Limits

- The controller is passive: it uses neither rotor speeds nor the failure state. It assumes true,
  noise-free measurements at exactly {1 / man["ts"]:g} Hz; the sensor filters are part of the state.
- The initial state `{prefix}_x_ctrl_hover` is the hover trim at the NED origin with yaw 0; see the
  header for starting elsewhere.
- Single precision is less exact than the analysed double-precision controller (the adaptive
  weights and the WLS active set amplify rounding); fly the double build where it fits the budget.
- The WLS allocation stops after {man["wls_iterations"]} iterations; `diag.wls_converged` = 0 flags it.
  Budget the real-time slot for the worst case above.
"""


def export_controller(
    out,
    vehicle="minnie",
    params=None,
    *,
    prefix: str = "relaxhover_ctrl",
    scenario="fig7",
    gyro_sign: str = "paper",
    steps: int = 2000,
    plant_rate: float = 1200.0,
    check: bool = True,
    overwrite: bool = False,
    progress=None,
) -> ExportResult:
    """Export the passive controller for ``vehicle`` as standalone C into the folder ``out``.

    Parameters
    ----------
    out : str or Path
        Folder to create (its parent must exist and be writable).
    vehicle : str, Path or Vehicle
        Bundled name or vehicle TOML file.
    params : ControllerParams, str or Path, optional
        Controller parameters or a TOML file of them (validated); default paper Table 2.
    prefix : str
        C name prefix (``prefix_step``, ``PREFIX_NX``, files ``prefix.c``/``prefix.h``).
    scenario : str or Scenario
        Closed-loop scenario of the test vectors (default: paper Fig. 7, whose recovery with the paper's
        gyro sign exercises the failure, upset and spin-up branches; the physical-sign run is lost).
    gyro_sign : {"physical", "paper"}
        Gyroscopic sign of the plant of that run (default the paper's).
    steps : int
        Number of controller steps of the test vectors (>= 2).
    plant_rate : float
        Heun rate of the plant of that run, Hz.
    check : bool
        Compile, inspect and replay the export with the local compiler (skipped without one).
    overwrite : bool
        Replace an existing non-empty ``out``.
    progress : callable, optional
        Called with a short message per stage.

    Returns
    -------
    ExportResult
        The folder, its files, sizes, work sizes, operation counts and the self-check.

    Raises
    ------
    InputError
        Invalid prefix, vehicle, parameters, scenario or output folder.
    RuntimeError
        The exported code does not compile, or the test vectors do not reproduce the simulation.
    """
    from .. import __version__
    from ..control import ControllerParams, PassiveController
    from ..failures import validate_failures
    from ..scenarios import get_scenario
    from ..trim import hover_trim
    from ..vehicle import load_vehicle

    say = progress or (lambda msg: None)
    prefix = validate_prefix(prefix)
    veh = load_vehicle(vehicle)
    if params is None or isinstance(params, ControllerParams):
        par, psrc = params or ControllerParams(), "defaults (paper Table 2)" if params is None else "given"
    else:
        par, psrc = ControllerParams.from_toml(params), str(params)
    sc = get_scenario(scenario)
    validate_failures(sc.failures, veh.n_rotors)
    out = Path(out)
    tmp = prepare_output_dir(out, overwrite)
    try:
        say("building the controller step")
        ctrl = PassiveController(veh, par)
        if not ctrl.step.is_a("SXFunction"):
            raise InputError("the controller step is not an SX Function; only SX steps can be exported")
        ef = export_function(ctrl, f"{prefix}_eval")
        say("generating C")
        core = generate_core_source(ef.function, prefix, f"{prefix}.h")
        code_work = code_work_sizes(core, ef.function.name())
        trim = hover_trim(veh)
        x_hover = ctrl.initial_state(trim.state, trim.duty)
        docs = array_docs(ctrl, ef.meas_index)
        work = {**code_work, "registers": int(ef.function.sz_w())}
        info = {
            "ts": ctrl.Ts,
            "vehicle": veh.name,
            "casadi": ca.__version__,
            "relaxhover": __version__,
            "wls_iterations": ctrl.wls_max_iter,
            "layout": ctrl.layout,
            "work": work,
            "wls_early_exit": bool(has_conditionals(ef.function)),
            "u_hover": trim.duty,
            "params_source": psrc,
        }
        (tmp / f"{prefix}.h").write_text(header_source(prefix, ef, docs, info, x_hover))
        (tmp / f"{prefix}.c").write_text(core + wrapper_source(prefix, ef, x_hover, code_work))
        say(f"running {steps} closed-loop steps for the test vectors ({sc.name}, gyro sign {gyro_sign})")
        vec = closed_loop_vectors(
            ctrl, veh, ef.meas_index, steps=steps, scenario=sc, gyro_sign=gyro_sign, plant_rate=plant_rate
        )
        write_vectors_csv(tmp / "test_vectors.csv", vec)
        (tmp / "example_main.c").write_text(example_main(prefix, FLOAT_TOLERANCE))
        (tmp / "Makefile").write_text(makefile(prefix))
        (tmp / "CMakeLists.txt").write_text(cmakelists(prefix))
        its_run = vec.diag[:, list(vec.names["diag"]).index("wls_iterations")]
        cases = wls_cost_cases(ctrl, its_run)
        ops = cases["worst"]["counts"]
        cost_cases = {
            case: {
                **{k: v for k, v in c.items() if k != "counts"},
                "ops": c["counts"],
                "cortex_m4f": {p: cortex_m4f_estimate(c["counts"], p, period_s=ctrl.Ts) for p in ("single", "double")},
            }
            for case, c in cases.items()
        }
        sizes = {"nx": ef.nx, "nm": ef.nm, "ns": ef.ns, "nu": ef.nu, "nd": ef.nd, "plant_nx": ef.plant_nx}
        man = {
            "kind": "relaxhover.export",
            "prefix": prefix,
            "relaxhover": __version__,
            "casadi": ca.__version__,
            "vehicle": veh.name,
            "params_source": psrc,
            "controller_params": par.to_dict(),
            "ts": ctrl.Ts,
            "sizes": sizes,
            "meas_index": ef.meas_index.tolist(),
            "names": {k: v for k, v in vec.names.items()},
            "work": work,
            "wls_iterations": ctrl.wls_max_iter,
            "wls_early_exit": bool(has_conditionals(ef.function)),
            "ops": ops,
            "cortex_m4f": cost_cases["worst"]["cortex_m4f"],
            "cost_cases": cost_cases,
            "vectors": vec.meta,
            "float_tolerance": FLOAT_TOLERANCE,
            "x_ctrl_hover": np.asarray(x_hover).tolist(),
        }
        chk = None
        if check:
            say("self-check: compiling and replaying the test vectors")
            chk = _self_check(tmp, prefix, FLOAT_TOLERANCE)
            man["check"] = chk
        (tmp / "README.md").write_text(_readme(prefix, man))
        (tmp / "export.json").write_text(json.dumps(to_jsonable(man), indent=2))
        os.chmod(tmp, 0o755)
        _replace_dir(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    files = sorted(p.name for p in out.iterdir())
    return ExportResult(
        out=out,
        prefix=prefix,
        files=files,
        sizes=sizes,
        meas_index=ef.meas_index.tolist(),
        work=work,
        ops=ops,
        check=chk,
        manifest=man,
    )
