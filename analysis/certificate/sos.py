"""The sum-of-squares search for a no-recovery barrier: :func:`search_barrier`.

The method (research/certificate/REPORT.md), in the angular-momentum coordinates ``z = (l, v, s)`` of
:mod:`analysis.certificate.momentum`, where the duty enters only the working rotor's speed:

1. **Witness first.** Sampled duty sequences from the start (:func:`analysis.certificate.samples.witness_search`).
   One that enters the target ball is a recovery: the answer is "a recovery exists", never a search.
2. **Domain.** The smallest invariant momentum ball with the failed rotors at rest (:func:`ball_radius`), enlarged
   by a margin, and the funnel ``1 - |l|^2 - K sum s_i`` through the start; its face is proven invariant by a
   sum-of-squares program (:func:`funnel_margin`). Where no momentum ball is invariant (possible with the
   paper's gyro sign) the energy ellipsoid passed in is used instead.
3. **Seed.** A quadratic (else degree-``degree``) polynomial of ``(l, v)`` that is ``<= -1`` on the forward samples
   (after the failed rotors have nearly stopped) and ``>= 1`` on states that reach the target backwards
   (:func:`analysis.certificate.samples.separator`). If none exists, no barrier of that degree exists on the
   samples: the answer is "no barrier".
4. **Barrier of the stopped subsystem** ``(l, v)`` (4 variables): sigma-steps (``B`` fixed: the exact margin of
   ``B``) and linearised joint trust-region steps in ``(B, sigma)``, each scored by the exact sigma-step; a
   rejected joint step falls back to a B-step (:class:`analysis.certificate.sosprog.BarrierProgram`). It stops at
   ``eps > 0`` after at most ``polish`` further improving steps (a larger margin for the rigorous checker), when
   ``eps`` stalls, when at its rate over the last ``stall`` iterations it would not reach 0 within the iteration
   cap (progress slows down, so this projection is optimistic), or at the cap.
5. **Lift** to all states: ``B = B4(l, v) + c sum_i s_i`` with the same multipliers; the decay of the braking
   rotors pays for their moments. ``c`` is chosen among fractions of the start's budget by the decrease margin on
   samples of the domain refined by local maximisation; target and start are checked the same way.
6. ``B``, the multipliers and the domain go back to the product's scaled state ``y`` by the inverse substitution.

Every number is seeded or capped by a count (no wall-time limits): a run gives the same coefficients on any load.
The result is a *candidate*: :func:`analysis.certificate.pipeline.certify` has it checked rigorously.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from .momentum import (
    MomentumCoordinates,
    ball_radius,
    box_polynomials,
    funnel_domain,
    funnel_margin,
    funnel_polynomial,
    momentum_coordinates,
    tube_polynomials,
)
from .polynomial import Polynomial
from .samples import backward_samples, separator, witness_search
from .sosprog import BarrierProgram, Basis
from .system import Domain, RateSystem, StartState

__all__ = ["SearchSettings", "SearchResult", "search_barrier", "target_polynomial"]


@dataclasses.dataclass(frozen=True)
class SearchSettings:
    """Counts, caps and margins of :func:`search_barrier` (defaults sized for ``relaxhover certify``).

    Attributes
    ----------
    witness_count, witness_rounds : int
        Duty sequences per round of the witness search, and refinement rounds after the first.
    horizon, dt : float
        Witness horizon and RK4 step, s.
    backward_count : int
        Backward trajectories (half from stable steady spins, half from the target ball).
    backward_horizon : float
        s.
    iterations : int
        Cap of the SOS iterations (joint step + sigma-step, perhaps a B-step).
    stall : int
        Stop when the margin improved by less than ``max(1e-3, 1e-2 |eps|)`` over this many iterations, or when,
        at its rate over this many iterations, it would still be negative at the iteration cap.
    polish : int
        Improving iterations allowed after the first ``eps > 0``.
    multiplier_degree : int
        Degree of ``sigma_u``.
    target_margin : float
        SOS margin of ``B > 0`` on the target (``B(start) = -1``).
    speed_margin : float
        Working-rotor speed range ``[0, (1 + speed_margin) w_free]``, failed rotors ``[0, (1 + ..) w_i(0)]``.
    ball_margin : float
        Momentum radius ``(1 + ball_margin)`` times the smallest invariant one.
    funnel_slack : float
        ``g(start)`` of the funnel.
    tube_width : float
        Half-width of the tubes around equal spin-down of identical failed rotors (scaled speed).
    lift_fractions : tuple of float
        Candidates ``c sum_i s_i(0)`` (so ``B(start) = -1 + fraction``).
    lift_samples : int
        Samples of the domain for the lift's decrease check.
    """

    witness_count: int = 400
    witness_rounds: int = 8
    horizon: float = 8.0
    dt: float = 1e-3
    backward_count: int = 3000
    backward_horizon: float = 2.0
    iterations: int = 40
    stall: int = 10
    polish: int = 2
    multiplier_degree: int = 2
    target_margin: float = 0.02
    speed_margin: float = 0.01
    ball_margin: float = 0.05
    funnel_slack: float = 0.1
    tube_width: float = 0.05
    lift_fractions: tuple = (0.05, 0.1, 0.2, 0.3, 0.45, 0.6)
    lift_samples: int = 60000


@dataclasses.dataclass(frozen=True)
class SearchResult:
    """Outcome of :func:`search_barrier`.

    Attributes
    ----------
    ok : bool
        A candidate was found (to be checked rigorously; not yet a certificate).
    barrier : Polynomial or None
        ``B(y)`` in the product's scaled state (all ``3 + n`` states).
    multipliers : tuple of Polynomial or None
        ``(sigma_min, sigma_max)`` in ``y``.
    domain : Domain or None
        The search's own domain (polynomials in ``y``, SI box, notes), which the certificate must use.
    message : str
        One line: the margins of the candidate, or why there is none.
    details : dict
        Status, margins, iteration history, sizes, settings and timings (see :meth:`summary`).
    """

    ok: bool
    barrier: Polynomial | None
    multipliers: tuple | None
    domain: Domain | None
    message: str
    details: dict

    def summary(self) -> dict:
        """Plain-Python summary: status, eps, iterations, times (s), Gram sizes, solver, seed, margins."""
        return dict(self.details)


def _solver_name() -> str:
    try:
        import clarabel
        import cvxpy

        return f"cvxpy {cvxpy.__version__} + Clarabel {clarabel.__version__}"
    except ImportError:  # pragma: no cover - reported, not used
        return "cvxpy + Clarabel (not installed)"


def _free_speed(system: RateSystem) -> float:
    """Steady working-rotor speed at ``duty_max`` from the product's polynomial (rad/s)."""
    j = 2 + system.working
    poly = system.drift[j] + system.input[j] * system.duty_max
    c = [0.0, 0.0, 0.0]
    for e, v in poly.terms.items():
        if any(e[k] for k in range(system.n) if k != j):
            raise ValueError("the working rotor's speed equation depends on other states")
        c[e[j]] += v
    roots = np.roots([c[2], c[1], c[0]]) if c[2] else np.array([-c[0] / c[1]])
    real = roots[np.isreal(roots)].real
    return float(np.max(real[real > 0])) * float(system.scale[j])


