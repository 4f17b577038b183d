"""Independent rigorous checker of ``relaxhover-barrier-1`` certificate files (docs/certificate.md).

The checker does not trust the file's ``dynamics`` field and imports nothing of the search or of the plant: it
rebuilds ``y_dot = F(y) + u G(y)`` from ``vehicle``, ``gyro_sign``, ``damping``, ``failure_mode``, ``failed``,
``working``, ``states`` and ``scale`` in **exact rational arithmetic** (python-flint ``fmpq_mpoly``; every double
of the file is taken as the exact rational it denotes, ``I^-1`` is the exact inverse), forms every condition
polynomial of the theorem exactly, and only then rounds coefficients outwards for the rigorous interval branch
and bound of :mod:`analysis.certificate.interval`. Point conditions (the initial point, candidate
counterexamples) are decided exactly.

Conditions (docs/certificate.md, "The theorem"), each a separate entry of the report:

* ``initial``: ``B(y0) < 0`` (or ``B < 0`` on the initial box); ``initial in domain``: ``y0`` (the box) in ``D``;
* ``target``: ``B > 0`` on the ball ``|y - y_c| <= rho`` (with the optional ``target.states``, a subset ``S``
  of the states: on ``|y_S - y_c,S| <= rho`` with the other states in the bounding box);
* ``decrease u=duty_min|duty_max``: ``L_u - sigma_u B <= 0`` on ``D``;
* ``invariance g<j> u=...``: ``grad g_j . (F + u G) > 0`` where ``g_j = 0`` in ``D``;
  ``invariance <state>=lo|hi u=...``: the outward component of ``F + u G`` is ``<= 0`` on that face of the box
  within ``D`` (the face coordinate substituted exactly).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from fractions import Fraction

import flint
import numpy as np

from relaxhover.errors import InputError

from .interval import PolySet, Search, branch_and_bound, rational_bounds

__all__ = ["FORMAT", "METHOD", "MISMATCH_TOL", "ConditionResult", "VerificationReport", "ExactProblem"]
__all__ += ["parse_certificate", "dynamics_mismatch", "verify_problem", "verify_certificate"]

FORMAT = "relaxhover-barrier-1"
METHOD = (
    "analysis.certificate.verify: dynamics rebuilt from the vehicle in exact rational arithmetic (python-flint), "
    "condition polynomials formed exactly, then float64 interval branch and bound with outward rounding "
    "(natural form intersected with the mean-value form, smear bisection); points decided exactly"
)
MISMATCH_TOL = 1e-9
_MODES = ("brake", "coast", "prop-loss")
_MOTOR = ("torque_constant", "resistance", "battery_voltage")
Q = flint.fmpq


def _fail(msg: str):
    raise InputError(f"certificate: {msg}")


def _q(x) -> flint.fmpq:
    f = Fraction(x)
    return Q(f.numerator, f.denominator)


def _frac(q) -> Fraction:
    return Fraction(int(q.p), int(q.q))


def _num(v, field, *, positive=False, nonneg=False) -> flint.fmpq:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        _fail(f"{field} must be a finite number, got {v!r}")
    if (positive and v <= 0) or (nonneg and v < 0):
        _fail(f"{field} must be {'positive' if positive else 'non-negative'}, got {v!r}")
    return _q(v)


def _vec(v, n, field, **kw) -> list:
    if not isinstance(v, list | tuple) or len(v) != n:
        _fail(f"{field} must be a list of {n} numbers")
    return [_num(x, f"{field}[{i}]", **kw) for i, x in enumerate(v)]


def _per_rotor(rot, key, n, default=None, **kw) -> list:
    if key not in rot:
        if default is None:
            _fail(f"vehicle.rotors.{key} is missing")
        return default
    v = rot[key]
    return _vec(v, n, f"vehicle.rotors.{key}", **kw) if isinstance(v, list) else [_num(v, key, **kw)] * n


def _get(d, key, field):
    if not isinstance(d, dict) or key not in d:
        _fail(f"{field}{key} is missing")
    return d[key]


def _poly(ctx, v, field):
    if not isinstance(v, list):
        _fail(f"{field} must be a list of monomials")
    terms: dict = {}
    n = ctx.nvars()
    for k, mono in enumerate(v):
        e, c = _get(mono, "exponents", f"{field}[{k}]."), _get(mono, "coefficient", f"{field}[{k}].")
        if not isinstance(e, list) or len(e) != n or any(type(x) is not int or x < 0 for x in e):
            _fail(f"{field}[{k}].exponents must be {n} non-negative integers")
        terms[tuple(e)] = terms.get(tuple(e), Q(0)) + _num(c, f"{field}[{k}].coefficient")
    return ctx.from_dict(terms)


@dataclass(frozen=True)
class ExactProblem:
    """The theorem's data in exact rationals (python-flint ``fmpq``), in the scaled state ``y``.

    Attributes
    ----------
    names : tuple of str
        State names.
    scale : tuple of fmpq
        SI value of one unit of each scaled state.
    ctx : flint.fmpq_mpoly_ctx
        Polynomial ring of ``y``; every polynomial below is an ``fmpq_mpoly`` of it.
    drift, input : tuple
        ``F`` and ``G`` (1/s), one polynomial per state.
    barrier : fmpq_mpoly
    multipliers : tuple
        ``(sigma_min, sigma_max)``.
    domain : tuple
        The ``g_j``.
    box : tuple of (lo, hi)
        The bounding box, scaled.
    initial_point, initial_box : tuple or None
        Scaled; exactly one is set.
    target_centre, target_radius : tuple, fmpq
        ``y_c`` and ``rho``.
    duty : tuple
        ``(duty_min, duty_max)``.
    target_states : tuple of int or None
        Indices of the states the target ball constrains (None: all).
    """

    names: tuple
    scale: tuple
    ctx: object
    drift: tuple
    input: tuple
    barrier: object
    multipliers: tuple
    domain: tuple
    box: tuple
    initial_point: tuple | None
    initial_box: tuple | None
    target_centre: tuple
    target_radius: object
    duty: tuple
    target_states: tuple | None = None


def _rotational_dynamics(data, ctx, scale):
    """Exact ``(F, G)`` of the rotational subsystem in ``y`` from the file's vehicle and failure data."""
    veh = _get(data, "vehicle", "")
    rot, mot = _get(veh, "rotors", "vehicle."), _get(veh, "motor", "vehicle.")
    spin = _get(rot, "spin", "vehicle.rotors.")
    if not isinstance(spin, list) or not spin or any(s not in (1, -1) or isinstance(s, bool) for s in spin):
        _fail("vehicle.rotors.spin must be a non-empty list of +1/-1")
    n = len(spin)
    pos = _get(rot, "position", "vehicle.rotors.")
    if not isinstance(pos, list) or len(pos) != n:
        _fail(f"vehicle.rotors.position must have {n} rows")
    pos = [_vec(p, 3, f"vehicle.rotors.position[{i}]") for i, p in enumerate(pos)]
    k = _per_rotor(rot, "thrust_coefficient", n, nonneg=True)
    d = _per_rotor(rot, "drag_coefficient", n, nonneg=True)
    jr = _per_rotor(rot, "inertia", n, positive=True)
    jb = _per_rotor(rot, "bell_inertia", n, default=[j * Q(1, 4) for j in jr], positive=True)
    kt, res, vb = (_num(_get(mot, key, "vehicle.motor."), f"vehicle.motor.{key}", positive=True) for key in _MOTOR)
    bf = _num(mot.get("friction", 0.0), "vehicle.motor.friction", nonneg=True)
    inertia = _get(veh, "inertia", "vehicle.")
    if not isinstance(inertia, list) or len(inertia) != 3:
        _fail("vehicle.inertia must be a 3x3 matrix")
    inertia = [_vec(r, 3, f"vehicle.inertia[{i}]") for i, r in enumerate(inertia)]
    imat = flint.fmpq_mat(3, 3, [x for r in inertia for x in r])
    if any(inertia[a][b] != inertia[b][a] for a in range(3) for b in range(3)):
        _fail("vehicle.inertia must be symmetric")
    minors = [inertia[0][0], inertia[0][0] * inertia[1][1] - inertia[0][1] ** 2, imat.det()]
    if any(m <= 0 for m in minors):
        _fail("vehicle.inertia must be positive definite")
    iinv = imat.inv()
    gamma = _vec(_get(data, "damping", ""), 3, "damping", nonneg=True)
    if _vec(_get(veh, "rotational_damping", "vehicle."), 3, "vehicle.rotational_damping", nonneg=True) != gamma:
        _fail("damping differs from vehicle.rotational_damping (the vehicle must carry the damping applied)")
    gyro = _get(data, "gyro_sign", "")
    if gyro not in ("physical", "paper"):
        _fail(f"gyro_sign must be 'physical' or 'paper', got {gyro!r}")
    sig = Q(-1) if gyro == "physical" else Q(1)
    mode = _get(data, "failure_mode", "")
    if mode not in _MODES:
        _fail(f"failure_mode must be one of {', '.join(_MODES)}, got {mode!r}")
    failed, working = _get(data, "failed", ""), _get(data, "working", "")
    if not isinstance(failed, list) or any(isinstance(m, bool) or not isinstance(m, int) for m in failed):
        _fail("failed must be a list of 1-based motor numbers")
    if isinstance(working, bool) or not isinstance(working, int):
        _fail("working must be one 1-based motor number")
    if sorted(failed + [working]) != list(range(1, n + 1)):
        _fail(f"failed {failed} and working {working} must split the motors 1..{n}")
    names = ["p", "q", "r"] + [f"w{i}" for i in range(1, n + 1)]
    if _get(data, "states", "") != names:
        _fail(f"states must be {names}")
    if len(scale) != 3 + n:
        _fail(f"scale must have {3 + n} entries")
    y = ctx.gens()
    x = [scale[j] * y[j] for j in range(3 + n)]
    om, w = x[:3], x[3:]
    zero = ctx.from_dict({})

    def cross(a, b):
        return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]

    def rhs(u):
        moment, wdot, yaw, hz = [zero, zero, zero], [], zero, zero
        for i in range(n):
            role = "working" if i + 1 == working else mode
            ki, di, ji = (Q(0), Q(0), jb[i]) if role == "prop-loss" else (k[i], d[i], jr[i])
            ci = Q(0) if role == "coast" else Q(1)
            ui = u if role == "working" else Q(0)
            motor = (kt / res) * (ui * vb - kt * w[i])
            tau, thrust = di * w[i] ** 2, ki * w[i] ** 2
            jw = ci * motor - tau - bf * w[i]  # J_i w_dot_i
            wdot.append(jw * (1 / ji))
            moment = [a + b for a, b in zip(moment, cross(pos[i], [zero, zero, -thrust]), strict=True)]
            yaw -= spin[i] * (tau + jw)
            hz += ji * spin[i] * w[i]
        iom = [sum((inertia[a][b] * om[b] for b in range(3)), zero) for a in range(3)]
        gyr, euler = cross(om, [zero, zero, hz]), cross(om, iom)
        moment = [moment[a] + (yaw if a == 2 else zero) + sig * gyr[a] - gamma[a] * om[a] - euler[a] for a in range(3)]
        omdot = [sum((iinv[a, b] * moment[b] for b in range(3)), zero) for a in range(3)]
        return [f * (1 / scale[j]) for j, f in enumerate(omdot + wdot)]

    f0, f1 = rhs(Q(0)), rhs(Q(1))
    return tuple(f0), tuple(b - a for a, b in zip(f0, f1, strict=True)), names


