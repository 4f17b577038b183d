"""The documented C header ``NAME.h`` and the ``NAME_step`` wrapper of the exported controller.

Every array element gets a line with its index, name, unit and frame, derived from the controller
(state and diagnostic names) and from :class:`relaxhover.plant.StateLayout` (measurement names) at export
time. Blocks or names this module has no description for are listed with a pointer to the Python class.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..plant import StateLayout

__all__ = ["ArrayDocs", "array_docs", "header_source", "wrapper_source", "c_array"]

_SIGNAL = {
    "p": ("rad/s", "roll rate, body FRD"),
    "q": ("rad/s", "pitch rate, body FRD"),
    "r": ("rad/s", "yaw rate, body FRD"),
    "vn": ("m/s", "velocity North, NED"),
    "ve": ("m/s", "velocity East, NED"),
    "vd": ("m/s", "velocity Down, NED"),
    "sn": ("m", "position North, NED"),
    "se": ("m", "position East, NED"),
    "sd": ("m", "position Down, NED"),
}
_AXIS = {"x": "North", "y": "East", "z": "Down"}

# block -> (unit of the element or None for "the unit of the filtered signal", meaning, frame)
_BLOCKS = {
    "sf_y": (None, "sensor-filter PT2 output (paper Eq. 15)", ""),
    "sf_yd": ("/s", "sensor-filter PT2 derivative state", ""),
    "om_prev": ("rad/s", "filtered body rate of the previous step (backward difference)", "body FRD"),
    "v_prev": ("m/s", "filtered velocity of the previous step (backward difference)", "NED"),
    "v_ref": ("m/s", "velocity reference (PT1 of the stick command)", "NED"),
    "s_ref": ("m", "position reference (integral of v_ref)", "NED"),
    "pos_delay_y": (None, "position-loop reference delay PT2 output on [s_ref; v_ref; a_ref]", "NED"),
    "pos_delay_yd": ("/s", "position-loop reference delay PT2 derivative state", "NED"),
    "lean_y": ("-", "lean-vector reference model PT2 output (thrust direction n)", "NED"),
    "lean_yd": ("1/s", "lean-vector reference model PT2 derivative", "NED"),
    "r_ref": ("rad/s", "yaw-rate reference (PT1 of the yaw stick)", "about the thrust axis"),
    "psi_ref": ("rad", "yaw reference about the thrust axis", ""),
    "vert_y": ("m/s^2", "vertical-acceleration reference model PT2 output", "NED down"),
    "vert_yd": ("m/s^3", "vertical-acceleration reference model PT2 derivative", "NED down"),
    "att_delay_y": (None, "attitude reference delay PT2 output on [n; n_dot; n_ddot]", "NED"),
    "att_delay_yd": ("/s", "attitude reference delay PT2 derivative state", "NED"),
    "x_ref": ("-", "motor-model PT1 state (duty), paper Eq. 21", "motor"),
    "u0_delay": ("-", "one-step delay of the motor model (duty)", "motor"),
    "u0_y": ("-", "u0 synchronisation filter PT2 output (duty)", "motor"),
    "u0_yd": ("1/s", "u0 synchronisation filter PT2 derivative", "motor"),
    "du_prev": ("-", "allocation increment Delta u of the previous step (duty)", "motor"),
}

_DIAG = {
    "delta_w_z": ("s^2/m", "adaptive vertical weight, paper Eq. 28"),
    "wls_iterations": ("-", "active-set iterations of the WLS allocation"),
    "wls_converged": ("-", "1 if the WLS allocation converged within its iteration cap, else 0"),
    "gamma": ("-", "effective WLS scale factor gamma (paper Eq. 20)"),
    "upset": ("-", "1 if the upset branch (paper Eq. 11) is active"),
    "psi_meas": ("rad", "measured yaw about the thrust axis, [0, 2 pi)"),
    "e_psi": ("rad", "wrapped yaw error"),
}


def _unit_of_element(elem: str) -> tuple[str, str]:
    """Return unit and meaning of a filtered element name (``p``, ``vn``, ``m12``, ``s_x``, ``nd_y``...)."""
    if elem in _SIGNAL:
        return _SIGNAL[elem]
    if len(elem) == 3 and elem[0] == "m" and elem[1:].isdigit():
        return "-", f"DCM element M_bg({elem[1]},{elem[2]}), NED -> body FRD"
    if "_" in elem:
        kind, ax = elem.split("_", 1)
        units = {"s": "m", "v": "m/s", "a": "m/s^2", "n": "-", "nd": "1/s", "ndd": "1/s^2"}
        if kind in units:
            return units[kind], f"{kind} {_AXIS.get(ax, ax)}"
    return "?", elem


def _compose_unit(base: str, suffix: str) -> str:
    if base in ("-", ""):
        return suffix.replace("/s", "1/s") if suffix.startswith("/") else suffix
    return base + suffix if suffix.startswith("/") else suffix


def _state_doc(name: str) -> tuple[str, str]:
    block, _, elem = name.partition(".")
    if block not in _BLOCKS:
        return "?", "controller state (see relaxhover.control.PassiveController)"
    unit, meaning, frame = _BLOCKS[block]
    if unit is None or (unit.startswith("/") and elem):
        eu, emean = _unit_of_element(elem)
        unit = eu if unit is None else _compose_unit(eu, unit)
        meaning = f"{meaning}: {emean}"
    elif elem and frame == "motor":
        meaning = f"{meaning}, motor {elem}"
    elif elem and frame == "NED":
        meaning = f"{meaning}, {_AXIS.get(elem, elem)}"
    return unit, meaning + (f" [{frame}]" if frame and frame != "motor" and "NED ->" not in meaning else "")


def _meas_doc(layout: StateLayout, index: int) -> tuple[str, str]:
    names = layout.names
    if layout.velocity_body.start <= index < layout.velocity_body.stop:
        return "m/s", f"velocity {names[index][0]} along body axis, FRD (V_Kb = M_bg V_Kg)"
    if layout.omega_body.start <= index < layout.omega_body.stop:
        return "rad/s", f"body rate {names[index]}, FRD (gyro)"
    if layout.quaternion_bg.start <= index < layout.quaternion_bg.stop:
        return "-", f"attitude quaternion q_bg element {names[index]} (scalar first, Hamilton, NED -> FRD)"
    if layout.position_ned.start <= index < layout.position_ned.stop:
        return "m", f"position {names[index][0]} in NED (x North, y East, z Down)"
    if layout.rotor_speed.start <= index < layout.rotor_speed.stop:
        return "rad/s", f"rotor speed {names[index]}"
    return "?", names[index] if index < len(names) else f"plant state {index}"


def _diag_doc(name: str) -> tuple[str, str]:
    if name in _DIAG:
        return _DIAG[name]
    for pre in ("dnu_tot_", "dnu_"):
        if name.startswith(pre) and name[len(pre) :].isdigit():
            i = int(name[len(pre) :])
            unit = "m/s^2" if i == 4 else "rad/s^2"
            axis = {1: "p_dot", 2: "q_dot", 3: "r_dot", 4: "z_ddot"}.get(i, str(i))
            what = "WLS demand dnu + G2 Delta u_prev" if pre == "dnu_tot_" else "pseudo-control increment"
            return unit, f"{what}, {axis}"
    for pre, unit, meaning in (
        ("du_", "-", "allocation output Delta u (duty), motor"),
        ("nu_s_", "m/s^2", "commanded acceleration, NED axis"),
        ("n_cmd_", "-", "lean command (unit thrust direction), NED axis"),
    ):
        if name.startswith(pre):
            return unit, f"{meaning} {name[len(pre) :]}"
    return "?", "controller diagnostic (see relaxhover.control.PassiveController)"


@dataclass(frozen=True)
class ArrayDocs:
    """Per-element documentation of the C arrays: lists of ``(name, unit, meaning)``."""

    x_ctrl: list
    meas: list
    sticks: list
    u_cmd: list
    diag: list


def array_docs(controller, meas_index) -> ArrayDocs:
    """Documentation rows of every array element, derived from ``controller`` and its plant layout.

    Parameters
    ----------
    controller : PassiveController
        The exported controller (``step``, ``state_names``, ``diag_names``).
    meas_index : sequence of int
        Plant-state indices (:class:`relaxhover.plant.StateLayout`) that form ``meas``, in order.

    Returns
    -------
    ArrayDocs
        ``(name, unit, meaning)`` rows of ``x_ctrl``, ``meas``, ``sticks``, ``u_cmd`` and ``diag``.
    """
    n = int(controller.step.nnz_out(0))
    layout = StateLayout(int(controller.step.nnz_in(1)) - 13)
    state_names = list(getattr(controller, "state_names", [f"x{i}" for i in range(controller.nxc)]))
    diag_names = list(getattr(controller, "diag_names", []))
    sticks = [
        ("ch1_lateral", "-", "lateral stick in [-1, 1], + = East velocity command (clipped inside)"),
        ("ch2_pitch", "-", "pitch stick in [-1, 1], - = North (forward command is -ch2)"),
        ("ch3_yaw", "-", "yaw-rate stick in [-1, 1], + = clockwise seen from above"),
        ("ch4_throttle", "-", "throttle stick in [-1, 1], 0 = hold altitude, + = climb"),
    ][: int(controller.step.nnz_in(2))]
    return ArrayDocs(
        x_ctrl=[(s, *_state_doc(s)) for s in state_names],
        meas=[(layout.names[int(i)], *_meas_doc(layout, int(i))) for i in meas_index],
        sticks=sticks,
        u_cmd=[(f"u{i + 1}", "-", f"duty-cycle command of motor {i + 1}, in [u_min, u_max]") for i in range(n)],
        diag=[(d, *_diag_doc(d)) for d in diag_names],
    )


def c_array(values, per_line: int = 4) -> str:
    """C initializer body of ``values`` with round-trip precision (``%.17g``).

    Parameters
    ----------
    values : array_like
        Numbers to write (flattened).
    per_line : int
        Values per line.

    Returns
    -------
    str
        Comma-separated floating literals, ``per_line`` per line (whole numbers get a ``.0``).
    """
    vals = [f"{float(v):.17g}" for v in np.asarray(values, dtype=float).ravel()]
    vals = [v if any(c in v for c in ".en") else v + ".0" for v in vals]
    rows = [", ".join(vals[i : i + per_line]) for i in range(0, len(vals), per_line)]
    return ",\n  ".join(rows)


def _table(rows, values=None) -> str:
    w = max([len(r[0]) for r in rows] + [4])
    wu = max([len(r[1]) for r in rows] + [4])
    lines = []
    for i, (name, unit, meaning) in enumerate(rows):
        v = "" if values is None else f"  hover {float(values[i]):+.6g}"
        lines.append(f" *   [{i:3d}] {name:<{w}}  {unit:<{wu}}  {meaning}{v}")
    return "\n".join(lines)


def _macro(s: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in s).upper()


def _resources_text(prefix: str, work: dict, info: dict) -> str:
    """Comment lines of the header on work sizes, stack and the cost of a call."""
    P = prefix.upper()
    cap = info["wls_iterations"]
    if work["sz_w"] > 0 or work["sz_arg"] > 3 or work["sz_res"] > 3:
        mem = (
            f"Work ({P}_SZ_*): {work['sz_arg']} argument and {work['sz_res']} result pointers, {work['sz_iw']}\n"
            f"integers and {work['sz_w']} reals, which {prefix}_step allocates on its stack; the scalars of the\n"
            f"generated functions are local variables. Stack: about ({P}_SZ_W + 3 {P}_NX) reals plus\n"
            f"({P}_SZ_ARG + {P}_SZ_RES) pointers plus those locals."
        )
    else:
        mem = (
            f"Work ({P}_SZ_*): {work['sz_arg']} argument pointers, {work['sz_res']} result pointers,\n"
            f"{work['sz_iw']} integers, no work array; the {work.get('registers', work['sz_w'])} real registers\n"
            f"of the step are local variables (stack about 3 {P}_NX reals more)."
        )
    if info.get("wls_early_exit"):
        cost = (
            f"The WLS allocation (paper Eq. 20) runs at most {cap} active-set iterations and returns at\n"
            "convergence: a call costs more the more iterations it uses (diag wls_iterations); budget the\n"
            "real-time slot for the cap."
        )
    else:
        cost = (
            f"The WLS allocation (paper Eq. 20) unrolls {cap} active-set iterations branch-free: every call\n"
            "costs the same."
        )
    return "\n".join(f" *   {line}" for line in (mem + "\n" + cost).splitlines())


def header_source(prefix: str, ef, docs: ArrayDocs, info: dict, x_hover) -> str:
    """Text of ``NAME.h``.

    Parameters
    ----------
    prefix : str
        C name prefix (``prefix_step``, ``PREFIX_NX``, ...).
    ef : ExportFunction
        The exported Function and its array sizes.
    docs : ArrayDocs
        Element documentation (:func:`array_docs`).
    info : dict
        ``ts`` (s), ``vehicle`` (name), ``casadi`` (version), ``wls_iterations``, ``layout`` (block -> slice),
        ``work`` (the work sizes of the generated code, :func:`relaxhover.export.codegen.code_work_sizes`,
        and ``registers``), ``wls_early_exit``, ``u_hover`` (duty), ``params_source``.
    x_hover : (nx,) array
        Controller state for the hover trim (see the header text).

    Returns
    -------
    str
        Text of the header file.

    Notes
    -----
    Most of its length is one f-string template of the whole header, which stays in one piece so that
    the C text reads as it is written.
    """
    P = prefix.upper()
    ts = float(info["ts"])
    work = info["work"]
    blocks = "\n".join(
        f"#define {P}_XC_{_macro(name)} {sl.start} /* {sl.stop - sl.start} element(s) */"
        for name, sl in info["layout"].items()
    )
    meas_idx = "\n".join(f"#define {P}_MEAS_{_macro(r[0])} {i}" for i, r in enumerate(docs.meas))
    diag_idx = "\n".join(f"#define {P}_DIAG_{_macro(r[0])} {i}" for i, r in enumerate(docs.diag))
    u_hover = ", ".join(f"{v:.6g}" for v in np.atleast_1d(info["u_hover"]))
    resources = _resources_text(prefix, work, info)
    return f"""/*
 * {prefix}.h -- passive fault-tolerant INDI + WLS controller of Beyer et al. (EuroGNC 2022),
 * generated by relaxhover {info.get("relaxhover", "")} with CasADi {info["casadi"]} for vehicle "{info["vehicle"]}"
 * (controller parameters: {info["params_source"]}). All vehicle and controller parameters are constants
 * of the code; re-export to change them.
 *
 * CALL RATE: {prefix}_step must be called every {ts * 1e3:g} ms ({1.0 / ts:g} Hz, {P}_TS), once per sample,
 * with the measurements of that sample; apply u_cmd at once and hold it until the next call.
 *
 * USAGE
 *   {prefix}_real xc[{P}_NX], xn[{P}_NX], meas[{P}_NM], sticks[{P}_NS], u[{P}_NU];
 *   copy {prefix}_x_ctrl_hover into xc (or see INITIAL STATE), then every {ts * 1e3:g} ms:
 *     fill meas and sticks; {prefix}_step(xc, meas, sticks, u, xn); copy xn into xc; output u.
 *   The call is re-entrant, allocates nothing, and may be given the same array for x_ctrl and
 *   x_ctrl_next (inputs are copied first). It returns 0 on success.
 *
 * PRECISION: the scalar type {prefix}_real is double unless {P}_REAL is defined, e.g. -D{P}_REAL=float
 * (single precision: float arithmetic and the float functions of <tgmath.h>).
 *
 * RESOURCES: no dynamic memory, no global mutable state, only <tgmath.h>/<math.h> functions.
{resources}
 *
 * INITIAL STATE: {prefix}_x_ctrl_hover is the controller state for the healthy static hover trim at the
 * NED origin, level, yaw 0, rotors at the hover duty ({u_hover}). Started elsewhere, set the
 * sensor-filter outputs (sf_y.*) to the current measurements, s_ref and pos_delay_y.s_* to the current
 * position, psi_ref to the current yaw about the thrust axis, or compute the state with
 * relaxhover.control.PassiveController.initial_state.
 */