def _tops(system: RateSystem, start: StartState, margin: float) -> np.ndarray:
    tops = np.empty(system.n - 3)
    for i in range(system.n - 3):
        if i + 1 == system.working:
            tops[i] = (1 + margin) * _free_speed(system)
        else:
            tops[i] = (1 + margin) * max(float(start.x[3 + i]), 1e-3 * float(system.scale[3 + i]))
    return tops


def target_polynomial(system: RateSystem) -> Polynomial:
    """``rho^2 - sum_T (y_i - y_c,i)^2`` in ``y``."""
    n, yc = system.n, system.target_center / system.scale
    out = Polynomial.constant(n, system.target_radius**2)
    for i in system.target_states:
        d = Polynomial.variable(n, i) - float(yc[i])
        out = out - d * d
    return out


def _done(ok, message, details, t0, barrier=None, multipliers=None, domain=None) -> SearchResult:
    details["times"]["total_s"] = time.perf_counter() - t0
    details["message"] = message
    return SearchResult(ok, barrier, multipliers, domain, message, details)


def _domain_setup(system, start, domain, cfg, say):
    """Coordinates, domain polynomials in ``z`` and the returned Domain; or a failure message."""
    tops = _tops(system, start, cfg.speed_margin)
    duties = (system.duty_min, system.duty_max)
    try:
        unit = momentum_coordinates(system, 1.0, tops)
    except ValueError as exc:
        return None, f"the momentum coordinates do not separate the duty: {exc}"
    r_min = ball_radius(unit)
    y0 = np.asarray(start.x, dtype=float) / system.scale
    info = {"ball_radius_min": r_min, "tops": tops.tolist(), "dropped": unit.dropped}
    if np.isfinite(r_min):
        l0 = float(np.linalg.norm(unit.to_z(y0)[0, :3]))
        radius = max((1 + cfg.ball_margin) * r_min, l0 * np.sqrt(2.0))
        coords = momentum_coordinates(system, radius, tops)
        z0 = coords.to_z(y0)[0]
        s0 = float(np.sum(z0[4:]))
        gain = (1 - float(z0[:3] @ z0[:3]) - cfg.funnel_slack) / s0 if s0 > 0 else 0.0
        g = funnel_polynomial(coords, gain)
        margin = funnel_margin(coords, g, duties)
        info |= {"kind": "momentum funnel", "radius": radius, "funnel_gain": gain, "funnel_sos_margin": margin}
        say(
            f"[search] momentum ball R = {radius:.4g} N m s (smallest invariant {r_min:.4g}); funnel K = {gain:.4g}, "
            f"face margin {margin:.3g}"
        )
        if not margin > 0:
            return None, (
                f"the braking transient cannot be lifted: the momentum funnel 1 - |L/R|^2 - {gain:.3g} sum w_i/top_i "
                f"(R = {radius:.3g} N m s) is not proven invariant (SOS face margin {margin:.3g}; the failed rotors "
                "decay too slowly for their moments)"
            )
        tubes, pairs = tube_polynomials(coords, z0, cfg.tube_width)
        if pairs:
            info["tubes"] = {"pairs": pairs, "width": cfg.tube_width}
            say(f"[search] tubes of width {cfg.tube_width:g} around equal spin-down of motors {pairs}")
        return (coords, [g], tubes, funnel_domain(coords, g, gain, tubes=tubes, tube_pairs=pairs), z0, info), None
    # no invariant momentum ball (paper gyro sign): the energy domain that was passed in
    tops = np.asarray(domain.box[3:, 1], dtype=float)
    probe = momentum_coordinates(system, 1.0, tops)
    pts = np.array(domain.box, dtype=float)
    corners = np.array(np.meshgrid(*pts[:3])).reshape(3, -1).T
    radius = float(np.max(np.linalg.norm(corners @ np.asarray(system.vehicle.inertia).T, axis=1)))
    coords = momentum_coordinates(system, radius, tops) if radius > 0 else probe
    gs = [coords.poly_to_z(g) for g in domain.polynomials]
    info |= {"kind": "energy ellipsoid (no momentum ball is invariant)", "radius": radius}
    say("[search] no invariant momentum ball: the energy ellipsoid is the domain")
    return (coords, gs, [], domain, coords.to_z(y0)[0], info), None