def _box(v, n, field):
    if not isinstance(v, list) or len(v) != n:
        _fail(f"{field} must be {n} [lo, hi] pairs")
    out = [tuple(_vec(b, 2, f"{field}[{i}]")) for i, b in enumerate(v)]
    if any(lo > hi for lo, hi in out):
        _fail(f"{field} has an interval with lo > hi")
    return out


def parse_certificate(data: dict) -> ExactProblem:
    """Validate a ``relaxhover-barrier-1`` dict and return its exact :class:`ExactProblem`.

    Raises
    ------
    InputError
        Malformed or inconsistent file (one line naming the field).
    """
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        _fail(f"format must be {FORMAT!r}")
    states = _get(data, "states", "")
    if not isinstance(states, list):
        _fail("states must be a list of names")
    nv = len(states)
    scale = _vec(_get(data, "scale", ""), nv, "scale", positive=True)
    ctx = flint.fmpq_mpoly_ctx.get(("y", nv), "lex")
    drift, inp, names = _rotational_dynamics(data, ctx, scale)
    mult = _get(data, "multipliers", "")
    sig = tuple(_poly(ctx, _get(mult, key, "multipliers."), f"multipliers.{key}") for key in ("duty_min", "duty_max"))
    dom = _get(data, "domain", "")
    gs = _get(dom, "polynomials", "domain.")
    if not isinstance(gs, list):
        _fail("domain.polynomials must be a list of polynomials")
    box_si = _box(_get(dom, "bounding_box", "domain."), nv, "domain.bounding_box")
    if any(lo >= hi for lo, hi in box_si):
        _fail("domain.bounding_box needs lo < hi in every state")
    ini = _get(data, "initial", "")
    if not isinstance(ini, dict) or len(set(ini) & {"point", "box"}) != 1:
        _fail("initial must have exactly one of 'point' and 'box'")
    ipt, ibox = None, None
    if "point" in ini:
        ipt = tuple(v / s for v, s in zip(_vec(ini["point"], nv, "initial.point"), scale, strict=True))
    if "box" in ini:
        ibox = tuple((lo / s, hi / s) for (lo, hi), s in zip(_box(ini["box"], nv, "initial.box"), scale, strict=True))
    tgt = _get(data, "target", "")
    centre = _vec(_get(tgt, "center", "target."), nv, "target.center")
    rho = _num(_get(tgt, "radius_scaled", "target."), "target.radius_scaled", positive=True)
    sub = tgt.get("states", names)
    if not isinstance(sub, list) or not sub or len(set(sub)) != len(sub) or not set(sub) <= set(names):
        _fail(f"target.states must be distinct state names out of {names}")
    dmin, dmax = (_num(_get(data, key, ""), key) for key in ("duty_min", "duty_max"))
    if not dmin < dmax:
        _fail("duty_min must be smaller than duty_max")
    return ExactProblem(
        names=tuple(names),
        scale=tuple(scale),
        ctx=ctx,
        drift=drift,
        input=inp,
        barrier=_poly(ctx, _get(data, "barrier", ""), "barrier"),
        multipliers=sig,
        domain=tuple(_poly(ctx, g, f"domain.polynomials[{j}]") for j, g in enumerate(gs)),
        box=tuple((lo / s, hi / s) for (lo, hi), s in zip(box_si, scale, strict=True)),
        initial_point=ipt,
        initial_box=ibox,
        target_centre=tuple(c / s for c, s in zip(centre, scale, strict=True)),
        target_radius=rho,
        duty=(dmin, dmax),
        target_states=tuple(names.index(x) for x in sub),
    )