#ifndef {P}_H
#define {P}_H

#if !defined({P}_REAL) && defined({prefix}_REAL)
#define {P}_REAL {prefix}_REAL
#endif
#ifndef {P}_REAL
#define {P}_REAL double
#endif
typedef {P}_REAL {prefix}_real;

#ifdef __cplusplus
extern "C" {{
#endif

#define {P}_TS {ts!r} /* call period, s */
#define {P}_RATE_HZ {1.0 / ts!r} /* call rate, Hz */
#define {P}_NX {ef.nx} /* controller state */
#define {P}_NM {ef.nm} /* measurements */
#define {P}_NS {ef.ns} /* sticks */
#define {P}_NU {ef.nu} /* duty commands */
#define {P}_ND {ef.nd} /* diagnostics */
#define {P}_SZ_ARG {work["sz_arg"]}
#define {P}_SZ_RES {work["sz_res"]}
#define {P}_SZ_IW {work["sz_iw"]}
#define {P}_SZ_W {work["sz_w"]} /* reals of work array ({prefix}_step keeps it on its stack) */

/* Offsets of the controller-state blocks in x_ctrl */
{blocks}

/* Indices in meas */
{meas_idx}

/* Indices in diag */
{diag_idx}

/*
 * meas[{P}_NM]: what the controller reads of the vehicle state (true, unfiltered; the controller filters
 * it itself). Index, name, unit, meaning:
{_table(docs.meas)}
 *
 * sticks[{P}_NS]: pilot inputs, dimensionless:
{_table(docs.sticks)}
 *
 * u_cmd[{P}_NU]: output, index, name, unit, meaning:
{_table(docs.u_cmd)}
 *
 * x_ctrl[{P}_NX], x_ctrl_next[{P}_NX]: controller state at this and at the next sample (pass it back
 * unchanged). Index, name, unit, meaning, value for the hover trim:
{_table(docs.x_ctrl, x_hover)}
 *
 * diag[{P}_ND] ({prefix}_step_diag only): diagnostics of this step:
{_table(docs.diag)}
 */

/* Controller state for the healthy static hover trim at the NED origin (see INITIAL STATE). */
extern const {prefix}_real {prefix}_x_ctrl_hover[{P}_NX];

/* One controller step; returns 0. x_ctrl_next may be the same array as x_ctrl. */
int {prefix}_step(const {prefix}_real x_ctrl[{P}_NX], const {prefix}_real meas[{P}_NM],
    const {prefix}_real sticks[{P}_NS], {prefix}_real u_cmd[{P}_NU], {prefix}_real x_ctrl_next[{P}_NX]);

/* The same step, also writing the diagnostics (diag may be NULL). */
int {prefix}_step_diag(const {prefix}_real x_ctrl[{P}_NX], const {prefix}_real meas[{P}_NM],
    const {prefix}_real sticks[{P}_NS], {prefix}_real u_cmd[{P}_NU], {prefix}_real x_ctrl_next[{P}_NX],
    {prefix}_real diag[{P}_ND]);

#ifdef __cplusplus
}} /* extern "C" */
#endif
#endif /* {P}_H */
"""


def wrapper_source(prefix: str, ef, x_hover, code_work: dict) -> str:
    """C text appended to the generated code: hover state constant and the ``NAME_step`` wrappers.

    ``code_work``: the work sizes the generated code asks for (``sz_arg``, ``sz_res``, ``sz_iw``, ``sz_w``).

    Parameters
    ----------
    prefix : str
        C name prefix.
    ef : ExportFunction
        The exported Function (its name is the C symbol that the wrappers call).
    x_hover : (nx,) array_like
        Controller state for the hover trim (``prefix_x_ctrl_hover``).
    code_work : dict
        Work sizes of the generated code (:func:`relaxhover.export.codegen.code_work_sizes`).

    Returns
    -------
    str
        C source of the hover-state constant and of ``prefix_step_diag`` and ``prefix_step``.
    """
    P = prefix.upper()
    name = ef.function.name()
    work = code_work
    return f"""