def _seed(coords: MomentumCoordinates, forward_x, backward_x, base4, z0, degree, rng):
    """Separator seed over (l, v): coefficients over Basis(4, degree) and the LP violations tried."""
    sysm = coords.system
    zf = coords.to_z(forward_x / sysm.scale)
    s_sum = np.sum(zf[:, 4:], axis=1)
    for thr in (0.05, 0.2, np.inf):
        sel = zf[s_sum <= thr * max(1, coords.n - 4)]
        if len(sel) >= 200:
            break
    zf4 = np.concatenate([sel[:, :4], z0[None, :4]])
    zb4 = coords.to_z(backward_x / sysm.scale)[:, :4]

    def inside(z):
        ok = np.abs(z[:, 3]) <= 1
        for g in base4:
            ok &= g(z) >= 0
        return ok

    zf4, zb4 = zf4[inside(zf4)], zb4[inside(zb4)]
    tried = {}
    for deg in sorted({2, degree}):
        basis = Basis(4, deg)
        c, viol = separator(zf4, zb4, basis, rng)
        tried[deg] = viol
        if viol <= 1e-9:
            big = Basis(4, degree)
            out = np.zeros(len(big))
            for k, m in enumerate(basis.monomials):
                out[big.index[m]] = c[k]
            val = big.evaluate(z0[None, :4])[0] @ out
            return out / abs(val), tried, (len(zf4), len(zb4))
    return None, tried, (len(zf4), len(zb4))