def dynamics_mismatch(problem: ExactProblem, dynamics: dict) -> float:
    """Largest relative coefficient difference of the file's ``dynamics`` to the rebuilt exact ``F``, ``G``.

    Per polynomial: ``max_alpha |c_file - c_exact| / max_alpha |c_exact|`` (an identically zero ``c_exact``: the
    largest coefficient of ``F`` resp. ``G`` instead); the largest over all ``F_j``, ``G_j``.

    Parameters
    ----------
    problem : ExactProblem
        The exact data, with ``F`` and ``G`` rebuilt from the vehicle.
    dynamics : dict
        The file's ``dynamics`` field: ``{"drift": [...], "input": [...]}``, one polynomial (file form) per state.

    Returns
    -------
    float
        The largest relative difference (dimensionless; ``inf`` where the rebuilt ``F`` or ``G`` is zero and the
        file's is not).

    Raises
    ------
    InputError
        Malformed ``dynamics``.
    """
    out = 0.0
    for key, exact in (("drift", problem.drift), ("input", problem.input)):
        polys = _get(dynamics, key, "dynamics.")
        if not isinstance(polys, list) or len(polys) != len(exact):
            _fail(f"dynamics.{key} must have {len(exact)} polynomials")
        family = max((abs(_frac(c)) for ex in exact for c in ex.coeffs()), default=Fraction(0))
        for j, (raw, ex) in enumerate(zip(polys, exact, strict=True)):
            diff = _poly(problem.ctx, raw, f"dynamics.{key}[{j}]") - ex
            worst = max((abs(_frac(c)) for c in diff.coeffs()), default=Fraction(0))
            sc = max((abs(_frac(c)) for c in ex.coeffs()), default=family)
            out = max(out, float(worst / sc) if sc else (math.inf if worst else 0.0))
    return out


