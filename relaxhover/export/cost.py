"""Operation count of the controller step and a cycle estimate for a Cortex-M4F.

:func:`op_counts` walks the step Function and groups what one call executes by kind. A flat SX step is
one fixed instruction list. A step with a call node (the default early-exit WLS allocation,
``ControllerParams.wls_early_exit``) is walked into the called Functions: SX and MX Functions are
counted instruction by instruction, and at each conditional (a ``casadi.Function.if_else`` / ``Switch``
Function) the walk follows the branch given by the caller, so the count is that of one execution
path. :func:`step_op_counts` gives the path of a step whose WLS uses a given number of active-set
iterations (1 is the best case, the cap the worst), :func:`wls_cost_cases` the best, typical (mean
over a recorded run) and worst case.

:func:`cortex_m4f_estimate` turns the counts into cycles with a per-kind cost table (:data:`M4F_SINGLE`,
:data:`M4F_DOUBLE`), stated as assumptions, not measurements:

* single precision (FPv4-SP FPU): ``VADD``/``VSUB``/``VMUL``/``VNEG``/``VABS`` 1 cycle, ``VDIV`` and
  ``VSQRT`` 14 cycles; a compare-and-select (``VCMP`` + ``VMRS`` + an IT-block move) 3 cycles;
  ``fminf``/``fmaxf`` (no VMINNM on the M4) 4 cycles inline; ``floorf`` 20; a ``sinf``/``cosf``/
  ``acosf``/``atan2f``/``tanhf`` library call 150 cycles; every instruction also pays 2 cycles of
  load/store traffic (the step keeps far more live scalars than the 32 FPU registers); a call of a
  nested Function 20 cycles (branch, register save and restore, argument pointers), a conditional 6
  (float-to-int conversion of the condition, compare, branch with pipeline refill), a scalar copied at a
  call interface 2 (load and store);
* double precision (no double FPU: software floating point of the compiler runtime): add/sub 70, mul
  80, div 350, sqrt 600, compare 30, select 10, fmin/fmax 40, floor 80, transcendental 2500 cycles,
  4 cycles of 64-bit load/store per instruction; a call 24, a conditional 40 (software double-to-int
  conversion), a copied scalar 4.

Data movement at the interfaces of nested MX Functions is counted as one copy per non-zero of every
input and output, an upper bound (the generated code passes some read-only inputs by pointer). Flash
wait states and caches (the STM32F4 ART accelerator) are ignored; the estimate is for the step alone at
the stated clock.
"""

from __future__ import annotations

import casadi as ca

__all__ = [
    "OP_KINDS",
    "COUNT_KINDS",
    "M4F_SINGLE",
    "M4F_DOUBLE",
    "op_counts",
    "has_conditionals",
    "wls_conditions",
    "step_op_counts",
    "wls_cost_cases",
    "cortex_m4f_estimate",
    "wls_share",
]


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
    "call": _ops("OP_CALL"),
}

#: every kind :func:`op_counts` reports: the op-code kinds, ``branch`` (conditionals executed), ``copy``
#: (scalars copied at the interfaces of nested Functions) and ``other`` (anything without a cycle cost)
COUNT_KINDS = (*OP_KINDS, "branch", "copy", "other")
_OVERHEAD = ("constant", "move", "call", "branch", "copy")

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
    "call": 20,
    "branch": 6,
    "copy": 2,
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
    "call": 24,
    "branch": 40,
    "copy": 4,
    "other": 200,
    "memory": 4,
}


def _walk(fn: ca.Function, counts: dict, conditions, trace) -> None:
    """Add what one evaluation of ``fn`` executes to ``counts`` (see :func:`op_counts`)."""
    if trace is not None:
        trace.append(fn.name())
    if fn.is_a("SXFunction"):
        lookup = _lookup()
        sx = None
        for k in range(fn.n_instructions()):
            op = fn.instruction_id(k)
            counts[lookup.get(op, "other")] += 1
            if op == ca.OP_CALL:
                if sx is None:
                    sx = fn.instructions_sx()
                # the generated code copies the scalar arguments into the work array and reads back the
                # outputs that are used
                counts["copy"] += len(fn.instruction_input(k)) + sum(1 for o in fn.instruction_output(k) if o >= 0)
                _walk(sx[k].which_function(), counts, conditions, trace)
    elif fn.is_a("MXFunction"):
        for k in range(fn.n_instructions()):
            op = fn.instruction_id(k)
            if op == ca.OP_INPUT:
                counts["copy"] += int(fn.nnz_in(fn.instruction_input(k)[0]))
            elif op == ca.OP_OUTPUT:
                counts["copy"] += int(fn.nnz_out(fn.instruction_output(k)[0]))
            elif op == ca.OP_CALL:
                counts["call"] += 1
                _walk(fn.instruction_MX(k).which_function(), counts, conditions, trace)
            else:
                counts["other"] += 1
    elif fn.class_name() == "Switch":
        info = fn.info()
        try:
            c = next(conditions)
        except StopIteration:
            raise ValueError(f"op_counts: no condition left for the conditional {fn.name()!r}") from None
        # casadi's Switch: an integer condition c selects case c, any other value the default case
        # (Function.if_else(name, f_true, f_false): cases [f_false], default f_true)
        c = int(c)
        cases = info["f"]
        chosen = cases[c] if 0 <= c < len(cases) else info["f_def"]
        counts["branch"] += 1
        counts["call"] += 1
        _walk(chosen, counts, conditions, trace)
    else:
        raise TypeError(f"op_counts: cannot count the operations of a {fn.class_name()} Function ({fn.name()})")


