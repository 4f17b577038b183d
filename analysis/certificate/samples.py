"""Sampled trajectories of the rates subsystem: the witness search, backward samples and steady spins.

Everything is seeded (``numpy.random.Generator``) and capped by counts, never by time, so a run gives the same
numbers on any machine load.

* :class:`QuadraticField` evaluates the product's polynomials (:class:`analysis.certificate.system.RateSystem`,
  degree 2) fast for many states at once; :func:`rk4` integrates them with piecewise-constant duties.
* :func:`witness_search` looks for a duty signal that brings the rates into the target ball: random piecewise
  constant duty sequences, then rounds that keep the prefix of the best ones and redraw the rest. A hit,
  confirmed with half the step, is a recovery: the opposite of a certificate.
* :func:`backward_samples` integrates backwards in time from the target ball and from the stable steady spins
  (:func:`steady_spins`), with the failed rotors at rest: states from which some duty reaches the target.
* :func:`separator` fits a polynomial that is ``<= -1`` on forward and ``>= 1`` on backward samples (an LP): the
  seed of the barrier search.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .polynomial import Polynomial
from .system import RateSystem

__all__ = [
    "QuadraticField",
    "rk4",
    "duty_schedules",
    "Witness",
    "witness_search",
    "steady_spins",
    "backward_samples",
    "separator",
    "polynomial_values",
]


class QuadraticField:
    """``x_dot = scale * (F(x / scale) + u G(x / scale))`` for polynomials of degree <= 2, vectorised (SI).

    Parameters
    ----------
    system : RateSystem
        The rates subsystem (its drift and input polynomials must have degree <= 2).
    """

    def __init__(self, system: RateSystem):
        n = system.n
        self.n, self.scale = n, np.asarray(system.scale, dtype=float)
        pairs = [(a, b) for a in range(n) for b in range(a, n)]
        self._pairs = np.array(pairs)
        self._cf = np.zeros((1 + n + len(pairs), n))
        self._cg = np.zeros_like(self._cf)
        col = {(): 0} | {(a,): 1 + a for a in range(n)} | {p: 1 + n + k for k, p in enumerate(pairs)}
        for target, polys in ((self._cf, system.drift), (self._cg, system.input)):
            for i, p in enumerate(polys):
                if p.degree > 2:
                    raise ValueError("the rates subsystem is not quadratic")
                for e, c in p.terms.items():
                    key = tuple(k for k in range(n) for _ in range(e[k]))
                    target[col[key], i] += c

    def __call__(self, x, u) -> np.ndarray:
        """Rates of states ``x`` ``(N, n)`` (SI) at duties ``u`` (scalar or ``(N,)``): ``(N, n)``, SI.

        Parameters
        ----------
        x : (N, n) ndarray
            States: ``p, q, r`` (rad/s, FRD body axes) and the rotor speeds (rad/s).
        u : float or (N,) array_like
            Duty of the working rotor (dimensionless).

        Returns
        -------
        (N, n) ndarray
            ``x_dot``: rad/s^2 for the rates and the rotor speeds.
        """
        y = x / self.scale
        feats = np.concatenate([np.ones((y.shape[0], 1)), y, y[:, self._pairs[:, 0]] * y[:, self._pairs[:, 1]]], 1)
        u = np.asarray(u, dtype=float).reshape(-1, 1)
        return (feats @ self._cf + u * (feats @ self._cg)) * self.scale


def rk4(field, x0, duties, dt: float, record_every: int = 10, sign: float = 1.0) -> np.ndarray:
    """Integrate ``x_dot = sign * field(x, u)`` with RK4 and piecewise-constant duties.

    Parameters
    ----------
    field : callable
        ``field(x (N, n), u (N,)) -> (N, n)``, SI.
    x0 : (N, n) array
        Start states, SI (``N`` trajectories).
    duties : (steps, N) array
        Duty of each step and trajectory (dimensionless), held over the step.
    dt : float
        Step, s.
    record_every : int
        Record the state every this many steps (the first record is ``x0``).
    sign : float
        ``-1`` integrates backwards in time.

    Returns
    -------
    (steps // record_every + 1, N, n) ndarray
        The recorded states, SI.
    """
    x = np.array(x0, dtype=float)
    out = [x.copy()]
    for k in range(duties.shape[0]):
        u = duties[k]
        k1 = field(x, u)
        k2 = field(x + 0.5 * dt * sign * k1, u)
        k3 = field(x + 0.5 * dt * sign * k2, u)
        k4 = field(x + dt * sign * k3, u)
        x = x + (dt * sign / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        if (k + 1) % record_every == 0:
            out.append(x.copy())
    return np.array(out)


def duty_schedules(rng, count: int, steps: int, lo: float, hi: float, center: float, hold=(5, 200)) -> np.ndarray:
    """Random piecewise-constant duties ``(steps, count)`` in ``[lo, hi]``.

    Each sequence has one style: bang-bang, uniform levels, a mix of the ends and a level, or levels around
    ``center`` (the relaxed hover's duty); hold lengths are uniform in ``hold`` steps.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of every random draw.
    count : int
        Number of sequences.
    steps : int
        Time steps per sequence.
    lo, hi : float
        Duty range (dimensionless).
    center : float
        Duty the fourth style scatters around (standard deviation ``0.3 (hi - lo)``, clipped to the range).
    hold : (int, int), default (5, 200)
        Hold lengths in steps, drawn uniformly from ``[hold[0], hold[1])``.

    Returns
    -------
    (steps, count) ndarray
        The duties, one column per sequence.
    """
    out = np.empty((steps, count))
    for j in range(count):
        style, t = int(rng.integers(0, 4)), 0
        while t < steps:
            n = int(rng.integers(*hold))
            if style == 0:
                v = lo if rng.integers(0, 2) == 0 else hi
            elif style == 1:
                v = rng.uniform(lo, hi)
            elif style == 2:
                v = [lo, hi, rng.uniform(lo, hi)][int(rng.integers(0, 3))]
            else:
                v = float(np.clip(rng.normal(center, 0.3 * (hi - lo)), lo, hi))
            out[t : t + n, j] = v
            t += n
    return out


@dataclasses.dataclass(frozen=True)
class Witness:
    """Result of :func:`witness_search`.

    Attributes
    ----------
    found : bool
        A sampled duty sequence entered the target ball (confirmed with half the step).
    distance : float
        Smallest scaled distance to the target centre over all samples (target states, ``y`` units).
    time : float
        When the closest sample got closest, s.
    trajectories : int
        Sequences simulated.
    states : ndarray
        Recorded forward states ``(N, n)``, SI (for the seed of the search).
    """

    found: bool
    distance: float
    time: float
    trajectories: int
    states: np.ndarray


def _distance(system: RateSystem, x) -> np.ndarray:
    idx = list(system.target_states)
    d = (x[..., idx] - system.target_center[idx]) / system.scale[idx]
    return np.linalg.norm(d, axis=-1)


def witness_search(
    system: RateSystem,
    x0,
    rng,
    count: int = 400,
    rounds: int = 8,
    elite: int = 20,
    horizon: float = 8.0,
    dt: float = 1e-3,
    record_every: int = 10,
) -> Witness:
    """Search a duty sequence from ``x0`` into the target ball (module docstring).

    Round 0 draws ``count`` sequences (:func:`duty_schedules`); each further round takes the ``elite`` closest,
    keeps each one's prefix up to a random time before its closest approach and redraws the rest (``count``
    children in all); it stops early once the closest sequence so far, re-simulated with ``dt / 2``, enters the
    target. The closest sequence of all rounds is re-simulated with ``dt / 2``: it is a witness if it
    still enters.

    Parameters
    ----------
    system : RateSystem
        The rates subsystem, its duty range and its target ball.
    x0 : (n,) array_like
        Start state, SI: ``p, q, r`` (rad/s, FRD body axes) and the rotor speeds (rad/s).
    rng : numpy.random.Generator
        Source of every random draw.
    count : int, default 400
        Duty sequences per round.
    rounds : int, default 8
        Refinement rounds after round 0.
    elite : int, default 20
        Closest sequences of a round that parent the next one.
    horizon : float, default 8.0
        Simulated time per sequence, s.
    dt : float, default 1e-3
        RK4 step, s.
    record_every : int, default 10
        Steps between recorded states (the distance to the target is taken there).

    Returns
    -------
    Witness
    """
    field = QuadraticField(system)
    steps = int(round(horizon / dt))
    lo, hi, uc = system.duty_min, system.duty_max, system.u_star
    duties = duty_schedules(rng, count, steps, lo, hi, uc)
    x = rk4(field, np.tile(np.asarray(x0, dtype=float), (count, 1)), duties, dt, record_every)
    dist = _distance(system, x)
    kept = [x[::5].reshape(-1, system.n)]
    closest = np.nanmin(dist, axis=0)
    k = int(np.nanargmin(closest))
    best_duty, best_dist = duties[:, k].copy(), float(closest[k])

    def confirm(duty):
        # the closest sequence again with half the step: (entered, closest scaled distance, its time in s)
        fine = rk4(
            field, np.asarray(x0, dtype=float)[None], np.repeat(duty[:, None], 2, axis=0), dt / 2, 2 * record_every
        )
        fd = _distance(system, fine)[:, 0]
        return (
            bool(np.nanmin(fd) <= system.target_radius),
            float(np.nanmin(fd)),
            float(np.nanargmin(fd) * record_every * dt),
        )

    def witness(answer, rounds_run):
        states = np.concatenate(kept)
        states = states[np.all(np.isfinite(states), axis=1)]
        return Witness(answer[0], answer[1], answer[2], count * (rounds_run + 1), states)

    answer = None  # confirm(best_duty), computed at most once per best sequence
    for done in range(rounds):
        if best_dist <= system.target_radius:
            answer = answer or confirm(best_duty)
            if answer[0]:  # a confirmed recovery: the remaining rounds cannot change the answer
                return witness(answer, done)
        best = np.argsort(np.nanmin(dist, axis=0))[:elite]
        parents = best[rng.integers(0, len(best), count)]
        reach = np.nanargmin(dist[:, parents], axis=0)
        cuts = (rng.uniform(0, 1, count) * reach).astype(int)
        children = duty_schedules(rng, count, steps, lo, hi, uc)
        for c in range(count):
            children[: cuts[c] * record_every, c] = duties[: cuts[c] * record_every, parents[c]]
        duties = children
        x = rk4(field, np.tile(np.asarray(x0, dtype=float), (count, 1)), duties, dt, record_every)
        dist = _distance(system, x)
        kept.append(x[::5].reshape(-1, system.n))
        closest = np.nanmin(dist, axis=0)
        k = int(np.nanargmin(closest))
        if closest[k] < best_dist:
            best_duty, best_dist, answer = duties[:, k].copy(), float(closest[k]), None
    return witness(answer or confirm(best_duty), rounds)


def _reduced_equations(system: RateSystem):
    """Rates and working-rotor rows with the failed rotors at rest, and their gradients (in y)."""
    rows = [0, 1, 2, 2 + system.working]
    keep = rows
    f = [system.drift[i] for i in rows]
    g = [system.input[i] for i in rows]
    grad_f = [[p.diff(k) for k in keep] for p in f]
    grad_g = [[p.diff(k) for k in keep] for p in g]
    return keep, f, g, grad_f, grad_g


def steady_spins(system: RateSystem, points: int = 200) -> np.ndarray:
    """Steady spins with the failed rotors at rest, continued in the duty from the relaxed hover (Newton).

    Parameters
    ----------
    system : RateSystem
        The rates subsystem (its relaxed hover starts both branches).
    points : int, default 200
        Duties per branch, evenly spaced from ``u_star`` to ``duty_min`` and to ``duty_max``.

    Returns
    -------
    (m, 6) ndarray
        Rows ``(u, p, q, r, w_working, max Re eig)`` (SI; the last column < 0 for a stable spin), down to
        ``duty_min`` and up to ``duty_max`` until Newton fails.
    """
    keep, f, g, gf, gg = _reduced_equations(system)
    n = system.n
    y_star = np.zeros(n)
    y_star[keep] = system.target_center[keep] / system.scale[keep]
    out = []
    for end in (system.duty_min, system.duty_max):
        y = y_star.copy()
        for u in np.linspace(system.u_star, end, points):
            for _ in range(30):
                res = np.array([fi(y) + u * gi(y) for fi, gi in zip(f, g, strict=True)])
                jac = np.array(
                    [[a(y) + u * b(y) for a, b in zip(ra, rb, strict=True)] for ra, rb in zip(gf, gg, strict=True)]
                )
                step = np.linalg.solve(jac, -res)
                y[keep] += step
                if np.max(np.abs(step)) < 1e-12:
                    break
            if not np.all(np.isfinite(y)) or np.max(np.abs(res)) > 1e-8:
                break
            eig = float(np.max(np.linalg.eigvals(jac).real))
            out.append([u, *(y[keep] * system.scale[keep]), eig])
    return np.array(out).reshape(-1, 6)


def backward_samples(system: RateSystem, rng, top: float, count: int = 3000, horizon: float = 2.0, dt: float = 1e-3):
    """States (SI, failed rotors at rest) from which a recorded duty sequence reaches the target or a stable spin.

    Half the starts are stable steady spins (:func:`steady_spins`), half uniform in the target ball; each is
    integrated backwards for ``horizon`` s with random duties, the working rotor kept in ``[0, top]`` (duty_min
    near 0, duty_max near the top). A trajectory is dropped once it leaves that range or ``|Omega|`` exceeds
    ``5 |Omega*|``.

    Parameters
    ----------
    system : RateSystem
        The rates subsystem, its duty range and its target ball.
    rng : numpy.random.Generator
        Source of every random draw.
    top : float
        Top of the working rotor's speed range, rad/s.
    count : int, default 3000
        Backward trajectories.
    horizon : float, default 2.0
        Backward time per trajectory, s.
    dt : float, default 1e-3
        RK4 step, s.

    Returns
    -------
    (m, n) ndarray
        States every 20 steps of the trajectories still alive, and the stable steady spins; SI (rates in rad/s,
        FRD body axes; rotor speeds in rad/s).
    """
    field = QuadraticField(system)
    n, j = system.n, 2 + system.working
    fam = steady_spins(system)
    stable = fam[fam[:, 5] < 0]
    x0 = np.zeros((count, n))
    half = count // 2 if len(stable) else 0
    if half:
        pick = stable[rng.integers(0, len(stable), half)]
        x0[:half, [0, 1, 2, j]] = pick[:, 1:5]
    dirs = rng.normal(size=(count - half, 4))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    idx = list(system.target_states)
    rad = system.target_radius * rng.uniform(0, 1, (count - half, 1)) ** 0.25
    x0[half:, idx] = system.target_center[idx] + dirs * rad * system.scale[idx]
    steps = int(round(horizon / dt))
    duties = duty_schedules(rng, count, steps, system.duty_min, system.duty_max, system.u_star, hold=(5, 300))
    x, alive, out = x0.copy(), np.ones(count, bool), []
    om_max = 5 * float(np.linalg.norm(system.omega_star))
    lo, hi = system.duty_min, system.duty_max
    for k in range(steps):
        u = duties[k].copy()
        u[x[:, j] < 0.05 * top] = lo
        u[x[:, j] > 0.99 * top] = hi
        x = rk4(field, x, u[None], dt, 1, sign=-1.0)[-1]
        alive &= (x[:, j] >= 0) & (x[:, j] <= top) & (np.linalg.norm(x[:, :3], axis=1) < om_max)
        x[~alive] = np.nan
        if k % 20 == 0:
            out.append(x.copy())
    pts = np.concatenate([*out, _embed(stable, system)])
    return pts[np.all(np.isfinite(pts), axis=1)]


def _embed(stable, system: RateSystem) -> np.ndarray:
    x = np.zeros((len(stable), system.n))
    x[:, [0, 1, 2, 2 + system.working]] = stable[:, 1:5]
    return x


def separator(forward, backward, basis, rng, limit: int = 15000):
    """LP seed: coefficients ``c`` over ``basis`` with ``p <= -1`` on ``forward``, ``>= 1`` on ``backward`` points.

    Minimises the largest violation ``t`` (plus ``1e-4 |c|_1``); at most ``limit`` points of each set (drawn
    with ``rng``). Returns ``(c, t)``; ``t = 0`` means the sets are separated.

    Parameters
    ----------
    forward : (N, k) ndarray
        Points where ``p <= -1`` is wanted.
    backward : (M, k) ndarray
        Points where ``p >= 1`` is wanted.
    basis : analysis.certificate.sosprog.Basis
        Monomial basis of ``p`` in ``k`` variables.
    rng : numpy.random.Generator
        Draws the subsets of at most ``limit`` points.
    limit : int, default 15000
        Largest number of points used from each set.

    Returns
    -------
    c : (len(basis),) ndarray
        Coefficients of ``p`` over ``basis`` (zeros if the LP fails).
    t : float
        The largest violation (``inf`` if the LP fails).
    """
    from scipy.optimize import linprog

    def pick(pts):
        return pts if len(pts) <= limit else pts[np.sort(rng.choice(len(pts), limit, replace=False))]

    af, ab = basis.evaluate(pick(forward)), basis.evaluate(pick(backward))
    m = len(basis)
    a_ub = np.vstack([np.hstack([af, -af, -np.ones((len(af), 1))]), np.hstack([-ab, ab, -np.ones((len(ab), 1))])])
    cost = np.concatenate([1e-4 * np.ones(2 * m), [1.0]])
    res = linprog(cost, A_ub=a_ub, b_ub=-np.ones(len(a_ub)), bounds=[(0, 1e6)] * (2 * m) + [(0, None)], method="highs")
    if res.x is None:
        return np.zeros(m), float("inf")
    return res.x[:m] - res.x[m : 2 * m], float(res.x[-1])


def polynomial_values(p: Polynomial, points, chunk: int = 4000) -> np.ndarray:
    """Evaluate ``p`` at many points in chunks (memory-bounded).

    Parameters
    ----------
    p : Polynomial
        The polynomial in ``n`` variables.
    points : (N, n) array_like
        Evaluation points.
    chunk : int, default 4000
        Points per evaluation.

    Returns
    -------
    (N,) ndarray
        The values.
    """
    pts = np.atleast_2d(points)
    return np.concatenate([p(pts[k : k + chunk]) for k in range(0, len(pts), chunk)]) if len(pts) else np.zeros(0)