@dataclass(frozen=True)
class ConditionResult:
    """One condition of the theorem.

    Attributes
    ----------
    name : str
    proven : bool
    status : {"proven", "counterexample", "unresolved", "skipped"}
    margin : float or None
        Rigorous lower bound of the margin when proven (``-sup`` of what must be negative; 1 for ``initial``,
        ``target``, 1/s for decrease and invariance); ``None`` when not proven or when the region is empty.
    sampled_margin : float or None
        Smallest margin at a point found in the region (an upper bound of the true margin), if any.
    boxes : int
        Boxes enclosed for this condition.
    """

    name: str
    proven: bool
    status: str
    margin: float | None
    sampled_margin: float | None
    boxes: int


@dataclass(frozen=True)
class VerificationReport:
    """Result of :func:`verify_certificate`.

    Attributes
    ----------
    ok : bool
        Every condition proven (the theorem applies).
    conditions : tuple of ConditionResult
    dynamics_mismatch : float or None
        Largest relative coefficient difference of the file's ``dynamics`` to the rebuilt one.
    failed_at : dict or None
        ``condition``, ``counterexample`` (bool: a point where the condition is violated was proven),
        ``box`` (SI, ``[[lo, hi], ...]``, outward rounded), ``point`` (SI) and ``message``.
    boxes_total : int
    method : str
    """

    ok: bool
    conditions: tuple
    dynamics_mismatch: float | None
    failed_at: dict | None
    boxes_total: int
    method: str = METHOD

    def to_dict(self) -> dict:
        """JSON-ready form for the file's ``verification`` field (non-finite numbers become ``None``)."""
        out = {"method": self.method, "ok": self.ok, "boxes": self.boxes_total}
        out["margins"] = {c.name: c.margin for c in self.conditions}
        out["conditions"] = [dataclasses.asdict(c) for c in self.conditions]
        return out | {"dynamics_mismatch": self.dynamics_mismatch, "failed_at": self.failed_at}