def _lookup() -> dict:
    return {code: kind for kind, codes in OP_KINDS.items() for code in codes}


def op_counts(fn: ca.Function, conditions=(), trace: list | None = None) -> dict:
    """Count what one evaluation of ``fn`` executes, by kind (:data:`COUNT_KINDS`, ``total``, ``flops``).

    Parameters
    ----------
    fn : casadi.Function
        An SX Function, possibly with call nodes to nested SX, MX and conditional (``Switch``) Functions.
    conditions : iterable of bool or int
        The value of the condition of each conditional met along the evaluation, in execution order
        (depth first); a true condition of ``Function.if_else(name, f_true, f_false)`` runs ``f_true``.
        Every value must be used: too few or too many is a ``ValueError``.
    trace : list, optional
        Appended with the name of every Function evaluated, in order.

    Returns
    -------
    dict
        Count per kind; ``total`` is their sum (a flat SX Function: ``fn.n_instructions()``) and ``flops``
        the arithmetic instructions (all but constants, moves, calls, conditionals and copies).
    """
    if not fn.is_a("SXFunction"):
        raise TypeError("op_counts needs an SX Function (the exported controller step)")
    counts = {kind: 0 for kind in COUNT_KINDS}
    it = iter(conditions)
    _walk(fn, counts, it, trace)
    if next(it, None) is not None:
        raise ValueError("op_counts: more conditions than conditionals on the evaluation path")
    counts["total"] = int(sum(counts[k] for k in COUNT_KINDS))
    counts["flops"] = counts["total"] - sum(counts[k] for k in _OVERHEAD)
    return counts


def has_conditionals(fn: ca.Function) -> bool:
    """Return True if evaluating ``fn`` can reach a conditional (``Switch``) Function through its call nodes."""
    seen = set()

    def visit(f):
        if f.class_name() == "Switch":
            return True
        if f.name() in seen:
            return False
        seen.add(f.name())
        return any(visit(f.get_function(n)) for n in f.get_function())

    return visit(fn)


def wls_conditions(iterations: int, cap: int) -> list[bool]:
    """Conditions met by a step whose early-exit WLS uses ``iterations`` active-set iterations.

    The first iteration is unrolled in the step; the nested Function then tests ``done`` before each
    further iteration (``relaxhover.control.allocation``): ``iterations - 1`` false conditions and, unless
    the cap was reached, one true one (converged: the state is passed through).

    Parameters
    ----------
    iterations : int
        Active-set iterations the allocation uses, in ``1..cap``.
    cap : int
        Iteration cap of the allocation (``PassiveController.wls_max_iter``).

    Returns
    -------
    list of bool
        The conditions in execution order, for :func:`op_counts`.

    Raises
    ------
    ValueError
        ``iterations`` outside ``1..cap``.
    """
    iterations, cap = int(iterations), int(cap)
    if not 1 <= iterations <= cap:
        raise ValueError(f"WLS iterations must be in 1..{cap}, got {iterations}")
    return [False] * (iterations - 1) + ([True] if iterations < cap else [])


def step_op_counts(controller, iterations: int | None = None, trace: list | None = None) -> dict:
    """:func:`op_counts` of one controller step whose WLS allocation uses ``iterations`` iterations.

    ``iterations`` defaults to the cap (``controller.wls_max_iter``, the worst case). A step without
    conditionals (the unrolled WLS, ``wls_early_exit = False``) costs the same for every value.

    Parameters
    ----------
    controller : PassiveController
        Controller whose ``step`` is counted (``wls_max_iter``: the cap).
    iterations : int, optional
        Active-set iterations used, in ``1..cap``; default the cap.
    trace : list, optional
        Appended with the name of every Function evaluated (see :func:`op_counts`).

    Returns
    -------
    dict
        The :func:`op_counts` result of that execution path.
    """
    step = controller.step
    cap = int(controller.wls_max_iter)
    k = cap if iterations is None else int(iterations)
    conds = wls_conditions(k, cap) if has_conditionals(step) else []
    if not conds and not 1 <= k <= cap:
        raise ValueError(f"WLS iterations must be in 1..{cap}, got {k}")
    return op_counts(step, conds, trace)