def _improve(prog: BarrierProgram, b0, cfg, say):
    """SOS iterations (module docstring, step 4).

    Returns the best (B, sigma, eps), the history of eps, an error text or None, and why it stopped:
    ``"positive"``, ``"stall"``, ``"projection"`` or ``"cap"``.
    """
    first = prog.sigma_step(b0)
    best = {"B": b0, "S": first.multipliers, "eps": first.eps}
    history = [first.eps]
    if not first.ok:
        return best, history, f"the sigma-step on the seed failed ({first.status})", "error"
    rb = 0.5 * float(np.max(np.abs(b0)))
    rs = 0.5 * max(float(np.max(np.abs(s))) for s in best["S"]) + 1.0
    after, stop = 0, "cap"
    for it in range(cfg.iterations):
        joint = prog.joint_step(best["B"], best["S"], rb, rs)
        trial = prog.sigma_step(joint.barrier) if joint.ok else None
        if trial is not None and trial.ok and trial.eps > best["eps"]:
            best = {"B": joint.barrier, "S": trial.multipliers, "eps": trial.eps}
            rb, rs, how = 1.5 * rb, 1.5 * rs, "joint"
        else:
            rb, rs, how = 0.4 * rb, 0.4 * rs, "rejected"
            bstep = prog.barrier_step(best["S"])
            if bstep.ok:
                again = prog.sigma_step(bstep.barrier)
                if again.ok and again.eps > best["eps"]:
                    best = {"B": bstep.barrier, "S": again.multipliers, "eps": again.eps}
                    how = "B-step"
        history.append(best["eps"])
        say(f"[search] iteration {it + 1}: eps {best['eps']:.4g} ({how})")
        if best["eps"] > 0:
            after += how != "rejected"
            if after > cfg.polish or how == "rejected":
                stop = "positive"
                break
            continue
        window = history[-cfg.stall - 1 :]
        if len(history) > cfg.stall and window[-1] - window[0] < max(1e-3, 1e-2 * abs(window[-1])):
            stop = "stall"
            break
        left = cfg.iterations - (it + 1)
        if len(history) > cfg.stall and left > 0 and window[-1] + (window[-1] - window[0]) / cfg.stall * left < 0:
            stop = "projection"
            break
    return best, history, None, stop