def _failure(condition, counterexample, box, point, message):
    return {"condition": condition, "counterexample": counterexample, "box": box, "point": point, "message": message}


def _clean(x):
    return float(x) if x is not None and math.isfinite(x) else None


def _fbox(box):
    return tuple(np.array([rational_bounds(_frac(b[k]))[k] for b in box]) for k in (0, 1))  # outward float box


def _exact_dict(p):
    return {e: _frac(c) for e, c in zip(p.monoms(), p.coeffs(), strict=True)}


@dataclass
class _Task:
    name: str
    polys: list  # fmpq_mpoly: objective first, then the region polynomials
    strict: bool
    root: tuple  # rational (lo, hi) per coordinate in y
    region: tuple = ()
    surface: int | None = None
    second_order: tuple = (0,)
    fixed: dict = dataclasses.field(default_factory=dict)  # coordinate -> exact face value


def _tasks(pb: ExactProblem) -> list:
    n, box, gs = len(pb.names), list(pb.box), list(pb.domain)
    reg = tuple(range(1, 1 + len(gs)))
    ulabels = (("duty_min", pb.duty[0]), ("duty_max", pb.duty[1]))
    out = []
    if pb.initial_box is not None:
        out.append(_Task("initial", [pb.barrier], True, tuple(pb.initial_box)))
        out += [_Task("initial in domain", [-g], False, tuple(pb.initial_box)) for g in gs]
    rho, sub = pb.target_radius, range(n) if pb.target_states is None else pb.target_states
    ball = rho**2 - sum(((pb.ctx.gens()[i] - pb.target_centre[i]) ** 2 for i in sub), pb.ctx.from_dict({}))
    root = tuple((c - rho, c + rho) if i in sub else box[i] for i, c in enumerate(pb.target_centre))
    out.append(_Task("target", [-pb.barrier, ball], True, root, (1,), None, (0, 1)))
    for (lab, u), sig in zip(ulabels, pb.multipliers, strict=True):
        lie = sum((pb.barrier.derivative(j) * (pb.drift[j] + u * pb.input[j]) for j in range(n)), pb.ctx.from_dict({}))
        out.append(_Task(f"decrease u={lab}", [lie - sig * pb.barrier] + gs, False, tuple(box), reg))
    for j, g in enumerate(gs):
        for lab, u in ulabels:
            h = sum((g.derivative(i) * (pb.drift[i] + u * pb.input[i]) for i in range(n)), pb.ctx.from_dict({}))
            out.append(_Task(f"invariance g{j + 1} u={lab}", [-h] + gs, True, tuple(box), reg, surface=1 + j))
    for i in range(n):
        for side, v in (("lo", box[i][0]), ("hi", box[i][1])):
            for lab, u in ulabels:
                f = (pb.drift[i] + u * pb.input[i]).subs({i: v})
                root = tuple((Q(0), Q(0)) if k == i else box[k] for k in range(n))
                polys = [f if side == "hi" else -f] + [g.subs({i: v}) for g in gs]
                out.append(_Task(f"invariance {pb.names[i]}={side} u={lab}", polys, False, root, reg, fixed={i: v}))
    return out