def wls_cost_cases(controller, iterations_run=None) -> dict:
    """Operation counts of the best, typical and worst case of the WLS iterations.

    Parameters
    ----------
    controller : PassiveController
        Controller whose ``step`` is counted.
    iterations_run : array of int, optional
        ``wls_iterations`` of every step of a recorded run (diagnostics); typical is the mean count over
        these steps. Without it, typical is omitted.

    Returns
    -------
    dict
        ``best`` (1 iteration), ``worst`` (the cap) and ``typical`` (mean over the run, float counts):
        each ``{"iterations", "counts"}``; ``typical`` also has ``max_iterations`` of the run.
    """
    import numpy as np

    cap = int(controller.wls_max_iter)
    out = {
        "best": {"iterations": 1, "counts": step_op_counts(controller, 1)},
        "worst": {"iterations": cap, "counts": step_op_counts(controller, cap)},
    }
    if iterations_run is not None:
        its = np.asarray(iterations_run, dtype=float).ravel()
        if its.size == 0 or np.any(its != np.round(its)) or its.min() < 1 or its.max() > cap:
            raise ValueError(f"recorded WLS iterations must be integers in 1..{cap}")
        values, freq = np.unique(its.astype(int), return_counts=True)
        per = {int(v): step_op_counts(controller, int(v)) for v in values}
        keys = per[int(values[0])].keys()
        w = freq / freq.sum()
        mean = {key: float(sum(wi * per[int(v)][key] for v, wi in zip(values, w, strict=True))) for key in keys}
        out["typical"] = {"iterations": float(its.mean()), "max_iterations": int(its.max()), "counts": mean}
    return out


def cortex_m4f_estimate(counts: dict, precision: str = "single", clock_hz: float = 168e6, period_s=0.0025) -> dict:
    """Cycles, time and share of the sample period of one step on a Cortex-M4F (assumptions above).

    ``counts`` is an :func:`op_counts` result (or a mean of several). Returns ``{"cycles", "time_us",
    "fraction_of_period", "by_kind"}``.

    Parameters
    ----------
    counts : dict
        Instruction counts per kind and ``total`` (:func:`op_counts`, possibly mean float counts).
    precision : {"single", "double"}
        Cost table: :data:`M4F_SINGLE` for ``"single"``, :data:`M4F_DOUBLE` otherwise.
    clock_hz : float
        CPU clock, Hz.
    period_s : float
        Controller sample period, s.

    Returns
    -------
    dict
        ``cycles`` (float), ``time_us`` (time per step, microseconds), ``fraction_of_period``
        (dimensionless) and ``by_kind`` (cycles per kind, including ``memory``).
    """
    table = M4F_SINGLE if precision == "single" else M4F_DOUBLE
    by_kind = {k: counts.get(k, 0) * table[k] for k in table if k != "memory"}
    # load/store traffic of every instruction that computes a scalar (the call interfaces are counted apart)
    by_kind["memory"] = (counts["total"] - sum(counts.get(k, 0) for k in ("move", "call", "branch", "copy"))) * table[
        "memory"
    ]
    cycles = float(sum(by_kind.values()))
    t = cycles / clock_hz
    return {"cycles": cycles, "time_us": 1e6 * t, "fraction_of_period": t / period_s, "by_kind": by_kind}


def wls_share(controller) -> dict:
    """Instructions per WLS active-set iteration and their share of the worst-case step.

    Early-exit step: the difference of :func:`step_op_counts` between 2 and 1 iterations used (one nested
    iteration with its call and conditional). Unrolled step: the difference between steps built with caps
    of 2 and 1 iterations. Returns ``{"per_iteration", "iterations" (the cap), "wls_iterations_total"
    (per iteration times the cap), "rest", "total" (worst case)}``.
    """
    import dataclasses

    from ..control import PassiveController

    cap = int(controller.wls_max_iter)
    total = step_op_counts(controller)["total"]
    if has_conditionals(controller.step):
        per = step_op_counts(controller, 2)["total"] - step_op_counts(controller, 1)["total"]
    else:
        p = controller.params
        one, two = (
            op_counts(PassiveController(controller.vehicle, dataclasses.replace(p, wls_max_iter=n)).step)["total"]
            for n in (1, 2)
        )
        per = two - one
    return {
        "per_iteration": int(per),
        "iterations": cap,
        "wls_iterations_total": int(per * cap),
        "rest": int(total - per * cap),
        "total": int(total),
    }