def _domain_samples(coords: MomentumCoordinates, gs, rng, count: int, extra, spread=None) -> np.ndarray:
    """Points of the domain in ``z``: random (small failed speeds favoured) plus the reachable ``extra``.

    With ``spread`` (the tube width) the failed speeds are a shared value plus a perturbation of that size.
    """
    m = coords.n - 4
    pts = []
    while sum(len(p) for p in pts) < count:
        k = 4 * count
        s = rng.uniform(0, 1, (k, m)) ** rng.choice([1.0, 3.0, 8.0], size=(k, 1))
        if spread is not None:
            s = np.clip(s[:, :1] + rng.uniform(-spread, spread, (k, m)), 0.0, 1.0)
        d = rng.normal(size=(k, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        r = rng.uniform(0, 1, (k, 1)) ** rng.choice([1 / 3, 1.0, 0.05], size=(k, 1))
        z = np.concatenate([d * r * 1.0001, rng.uniform(-1, 1, (k, 1)), s], axis=1)
        ok = np.ones(k, bool)
        for g in gs:
            ok &= g(z) >= 0
        pts.append(z[ok])
    z = np.concatenate(pts)[:count]
    return np.concatenate([z, extra]) if len(extra) else z


def _local_max(poly: Polynomial, starts, gs, bounds) -> float:
    """Largest value of ``poly`` found by SLSQP from ``starts`` within ``g >= 0`` and the bounds."""
    from scipy.optimize import minimize

    grad = poly.gradient()
    cons = [
        {"type": "ineq", "fun": (lambda z, g=g: g(z)), "jac": (lambda z, g=g: np.array([q(z) for q in g.gradient()]))}
        for g in gs
    ]
    best = -np.inf
    for z in starts:
        res = minimize(
            lambda x: -poly(x),
            z,
            jac=lambda x: -np.array([q(x) for q in grad]),
            bounds=bounds,
            constraints=cons,
            method="SLSQP",
            options={"maxiter": 200, "ftol": 1e-12},
        )
        x = np.clip(res.x, [b[0] for b in bounds], [b[1] for b in bounds])
        if all(g(x) >= -1e-12 for g in gs):
            best = max(best, poly(x))
        best = max(best, poly(z))
    return float(best)


def _lift(coords, b4, s4, gs, fields, target_z, z0, cfg, rng, reach, say, spread=None):
    """Step 5: the lifted barrier and multipliers in ``z``, its sampled margins, or a failure message."""
    n = coords.n
    bl = coords.lifted(b4)
    sl = [coords.lifted(s) for s in s4]
    ssum = sum((Polynomial.variable(n, i) for i in coords.failed_slots), Polynomial(n))
    s0 = float(np.sum(z0[4:]))
    base = [bl.lie_derivative(f) - s * bl for f, s in zip(fields, sl, strict=True)]
    slope = [ssum.lie_derivative(f) - s * ssum for f, s in zip(fields, sl, strict=True)]
    zs = _domain_samples(coords, gs, rng, cfg.lift_samples, reach, spread)
    v0 = [p(zs) for p in base]
    v1 = [p(zs) for p in slope]
    # the target: the ball in the target states, failed rotors anywhere in their ranges
    tz = _target_samples(coords, rng, cfg.lift_samples // 4)
    tb0, tb1 = bl(tz), ssum(tz)
    bounds = [(-1.0, 1.0)] * 4 + [(0.0, 1.0)] * (n - 4)
    bounds[:3] = [(-1.0001, 1.0001)] * 3
    cands = [f / s0 for f in cfg.lift_fractions] if s0 > 0 else [0.0]
    scored = []
    for c in cands:
        worst = max(float(np.max(a + c * b)) for a, b in zip(v0, v1, strict=True))
        tmin = float(np.min(tb0 + c * tb1))
        scored.append((-worst, tmin, c))
    scored.sort(key=lambda t: -min(t[0], 1e9))
    for margin, tmin, c in scored:
        if margin <= 0 or tmin <= 0:
            continue
        refined = []
        for k in range(len(fields)):
            starts = zs[np.argsort(-(v0[k] + c * v1[k]))[:8]]
            refined.append(-_local_max(base[k] + slope[k] * c, starts, gs, bounds))
        if min(refined) <= 0:
            say(f"[search] lift c = {c:.4g}: sampled margin {margin:.3g}, local search finds {min(refined):.3g}")
            continue
        b7 = bl + ssum * c
        tmin_ref = _target_min(b7, target_z, tz[np.argsort(tb0 + c * tb1)[:8]], n)
        if tmin_ref <= 0:
            continue
        info = {
            "lift_c": c,
            "decrease_margins_sampled": refined,
            "target_min_sampled": tmin_ref,
            "initial_value": float(b7(z0)),
        }
        say(
            f"[search] lift c = {c:.4g}: decrease margins {refined[0]:.3g} / {refined[1]:.3g}, target min "
            f"{tmin_ref:.3g}, B(start) = {info['initial_value']:.3g}"
        )
        return b7, sl, info, None
    best = max(scored, key=lambda t: t[0])
    return (
        None,
        None,
        {"lift_scores": scored},
        (
            f"the braking transient cannot be lifted: B4 + c sum s_i violates the decrease condition on the domain "
            f"for every c tried (best sampled margin {best[0]:.3g} at c = {best[2]:.3g}; B(start) = -1 + c sum s_i(0))"
        ),
    )


def _target_samples(coords: MomentumCoordinates, rng, count: int) -> np.ndarray:
    sysm = coords.system
    idx = list(sysm.target_states)
    d = rng.normal(size=(count, len(idx)))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    y = np.zeros((count, sysm.n))
    y[:, idx] = (
        sysm.target_center[idx] / sysm.scale[idx] + d * sysm.target_radius * rng.uniform(0, 1, (count, 1)) ** 0.25
    )
    for i in range(3, sysm.n):
        if i not in idx:
            y[:, i] = rng.uniform(0, 1, count) * coords.tops[i - 3] / sysm.scale[i]
    return coords.to_z(y)


def _target_min(b7: Polynomial, target_z: Polynomial, starts, n) -> float:
    bounds = [(-10.0, 10.0)] * 4 + [(0.0, 1.0)] * (n - 4)
    return -_local_max(-b7, starts, [target_z], bounds)


def search_barrier(
    system: RateSystem,
    start: StartState,
    domain: Domain,
    degree: int,
    progress=None,
    iterations: int | None = None,
    seed: int = 0,
    settings: SearchSettings | None = None,
) -> SearchResult:
    """Search a barrier certificate candidate for ``system`` from ``start`` (module docstring).

    Parameters
    ----------
    system : RateSystem
        The rates subsystem after the failure.
    start : StartState
        The state at the failure (rates in rad/s, FRD body axes; rotor speeds in rad/s).
    domain : Domain
        An invariant domain (the energy ellipsoid of :func:`analysis.certificate.system.invariant_domain`); used
        only where no momentum ball is invariant. The result carries the domain actually used.
    degree : int
        Degree of ``B`` (even).
    progress : callable, optional
        One-line progress messages.
    iterations : int, optional
        Cap of the SOS iterations (default ``settings.iterations``).
    seed : int
        Seed of every random draw.
    settings : SearchSettings, optional
        Counts, caps and margins of the search (default ``SearchSettings()``).

    Returns
    -------
    SearchResult
        The candidate barrier, multipliers and domain in ``y``, or why there is none.
    """
    cfg = settings or SearchSettings()
    if iterations is not None:
        cfg = dataclasses.replace(cfg, iterations=int(iterations))
    say = progress or (lambda msg: None)
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    times: dict = {}
    details = {
        "status": "",
        "eps": None,
        "iterations": 0,
        "degree": int(degree),
        "times": times,
        "solver": _solver_name(),
        "seed": int(seed),
        "settings": dataclasses.asdict(cfg),
    }
    t = time.perf_counter()
    wit = witness_search(system, start.x, rng, cfg.witness_count, cfg.witness_rounds, horizon=cfg.horizon, dt=cfg.dt)
    times["witness_s"] = time.perf_counter() - t
    details["witness"] = {"trajectories": wit.trajectories, "closest_scaled_distance": wit.distance, "at_s": wit.time}
    say(f"[search] witness search: closest scaled distance {wit.distance:.3g} at t = {wit.time:.2f} s")
    if wit.found:
        details["status"] = "recovery"
        return _done(
            False,
            f"a recovery exists: a sampled duty sequence enters the target ball (scaled distance "
            f"{wit.distance:.2f} at t = {wit.time:.1f} s)",
            details,
            t0,
        )
    t = time.perf_counter()
    setup, why = _domain_setup(system, start, domain, cfg, say)
    times["domain_s"] = time.perf_counter() - t
    if setup is None:
        details["status"] = "domain"
        return _done(False, why, details, t0)
    coords, gs, tubes, out_domain, z0, info = setup
    details["domain"] = info
    duties = (system.duty_min, system.duty_max)
    fields = [coords.field(u) for u in duties]
    target_z = coords.poly_to_z(target_polynomial(system))
    base4 = [coords.reduced(g) for g in gs]
    t = time.perf_counter()
    back = backward_samples(
        system, rng, float(coords.tops[system.working - 1]), cfg.backward_count, cfg.backward_horizon, cfg.dt
    )
    b0, tried, counts = _seed(coords, wit.states, back, base4, z0, degree, rng)
    times["seed_s"] = time.perf_counter() - t
    details["seed_lp"] = {
        "violations": {str(k): v for k, v in tried.items()},
        "forward": counts[0],
        "backward": counts[1],
    }
    if b0 is None:
        details["status"] = "no barrier"
        return _done(
            False,
            f"no barrier of degree {degree}: the forward samples from the start and the states that "
            f"reach the target backwards cannot be separated by a polynomial of degree {degree} (LP "
            f"violation {tried[degree]:.3g}); a recovery is likely but not proven",
            details,
            t0,
        )
    box4 = Polynomial.constant(4, 1.0) - Polynomial.variable(4, 3) * Polynomial.variable(4, 3)
    f4 = [[coords.reduced(p) for p in f[:4]] for f in fields]
    prog = BarrierProgram(
        f4, [*base4, box4], [coords.reduced(target_z)], z0[:4], degree, cfg.multiplier_degree, cfg.target_margin
    )
    details["gram_sizes"] = prog.sizes()
    t = time.perf_counter()
    best, history, why, stop = _improve(prog, b0, cfg, say)
    times["sos_s"] = time.perf_counter() - t
    details |= {"eps": best["eps"], "iterations": len(history) - 1, "eps_history": history, "stopped": stop}
    if why is not None or not best["eps"] > 0:
        details["status"] = "no barrier"
        why_stop = {
            "stall": "it stalled",
            "projection": f"at its rate over the last {cfg.stall} it would still be negative after {cfg.iterations}",
            "cap": "the iteration cap",
        }.get(stop, stop)
        reason = why or (
            f"the SOS decrease margin stopped at eps = {best['eps']:.2f} after {len(history) - 1} iterations "
            f"({why_stop}; eps > 0 needed)"
        )
        return _done(False, f"no barrier of degree {degree}: {reason}", details, t0)
    b4 = prog.barrier_basis.polynomial(best["B"])
    s4 = [prog.multiplier_basis.polynomial(s) for s in best["S"]]
    t = time.perf_counter()
    reach = coords.to_z(wit.states[:: max(1, len(wit.states) // 5000)] / system.scale)
    reach = reach[np.all(np.abs(reach[:, 3:4]) <= 1, axis=1)]
    for g in [*gs, *tubes]:
        reach = reach[g(reach) >= 0]
    b7, s7, linfo, why = _lift(
        coords,
        b4,
        s4,
        [*gs, *tubes, *box_polynomials(coords)],
        fields,
        target_z,
        z0,
        cfg,
        rng,
        reach,
        say,
        spread=cfg.tube_width if tubes else None,
    )
    times["lift_s"] = time.perf_counter() - t
    details["lift"] = linfo
    if why is not None:
        details["status"] = "lift failed"
        return _done(False, why, details, t0)
    barrier = coords.poly_to_y(b7)
    multipliers = tuple(coords.poly_to_y(s) for s in s7)
    details["status"] = "candidate"
    msg = (
        f"candidate of degree {degree}: SOS margin eps = {best['eps']:.3g} (stopped subsystem), sampled decrease "
        f"margins {linfo['decrease_margins_sampled'][0]:.3g} / {linfo['decrease_margins_sampled'][1]:.3g}, target "
        f"min {linfo['target_min_sampled']:.3g}, B(start) = {linfo['initial_value']:.3g}"
    )
    return _done(True, msg, details, t0, barrier, multipliers, out_domain)