def _confirm(pb: ExactProblem, task: _Task, res) -> bool:
    """Exact re-check of a counterexample reported by the branch and bound."""
    region_box = pb.box if task.name != "target" and (task.region or task.surface is not None) else task.root
    if res.witness == "point":
        y = [_q(float(v)) for v in res.point]
        for i, v in task.fixed.items():
            y[i] = v
        if not all(lo <= y[i] <= hi for i, (lo, hi) in enumerate(region_box) if i not in task.fixed):
            return False
        if any(task.polys[j](*y) < 0 for j in task.region):
            return False
        val = task.polys[0](*y)
        return val >= 0 if task.strict else val > 0
    a, b = ([_q(float(v)) for v in p] for p in res.box)
    inside = all(lo <= a[i] and b[i] <= hi for i, (lo, hi) in enumerate(region_box))
    g = task.polys[task.surface]
    return inside and g(*a) * g(*b) < 0


def _si_box(pb, task, lo, hi):
    out = []
    for i, s in enumerate(pb.scale):
        if i in task.fixed:
            v = float(_frac(task.fixed[i] * s))
            out.append([v, v])
        else:
            a, b = _frac(_q(float(lo[i])) * s), _frac(_q(float(hi[i])) * s)
            out.append([rational_bounds(a)[0], rational_bounds(b)[1]])
    return out


def _merge(a: ConditionResult | None, b: ConditionResult) -> ConditionResult:
    """One condition checked by several runs (the initial box in the domain, one run per ``g_j``)."""
    if a is None:
        return b
    margin = None if a.margin is None or b.margin is None else min(a.margin, b.margin)
    samp = [m for m in (a.sampled_margin, b.sampled_margin) if m is not None]
    status = a.status if a.status != "proven" else b.status
    return ConditionResult(a.name, a.proven and b.proven, status, margin, min(samp, default=None), a.boxes + b.boxes)


def _initial_point(pb: ExactProblem):
    """Exact checks of condition 1 at the initial point: two results and the failure record (or None)."""
    y0, failed_at = pb.initial_point, None
    b0 = pb.barrier(*y0)
    gmin = min((g(*y0) for g in pb.domain), default=None)
    inside = all(lo <= v <= hi for v, (lo, hi) in zip(y0, pb.box, strict=True)) and (gmin is None or gmin >= 0)
    m1, m2 = rational_bounds(_frac(-b0))[0], None if gmin is None else rational_bounds(_frac(gmin))[0]
    out = [ConditionResult("initial", b0 < 0, "proven" if b0 < 0 else "counterexample", m1 if b0 < 0 else None, m1, 0)]
    st = "proven" if inside else "counterexample"
    out.append(ConditionResult("initial in domain", inside, st, m2 if inside else None, m2, 0))
    si = [float(_frac(v * s)) for v, s in zip(y0, pb.scale, strict=True)]
    for c in out:
        if not c.proven and failed_at is None:
            msg = f"{c.name} is violated at the initial point (exact arithmetic)"
            failed_at = _failure(c.name, True, [[v, v] for v in si], si, msg)
    return out, failed_at


def _run(pb: ExactProblem, task: _Task, budget: int, progress):
    """One branch and bound run of a task: its result and the failure record (or None)."""
    ps = PolySet([_exact_dict(p) for p in task.polys], len(pb.names), second_order=task.second_order)
    search = Search(ps, 0, task.strict, task.region, task.surface)
    res = branch_and_bound(search, *_fbox(task.root), max(budget, 0), progress=progress)
    proven, status = res.status == "proven", res.status
    if status == "counterexample" and not _confirm(pb, task, res):
        status = "unresolved"
    margin = (0.0 - res.bound if res.bound > -math.inf else math.inf) if proven else None
    sampled = 0.0 - res.sampled if res.sampled > -math.inf else None
    result = ConditionResult(task.name, proven, status, margin, sampled, res.boxes)
    if proven:
        return result, None
    point = None
    if res.point is not None:
        point = [float(_frac(_q(float(v)) * s)) for v, s in zip(res.point, pb.scale, strict=True)]
        for i, v in task.fixed.items():
            point[i] = float(_frac(v * pb.scale[i]))
    why = {
        "counterexample": f"{task.name} is violated (proven, {res.witness} witness in this box)",
        "unresolved": f"{task.name} not proven within the box budget (or a box could not be split)",
    }[status]
    box = _si_box(pb, task, *res.box) if res.box is not None else None
    return result, _failure(task.name, status == "counterexample", box, point, why)