/* ---------------------------------------------------------------- {prefix} wrapper */

const {prefix}_real {prefix}_x_ctrl_hover[{P}_NX] = {{
  {c_array(x_hover)}
}};

int {prefix}_step_diag(const {prefix}_real x_ctrl[{P}_NX], const {prefix}_real meas[{P}_NM],
    const {prefix}_real sticks[{P}_NS], {prefix}_real u_cmd[{P}_NU], {prefix}_real x_ctrl_next[{P}_NX],
    {prefix}_real diag[{P}_ND]) {{
  {prefix}_real xc[{P}_NX], ms[{P}_NM], st[{P}_NS];
  const {prefix}_real* arg[{max(work["sz_arg"], 3)}];
  {prefix}_real* res[{max(work["sz_res"], 3)}];
  int iw[{max(work["sz_iw"], 1)}];
  {prefix}_real w[{max(work["sz_w"], 1)}];
  int i;
  for (i = 0; i < {P}_NX; ++i) xc[i] = x_ctrl[i];
  for (i = 0; i < {P}_NM; ++i) ms[i] = meas[i];
  for (i = 0; i < {P}_NS; ++i) st[i] = sticks[i];
  arg[0] = xc;
  arg[1] = ms;
  arg[2] = st;
  res[0] = u_cmd;
  res[1] = x_ctrl_next;
  res[2] = diag;
  return {name}(arg, res, iw, w, 0);
}}

int {prefix}_step(const {prefix}_real x_ctrl[{P}_NX], const {prefix}_real meas[{P}_NM],
    const {prefix}_real sticks[{P}_NS], {prefix}_real u_cmd[{P}_NU], {prefix}_real x_ctrl_next[{P}_NX]) {{
  return {prefix}_step_diag(x_ctrl, meas, sticks, u_cmd, x_ctrl_next, 0);
}}
"""
