"""Operation count of the controller step and a cycle estimate for a Cortex-M4F.

The step is one flat SX instruction list, so its cost is fixed and countable: :func:`op_counts` groups
the instructions by kind. :func:`cortex_m4f_estimate` turns the counts into cycles with a per-kind cost
table (:data:`M4F_SINGLE`, :data:`M4F_DOUBLE`), stated as assumptions, not measurements:

* single precision (FPv4-SP FPU): ``VADD``/``VSUB``/``VMUL``/``VNEG``/``VABS`` 1 cycle, ``VDIV`` and
  ``VSQRT`` 14 cycles; a compare-and-select (``VCMP`` + ``VMRS`` + an IT-block move) 3 cycles;
  ``fminf``/``fmaxf`` (no VMINNM on the M4) 4 cycles inline; ``floorf`` 20; a ``sinf``/``cosf``/
  ``acosf``/``atan2f``/``tanhf`` library call 150 cycles; every instruction also pays 2 cycles of
  load/store traffic (the step keeps ~180 live scalars, far more than the 32 FPU registers);
* double precision (no double FPU: software floating point of the compiler runtime): add/sub 70, mul
  80, div 350, sqrt 600, compare 30, select 10, fmin/fmax 40, floor 80, transcendental 2500 cycles,
  4 cycles of 64-bit load/store per instruction.

Flash wait states and caches (the STM32F4 ART accelerator) are ignored; the estimate is for the step
alone at the stated clock.
"""

from __future__ import annotations

import casadi as ca

__all__ = ["OP_KINDS", "M4F_SINGLE", "M4F_DOUBLE", "op_counts", "cortex_m4f_estimate", "wls_share"]


def _ops(*names):
    return {getattr(ca, n) for n in names if hasattr(ca, n)}


#: instruction kinds and their CasADi op codes
OP_KINDS = {
    "add": _ops("OP_ADD", "OP_SUB", "OP_NEG", "OP_TWICE"),
    "mul": _ops("OP_MUL", "OP_SQ"),
    "div": _ops("OP_DIV", "OP_INV"),
    "sqrt": _ops("OP_SQRT"),
    "abs": _ops("OP_FABS", "OP_SIGN", "OP_COPYSIGN"),
    "compare": _ops("OP_LT", "OP_LE", "OP_EQ", "OP_NE", "OP_NOT", "OP_AND", "OP_OR"),
    "select": _ops("OP_IF_ELSE_ZERO"),
    "minmax": _ops("OP_FMIN", "OP_FMAX"),
    "round": _ops("OP_FLOOR", "OP_CEIL", "OP_FMOD", "OP_REMAINDER"),
    "transcendental": _ops(
        "OP_SIN",
        "OP_COS",
        "OP_TAN",
        "OP_ASIN",
        "OP_ACOS",
        "OP_ATAN",
        "OP_ATAN2",
        "OP_EXP",
        "OP_LOG",
        "OP_POW",
        "OP_CONSTPOW",
        "OP_SINH",
        "OP_COSH",
        "OP_TANH",
        "OP_ASINH",
        "OP_ACOSH",
        "OP_ATANH",
        "OP_ERF",
        "OP_LOG1P",
        "OP_EXPM1",
        "OP_HYPOT",
    ),
    "constant": _ops("OP_CONST"),
    "move": _ops("OP_INPUT", "OP_OUTPUT", "OP_ASSIGN", "OP_PARAMETER"),
}

M4F_SINGLE = {
    "add": 1,
    "mul": 1,
    "div": 14,
    "sqrt": 14,
    "abs": 1,
    "compare": 3,
    "select": 3,
    "minmax": 4,
    "round": 20,
    "transcendental": 150,
    "constant": 1,
    "move": 0,
    "other": 20,
    "memory": 2,
}
M4F_DOUBLE = {
    "add": 70,
    "mul": 80,
    "div": 350,
    "sqrt": 600,
    "abs": 4,
    "compare": 30,
    "select": 10,
    "minmax": 40,
    "round": 80,
    "transcendental": 2500,
    "constant": 2,
    "move": 0,
    "other": 200,
    "memory": 4,
}


def op_counts(fn: ca.Function) -> dict:
    """Instruction counts of an SX Function by kind (:data:`OP_KINDS`, plus ``other`` and ``total``).

    ``flops`` is the number of arithmetic instructions (everything but constants and moves).
    """
    if not fn.is_a("SXFunction"):
        raise TypeError("op_counts needs an SX Function (one flat instruction list)")
    lookup = {code: kind for kind, codes in OP_KINDS.items() for code in codes}
    counts = {kind: 0 for kind in OP_KINDS}
    counts["other"] = 0
    for k in range(fn.n_instructions()):
        counts[lookup.get(fn.instruction_id(k), "other")] += 1
    counts["total"] = int(fn.n_instructions())
    counts["flops"] = counts["total"] - counts["constant"] - counts["move"]
    return counts


def cortex_m4f_estimate(counts: dict, precision: str = "single", clock_hz: float = 168e6, period_s=0.0025) -> dict:
    """Cycles, time and share of the sample period of one step on a Cortex-M4F (assumptions above).

    Returns ``{"cycles", "time_us", "fraction_of_period", "by_kind"}``.
    """
    table = M4F_SINGLE if precision == "single" else M4F_DOUBLE
    by_kind = {k: counts.get(k, 0) * table[k] for k in table if k != "memory"}
    by_kind["memory"] = (counts["total"] - counts.get("move", 0)) * table["memory"]
    cycles = float(sum(by_kind.values()))
    t = cycles / clock_hz
    return {"cycles": cycles, "time_us": 1e6 * t, "fraction_of_period": t / period_s, "by_kind": by_kind}


def wls_share(vehicle, params=None) -> dict:
    """Instructions per unrolled WLS iteration, from steps built with caps of 1 and 2 iterations.

    Returns ``{"per_iteration", "iterations", "wls_iterations_total", "rest", "total"}``: the controller's
    iteration cap times the per-iteration count, and the remainder of its step (the rest of the controller
    and the allocation set-up).
    """
    import dataclasses

    from ..control import ControllerParams, PassiveController

    p = params or ControllerParams()
    ctrl = PassiveController(vehicle, p)
    one = PassiveController(vehicle, dataclasses.replace(p, wls_max_iter=1)).step.n_instructions()
    two = PassiveController(vehicle, dataclasses.replace(p, wls_max_iter=2)).step.n_instructions()
    per = int(two - one)
    total = int(ctrl.step.n_instructions())
    its = int(ctrl.wls_max_iter)
    return {
        "per_iteration": per,
        "iterations": its,
        "wls_iterations_total": per * its,
        "rest": total - per * its,
        "total": total,
    }