def verify_problem(
    problem: ExactProblem, max_boxes: int = 4_000_000, progress: Callable[[str, int, int], None] | None = None
) -> VerificationReport:
    """Check conditions 1-4 of docs/certificate.md for exact data (arguments as :func:`verify_certificate`).

    Parameters
    ----------
    problem : ExactProblem
        The exact data (:func:`parse_certificate`).
    max_boxes : int, default 4_000_000
        Work cap: boxes enclosed over all conditions together. Conditions left when it is used up are not proven.
    progress : callable, optional
        ``progress(condition_name, boxes_done_total, boxes_pending)`` after each batch of boxes.

    Returns
    -------
    VerificationReport
        The result of every condition (its ``dynamics_mismatch`` is None: no file is compared here).
    """
    pb, used, failed_at = problem, 0, None
    merged: dict = {}
    if pb.initial_point is not None:
        first, failed_at = _initial_point(pb)
        merged.update({c.name: c for c in first})
    else:
        inside = all(bl <= lo and hi <= bh for (lo, hi), (bl, bh) in zip(pb.initial_box, pb.box, strict=True))
        st = "proven" if inside else "counterexample"
        m0 = math.inf if inside else None
        merged["initial in domain"] = ConditionResult("initial in domain", inside, st, m0, None, 0)
        if not inside:
            failed_at = _failure("initial in domain", True, None, None, "the initial box is not in the bounding box")
    for task in _tasks(pb):
        if failed_at is not None:
            if task.name not in merged:
                merged[task.name] = ConditionResult(task.name, False, "skipped", None, None, 0)
            continue
        cb = None if progress is None else (lambda b, p, _n=task.name, _u=used: progress(_n, _u + b, p))
        result, failed_at = _run(pb, task, max_boxes - used, cb)
        used += result.boxes
        merged[task.name] = _merge(merged.get(task.name), result)
    order = ["initial", "initial in domain"]
    conds = sorted(merged.values(), key=lambda c: order.index(c.name) if c.name in order else 2)
    conds = tuple(
        dataclasses.replace(c, margin=_clean(c.margin), sampled_margin=_clean(c.sampled_margin)) for c in conds
    )
    ok = failed_at is None and all(c.proven for c in conds)
    return VerificationReport(ok, conds, None, failed_at, used)


def verify_certificate(
    data: dict, max_boxes: int = 4_000_000, progress: Callable[[str, int, int], None] | None = None
) -> VerificationReport:
    """Rigorously check a ``relaxhover-barrier-1`` certificate (docs/certificate.md, conditions 1-4).

    Parameters
    ----------
    data : dict
        The parsed JSON file.
    max_boxes : int, default 4_000_000
        Work cap: boxes enclosed over all conditions together (never a wall-clock limit). Conditions left when
        it is used up are not proven.
    progress : callable, optional
        ``progress(condition_name, boxes_done_total, boxes_pending)`` after each batch of boxes.

    Returns
    -------
    VerificationReport
        ``ok`` is True only if every condition is proven and the file's informative ``dynamics`` (if present)
        agrees with the rebuilt one to ``MISMATCH_TOL`` relative to each polynomial's coefficient scale. On a
        mismatch no condition is checked.

    Raises
    ------
    InputError
        Malformed or inconsistent file.
    """
    pb = parse_certificate(data)
    mismatch = dynamics_mismatch(pb, data["dynamics"]) if "dynamics" in data else None
    if mismatch is not None and not mismatch <= MISMATCH_TOL:
        names = dict.fromkeys(["initial", "initial in domain"] + [t.name for t in _tasks(pb)])
        conds = tuple(ConditionResult(name, False, "skipped", None, None, 0) for name in names)
        msg = f"the file's dynamics differ from the rebuilt ones by {mismatch:.3g} (relative) > {MISMATCH_TOL:g}"
        return VerificationReport(False, conds, _clean(mismatch), _failure("dynamics", False, None, None, msg), 0)
    rep = verify_problem(pb, max_boxes, progress)
    return dataclasses.replace(rep, dynamics_mismatch=mismatch)
