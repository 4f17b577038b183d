"""Numerical backward-reachable set of the relaxed hover: labelled evidence where no certificate is found.

Hamilton-Jacobi reachability (``hj_reachability``, a level-set PDE on a grid) on an over-approximating
3-D reduction of the rates subsystem of :mod:`analysis.certificate.system` (docs/certificate.md).

**The reduction.** Let ``L = I Omega + h e_z`` (body frame, kg m^2/s) be the angular momentum of the body
and its rotors, ``h = sum_i s_i J_i w_i``. Summing the body equation and ``s_i J_i w_dot_i`` of every rotor
(docs/model.md §M7) removes every reaction torque ``-s_i J_i w_dot_i``, so neither the duty nor ``w_dot``
appears::

    L_dot = sum_i r_i x (-k_i w_i^2 e_z) - sum_i s_i d_i w_i^2 e_z - diag(Gamma) Omega
            - Omega x (I Omega) + sigma Omega x h e_z,          Omega = I^-1 (L - h e_z)

(its z row is ``dH/dt = -sum s_i d_i w_i^2 - Gamma_z r + (I_xx - I_yy) p q + I_xz q r - I_yz p r
- I_xy (p^2 - q^2)``). The failed rotors run at duty 0 and their speeds do not depend on the body:
``J w_dot = -(c K_T^2 / R + b_f) w - a d w^2`` has a closed-form solution from their start speeds (brake,
coast and prop-loss alike), so they enter as known functions of time, exactly. The working rotor's speed
``w`` is treated as an **input** in ``[0, w_max]`` (``w_max`` = its free-running speed at ``duty_max``, or
its start speed if higher). Every solution of the plant gives, through ``L(t)``, a solution of this relaxed
system with the measurable input ``w(t)``, which stays in ``[0, w_max]``; it enters the target ball in
``(p, q, r, w)`` only if ``L`` enters the ball's projection. So the true backward-reachable set (BRS) lies in
the relaxed one, and a start outside the relaxed BRS cannot reach the target. (The rows ``p, q`` of the
plant, by contrast, see ``w_dot`` through ``I_xz``; ``L_x, L_y`` do not.) The grid coordinates are
``z = L / diag(I)`` (rad/s; equal to ``Omega`` for a diagonal inertia and resting rotors).

**The domain.** The invariant energy domain is out of reach of an explicit scheme: its gyroscopic speeds force a
tiny time step. The exact field is used on a domain ``D``: the grid box less two cells, cut to where every
``max_w |z_dot_i| <= theta a_i``; outside, it is slowed (a time rescaling) and the exit rule sets the value.
``exit="reentry"`` (default) keeps the over-approximation: a path that recovers after leaving ``D`` re-enters it,
for the last time, in its boundary band at a point from which the target is reachable inside ``D``; so the
exterior is marked reached (a running minimum in time) once the target's set meets the band. ``"reach"`` marks it
reached at once (cruder), ``"avoid"`` forbids leaving ``D``: an under-approximation (recoveries inside ``D``), to
confirm known recoveries. The over-approximating modes clip the Hamiltonian at 0 (the tube form: the system may
also wait, a further relaxation).

**Where the argument fails.** Grid error: the level-set scheme is not conservative (its dissipation can
shrink a set), hence two resolutions. The relaxation allows instantaneous speed changes: looser, not wrong.
It assumes the model (docs/model.md, e.g. no ``-s J r_dot`` in the motor law), failed motors at duty 0 (a
controller that drove the bells of lost propellers is not covered), and ``w <= w_max``. It is evidence, not a
proof.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time

import numpy as np

from relaxhover.errors import InputError
from relaxhover.plant import gyro_factor

from .system import RateSystem, StartState, rate_system, start_state

__all__ = [
    "REACH_EXTRA",
    "ReducedModel",
    "reduced_model",
    "ReachResult",
    "backward_reachable_set",
    "plot_reach",
]

REACH_EXTRA = "reach"  #: the optional dependency group that brings ``jax`` and ``hj_reachability``
_AXES = ("p", "q", "r")


def _require_hj():
    """Import jax and hj_reachability or raise a clear InputError."""
    try:
        import hj_reachability as hj
        import jax
        import jax.numpy as jnp
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise InputError(
            f"backward_reachable_set needs jax and hj_reachability: pip install 'relaxhover[{REACH_EXTRA}]' ({exc})"
        ) from exc
    return jax, jnp, hj


def _max_abs(xp, c0, c1, c2):
    """Per component, ``max over v in [0, 1]`` of ``|c0 + c1 v + c2 v^2|`` (endpoints and vertex)."""
    out = []
    for a, b, c in zip(c0, c1, c2, strict=True):
        vv = xp.clip(-b / xp.where(c == 0, 1.0, 2 * c), 0.0, 1.0)
        out.append(xp.maximum(xp.maximum(xp.abs(a), xp.abs(a + b + c)), xp.abs(a + b * vv + c * vv * vv)))
    return out


@dataclasses.dataclass(frozen=True, eq=False)
class ReducedModel:
    """The relaxed 3-D system in ``z = L / diag(I)`` (rad/s) with the working rotor's speed as input.

    Attributes
    ----------
    inertia : (3, 3) ndarray
        Body inertia tensor, kg m^2 (FRD). ``gamma``: damping (3,), N m s/rad. ``sigma``: gyro factor (-1 physical).
    spin, inertia_rotor, thrust, drag : (n,) ndarray
        Per rotor, in its failure mode: spin sense, spin-axis inertia (kg m^2), thrust and drag coefficients.
    position : (n, 3) ndarray
        Rotor positions, m (FRD). ``working``: the 0-based working rotor.
    w0 : (n,) ndarray
        Failed rotors' speeds at the failure, rad/s (0 for the working rotor).
    decay_linear, decay_quadratic : (n,) ndarray
        Failed rotors: ``w_dot = -alpha w - beta w^2`` (1/s and 1/rad).
    w_max : float
        Upper bound of the working rotor's speed, rad/s.
    omega_star, w_star : (3,) ndarray, float
        Target rates and rotor speed, rad/s.
    scale_rates, scale_w, radius : float
        Scaled units of the target distance (``|Omega*|``, ``w*``, rad/s) and the target radius in them.
    """

    inertia: np.ndarray
    gamma: np.ndarray
    sigma: float
    spin: np.ndarray
    inertia_rotor: np.ndarray
    thrust: np.ndarray
    drag: np.ndarray
    position: np.ndarray
    working: int
    w0: np.ndarray
    decay_linear: np.ndarray
    decay_quadratic: np.ndarray
    w_max: float
    omega_star: np.ndarray
    w_star: float
    scale_rates: float
    scale_w: float
    radius: float

    @property
    def diag(self) -> np.ndarray:
        """``diag(I)``, kg m^2: ``z = L / diag``."""
        return np.diag(self.inertia).copy()

    def failed_speeds(self, t, xp=np):
        """Speeds of all rotors at time ``t`` (s) after the failure, the working one set to 0, rad/s.

        Parameters
        ----------
        t : float or array
            Time since the failure, s.
        xp : module, default numpy
            ``numpy`` or ``jax.numpy``.

        Returns
        -------
        list of float or array
            One speed per rotor (motor order), rad/s: the closed-form spin-down from ``w0`` at duty 0.
        """
        out = []
        for i in range(len(self.w0)):
            a, b, w0 = self.decay_linear[i], self.decay_quadratic[i], self.w0[i]
            if i == self.working or w0 == 0.0:
                out.append(0.0 * t)
            elif a > 0.0:
                e = xp.exp(-a * t)
                out.append(a * w0 * e / (a + b * w0 * (1.0 - e)))
            else:
                out.append(w0 / (1.0 + b * w0 * t))
        return out

    def _omega0(self, z, t, xp):
        """``Omega`` at ``w = 0`` (rad/s), ``h_f`` (kg m^2/s) and the failed rotors' moment (N m) at time ``t``."""
        ws = self.failed_speeds(t, xp)
        rng = range(len(ws))
        hf = sum(self.spin[i] * self.inertia_rotor[i] * ws[i] for i in rng)
        mf = (
            sum(-self.position[i, 1] * self.thrust[i] * ws[i] ** 2 for i in rng),
            sum(self.position[i, 0] * self.thrust[i] * ws[i] ** 2 for i in rng),
            sum(-self.spin[i] * self.drag[i] * ws[i] ** 2 for i in rng),
        )
        lv = [z[..., k] * self.inertia[k, k] - (hf if k == 2 else 0.0) for k in range(3)]
        inv = np.linalg.inv(self.inertia)
        return [sum(inv[k, m] * lv[m] for m in range(3)) for k in range(3)], hf, mf

    def coefficients(self, z, t=0.0, xp=np):
        """``z_dot = c0 + c1 v + c2 v^2`` with ``v = w / w_max`` in ``[0, 1]``; exact (the field is quadratic in w).

        With ``Omega = Omega_0 - w b``, ``b = s_j J_j I^-1 e_z`` and ``I b = s_j J_j e_z``, the terms of
        ``L_dot`` (module docstring) sort by powers of ``w``.

        Parameters
        ----------
        z : (..., 3) array
            Reduced coordinates, rad/s.
        t : float
            Time since the failure, s (the failed rotors' spin-down).
        xp : module
            ``numpy`` or ``jax.numpy``.

        Returns
        -------
        c0, c1, c2 : tuple of 3 arrays each
            rad/s^2, per component.
        """
        ii, j, g, s, wm = self.inertia, self.working, self.gamma, self.sigma, self.w_max
        a = self.spin[j] * self.inertia_rotor[j]
        om0, hf, mf = self._omega0(z, t, xp)
        b = a * np.linalg.inv(ii)[:, 2]
        iom0 = [sum(ii[k, m] * om0[m] for m in range(3)) for k in range(3)]

        def cross(u, v):
            return (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])

        ez = (0.0, 0.0, 1.0)
        oxio, oxe, bxio, bxe = cross(om0, iom0), cross(om0, ez), cross(b, iom0), cross(b, ez)
        pos, k_w = self.position[j], self.thrust[j]
        m_w = (-pos[1] * k_w, pos[0] * k_w, -self.spin[j] * self.drag[j])
        c0 = tuple((mf[k] - g[k] * om0[k] - oxio[k] + s * hf * oxe[k]) / ii[k, k] for k in range(3))
        c1 = tuple((g[k] * b[k] + a * (1 + s) * oxe[k] + bxio[k] - s * hf * bxe[k]) * wm / ii[k, k] for k in range(3))
        c2 = tuple((m_w[k] - a * (1 + s) * bxe[k]) * wm * wm / ii[k, k] for k in range(3))
        return c0, c1, c2

    def field(self, z, w, t=0.0) -> np.ndarray:
        """``z_dot`` (rad/s^2) at ``z`` (..., 3) for the working rotor at ``w`` (rad/s), NumPy.

        Parameters
        ----------
        z : (..., 3) array_like
            Reduced coordinates ``L / diag(I)``, rad/s (FRD body axes).
        w : float or array_like
            Speed of the working rotor, rad/s (broadcast against ``z[..., 0]``).
        t : float, default 0
            Time since the failure, s (the failed rotors' spin-down).

        Returns
        -------
        (..., 3) ndarray
            ``z_dot``, rad/s^2.
        """
        z = np.asarray(z, dtype=float)
        v = np.asarray(w, dtype=float) / self.w_max
        c0, c1, c2 = self.coefficients(z, t)
        return np.stack([c0[k] + c1[k] * v + c2[k] * v * v for k in range(3)], axis=-1)

    def coords(self, x) -> np.ndarray:
        """Reduced coordinates ``z = (I Omega + h e_z) / diag(I)`` of states ``x`` (..., 3 + n), rad/s."""
        x = np.asarray(x, dtype=float)
        lvec = x[..., :3] @ self.inertia.T
        lvec[..., 2] += x[..., 3:] @ (self.spin * self.inertia_rotor)
        return lvec / self.diag

    def speed(self, z, t=0.0, xp=np):
        """``max over w in [0, w_max]`` of ``|z_dot_i|`` per component (rad/s^2), exact.

        Parameters
        ----------
        z : (..., 3) array
            Reduced coordinates, rad/s.
        t : float, default 0
            Time since the failure, s.
        xp : module, default numpy
            ``numpy`` or ``jax.numpy``.

        Returns
        -------
        list of 3 arrays
            The largest ``|z_dot_i|`` of each component, rad/s^2.
        """
        return _max_abs(xp, *self.coefficients(z, t, xp))

    def target_distance(self, z, t=0.0, xp=np):
        """Scaled distance of the target ball's projection minus its radius (< 0 inside), at time ``t``.

        The distance over ``(p, q, r, w)`` is minimised over ``w`` in ``[0, w_max]`` (the projection of the
        ball onto ``z``); the failed rotors' momentum at ``t`` enters ``Omega``.

        Parameters
        ----------
        z : (..., 3) array
            Reduced coordinates, rad/s.
        t : float, default 0
            Time since the failure, s.
        xp : module, default numpy
            ``numpy`` or ``jax.numpy``.

        Returns
        -------
        array
            Distance minus radius, in scaled target units (dimensionless), shaped like ``z[..., 0]``.
        """
        inv = np.linalg.inv(self.inertia)
        om0, _, _ = self._omega0(z, t, xp)
        a = self.spin[self.working] * self.inertia_rotor[self.working]
        e0 = [(om0[k] - self.omega_star[k]) / self.scale_rates for k in range(3)]
        e0.append(-self.w_star / self.scale_w + 0.0 * om0[0])
        e1 = [-a * inv[k, 2] / self.scale_rates for k in range(3)] + [1.0 / self.scale_w]
        n1 = sum(c * c for c in e1)
        w = xp.clip(-sum(u * c for u, c in zip(e0, e1, strict=True)) / n1, 0.0, self.w_max)
        return xp.sqrt(sum((u + w * c) ** 2 for u, c in zip(e0, e1, strict=True))) - self.radius


def reduced_model(system: RateSystem, start: StartState) -> ReducedModel:
    """Build the relaxed reduced model of ``system`` from the start state ``start`` (module docstring).

    Parameters
    ----------
    system : RateSystem
        The rates subsystem (vehicle, failed and working motors, failure mode, gyro sign, target).
    start : StartState
        The state at the failure: the failed rotors' start speeds (rad/s) and the working rotor's, which can
        raise ``w_max``.

    Returns
    -------
    ReducedModel
    """
    veh = system.vehicle
    n = veh.n_rotors
    j = system.working - 1
    r, m = veh.rotors, veh.motor
    mode = system.failure_mode
    x0 = np.asarray(start.x, dtype=float)
    spin = np.asarray(r.spin, dtype=float)
    jr = np.asarray(r.inertia, dtype=float).copy()
    k = np.asarray(r.thrust_coefficient, dtype=float).copy()
    d = np.asarray(r.drag_coefficient, dtype=float).copy()
    alpha, beta = np.zeros(n), np.zeros(n)
    for i in range(n):
        if i == j:
            continue
        if mode == "prop-loss":
            jr[i], k[i], d[i] = float(r.bell_inertia[i]), 0.0, 0.0
        c = 0.0 if mode == "coast" else 1.0
        alpha[i] = (c * m.torque_constant**2 / m.resistance + m.friction) / jr[i]
        beta[i] = d[i] / jr[i]
    kt, res, vb = m.torque_constant, m.resistance, m.battery_voltage
    qa, qb = res * d[j] / kt, kt + res * m.friction / kt
    w_free = (-qb + math.sqrt(qb * qb + 4 * qa * system.duty_max * vb)) / (2 * qa)
    return ReducedModel(
        inertia=np.asarray(veh.inertia, dtype=float),
        gamma=np.asarray(veh.rotational_damping, dtype=float),
        sigma=gyro_factor(system.gyro_sign),
        spin=spin,
        inertia_rotor=jr,
        thrust=k,
        drag=d,
        position=np.asarray(r.position, dtype=float),
        working=j,
        w0=np.where(np.arange(n) == j, 0.0, np.maximum(x0[3:], 0.0)),
        decay_linear=alpha,
        decay_quadratic=beta,
        w_max=max(w_free, float(x0[3 + j])),
        omega_star=np.asarray(system.omega_star, dtype=float),
        w_star=float(system.w_star),
        scale_rates=float(system.scale[0]),
        scale_w=float(system.scale[3 + j]),
        radius=float(system.target_radius),
    )


@dataclasses.dataclass(frozen=True, eq=False)
class ReachResult:
    """A backward-reachable set on a grid and what it says about the start.

    Attributes
    ----------
    meta : dict
        The case (``vehicle``, ``gyro_sign``, ``damping`` N m s/rad, ``failure_mode``, ``failed``, ``working``,
        ``start_origin``) and the method (``exit``, ``accuracy``, ``theta``, ``accel_limit`` rad/s^2, ``w_max``
        rad/s, ``box`` and ``spacing`` rad/s, ``exterior_reached``, ``model``).
    axes : tuple of 3 ndarray
        Grid coordinates of ``z = L / diag(I)``, rad/s.
    values, target, domain : (n_p, n_q, n_r) ndarray
        The value function at ``t = 0`` (scaled target units, ``<= 0`` in the BRS), the target's level function
        (``<= 0`` inside) and ``D`` (bool: where the exact field is used).
    start_state, start, target_center : ndarray
        The SI start state (rates, rotor speeds), its reduced coordinates and the target's, rad/s.
    value_at_start, horizon, wall_time : float
        Interpolated value at ``start`` (``> 0``: outside the BRS); s; s.
    verdict : str
        One labelled line.
    """

    meta: dict
    axes: tuple
    values: np.ndarray
    target: np.ndarray
    domain: np.ndarray
    start_state: np.ndarray
    start: np.ndarray
    target_center: np.ndarray
    value_at_start: float
    horizon: float
    wall_time: float
    verdict: str

    @property
    def outside(self) -> bool:
        """True when the start lies outside the computed BRS."""
        return self.value_at_start > 0.0

    @property
    def shape(self) -> tuple:
        """Grid points per axis."""
        return tuple(len(a) for a in self.axes)

    def to_npz(self, path) -> None:
        """Write the result to ``path`` (compressed NumPy archive; ``meta`` as JSON)."""
        data = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in ("meta", "axes")}
        data.update({f"axis_{c}": a for c, a in zip(_AXES, self.axes, strict=True)})
        data.update(meta=json.dumps(self.meta), values=self.values.astype(np.float32))
        np.savez_compressed(
            path, target=self.target.astype(np.float32), **{k: v for k, v in data.items() if k != "target"}
        )

    @classmethod
    def from_npz(cls, path) -> ReachResult:
        """Read a result written by :meth:`to_npz`."""
        with np.load(path, allow_pickle=False) as f:
            kw = {k: f[k] for k in f.files if not k.startswith("axis_") and k != "meta"}
            kw.update({k: float(kw[k]) for k in ("value_at_start", "horizon", "wall_time")}, verdict=str(kw["verdict"]))
            return cls(meta=json.loads(str(f["meta"])), axes=tuple(f[f"axis_{c}"] for c in _AXES), **kw)


def _best_speed(jnp, a, b):
    """``argmin`` and ``min`` over ``v in [0, 1]`` of ``a v + b v^2`` (endpoints and the clipped vertex)."""
    vv = jnp.clip(-a / jnp.where(b == 0, 1.0, 2 * b), 0.0, 1.0)
    cand = jnp.stack([0.0 * a, a + b, a * vv + b * vv * vv])
    return jnp.stack([0.0 * a, 1.0 + 0.0 * a, vv])[jnp.argmin(cand)], jnp.min(cand)


def _make_dynamics(hj, jnp, model: ReducedModel, limit: np.ndarray):
    """Build the hj_reachability dynamics: exact Hamiltonian (min over w in closed form), slowed outside ``D``."""

    class _Relaxed(hj.Dynamics):
        def __init__(self):
            super().__init__(
                "min", "min", hj.sets.Box(jnp.zeros(1), jnp.ones(1)), hj.sets.Box(jnp.zeros(1), jnp.zeros(1))
            )

        def _parts(self, z, t, grad=None):
            # coefficients, speeds, time rescaling (1 in D) and the grad-weighted linear and quadratic terms
            c = model.coefficients(z, t, jnp)
            sp = jnp.stack(_max_abs(jnp, *c))
            slow = jnp.minimum(1.0, jnp.min(jnp.asarray(limit) / jnp.maximum(sp, 1e-12)))
            if grad is None:
                return c, sp, slow, None
            return c, sp, slow, [sum(grad[k] * c[m][k] for k in range(3)) for m in range(3)]

        def __call__(self, state, control, disturbance, time):
            (c0, c1, c2), _, slow, _ = self._parts(state, time)
            v = control[0]
            return slow * jnp.stack([c0[k] + c1[k] * v + c2[k] * v * v for k in range(3)])

        def optimal_control_and_disturbance(self, state, time, grad_value):
            g = self._parts(state, time, grad_value)[3]
            return _best_speed(jnp, g[1], g[2])[0][None], jnp.zeros(1)

        def hamiltonian(self, state, time, value, grad_value):
            _, _, slow, g = self._parts(state, time, grad_value)
            return slow * (g[0] + _best_speed(jnp, g[1], g[2])[1])

        def partial_max_magnitudes(self, state, time, value, grad_value_box):
            _, sp, slow, _ = self._parts(state, time)
            return slow * sp

    return _Relaxed()


def _verdict(outside: bool, exit_mode: str, horizon: float, shape, v0: float, coarse: str) -> str:
    """One labelled line: what the sign of the value at the start means for this exit mode."""
    tail = f"(hj_reachability, {'x'.join(map(str, shape))} grid{coarse}, relaxed model, V = {v0:+.3g}; not a proof)"
    if exit_mode == "avoid":
        if outside:
            return f"no recovery that stays in the domain within {horizon:g} s (under-approximation) {tail}"
        return f"numerical evidence of a recovery inside the domain within {horizon:g} s {tail}"
    if outside:
        extra = " and cannot leave the domain" if exit_mode == "reach" else ""
        return (
            f"numerical evidence: the start lies outside the backward-reachable set of the target within "
            f"{horizon:g} s{extra} {tail}"
        )
    what = "or leaves the domain" if exit_mode == "reach" else "(or its exterior, once the target's set met it)"
    return f"no evidence: within {horizon:g} s the relaxed model reaches the target {what} {tail}"


def backward_reachable_set(
    vehicle="minnie",
    failed=(2, 3, 4),
    gyro_sign: str = "physical",
    damping=None,
    failure_mode: str = "brake",
    start=None,
    horizon: float = 2.0,
    grid=60,
    box=((-150.0, 150.0), (-80.0, 460.0), (-120.0, 80.0)),
    accel_limit=(8000.0, 4000.0, 3000.0),
    theta: float = 0.8,
    exit: str = "reentry",
    accuracy: str = "medium",
    system: RateSystem | None = None,
) -> ReachResult:
    """Compute the backward-reachable set of the relaxed hover's target ball and the value at the start.

    Parameters
    ----------
    vehicle : Vehicle or str
        Vehicle or bundled name (the arguments from ``vehicle`` to ``failure_mode`` are those of
        :func:`analysis.certificate.system.rate_system`, unused when ``system`` is given).
    failed : tuple of int
        1-based failed motors: all but one.
    gyro_sign : {"physical", "paper"}
        Sign of the gyroscopic moment of the rotors (docs/model.md §M4).
    damping : float or 3 floats, optional
        Gamma override about the FRD body axes, N m s/rad.
    failure_mode : {"brake", "coast", "prop-loss"}
        What the failed rotors do (docs/model.md §M11).
    start : StartState, dict or None
        The state at the failure: a :class:`StartState`, keyword arguments of
        :func:`analysis.certificate.system.start_state` (e.g. ``{"delay": 0.25}``, ``{"from_failed": (2, 4)}``),
        or None for hover.
    horizon : float
        s: the set of states that reach the target (or leave ``D``) within ``[0, horizon]``.
    grid : int or 3 ints
        Points per axis; an int is the count on the longest box edge, the others at the same spacing.
    box : 3 pairs
        The grid box in ``z = L / diag(I)``, rad/s (p-, q-, r-like axes).
    accel_limit : 3 floats
        ``a_i``, rad/s^2: ``D`` is where ``max_w |z_dot_i| <= theta a_i``; the explicit time step follows ``a_i``.
    theta : float
        Margin between ``D`` and the slowed region, in (0, 1].
    exit : {"reentry", "reach", "avoid"}
        What leaving ``D`` means. ``"reentry"`` (over-approximation): the exterior is reached once the BRS of
        the target meets the band of ``D`` along it (a path that leaves must re-enter there to recover).
        ``"reach"``: leaving counts as reaching (cruder). ``"avoid"``: as failing (an under-approximation).
    accuracy : {"low", "medium", "high", "very_high"}
        hj_reachability's scheme (first-order to WENO5).
    system : RateSystem, optional
        A prebuilt system (skips the relaxed-hover solve).

    Returns
    -------
    ReachResult

    Raises
    ------
    InputError
        jax or hj_reachability missing, or invalid arguments.
    """
    (jax, jnp, hj), t_wall = _require_hj(), time.perf_counter()
    if exit not in ("reentry", "reach", "avoid"):
        raise InputError(f"exit must be 'reentry', 'reach' or 'avoid', got {exit!r}")
    if not (math.isfinite(horizon) and horizon > 0):
        raise InputError(f"horizon must be a positive number of seconds, got {horizon!r}")
    sysm = system or rate_system(vehicle, failed, gyro_sign, damping, failure_mode)
    st = start if isinstance(start, StartState) else start_state(sysm, **(start or {}))
    model = reduced_model(sysm, st)
    lo, hi = (np.array([float(b[i]) for b in box]) for i in (0, 1))
    if np.any(hi <= lo):
        raise InputError(f"box: every upper bound must exceed the lower one, got {box!r}")
    h = float(np.max(hi - lo)) / (int(grid) - 1) if np.isscalar(grid) else None
    shape = tuple(int(round((b - a) / h)) + 1 for a, b in zip(lo, hi, strict=True)) if h else tuple(map(int, grid))
    if min(shape) < 8:
        raise InputError(f"grid: at least 8 points per axis, got {shape}")
    limit = theta * np.asarray(accel_limit, dtype=float)
    z0, zc = model.coords(st.x), model.coords(sysm.target_center)
    if np.any(z0 < lo) or np.any(z0 > hi):
        raise InputError(f"the start {np.round(z0, 2).tolist()} rad/s lies outside the box {box!r}")

    g = hj.Grid.from_lattice_parameters_and_boundary_conditions(hj.sets.Box(jnp.array(lo), jnp.array(hi)), shape)
    zs = g.states
    dz = np.array([float(s) for s in g.spacings])
    # D: the box less two cells, where the speeds are within theta * accel_limit at every sampled time
    l_speed = jnp.inf
    for t in np.unique(np.concatenate([np.linspace(0.0, min(horizon, 0.5), 101), np.linspace(0, horizon, 51)])):
        sp = model.speed(zs, float(t), jnp)
        l_speed = jnp.minimum(l_speed, jnp.min(jnp.stack([1.0 - sp[k] / limit[k] for k in range(3)]), axis=0))
    l_box = jnp.min(jnp.minimum(zs - (lo + 2 * dz), (hi - 2 * dz) - zs) / dz, axis=-1) * (dz.min() / model.scale_rates)
    l_exit = jnp.minimum(l_speed, l_box)
    dyn = _make_dynamics(hj, jnp, model, np.asarray(accel_limit, dtype=float))

    ext = l_exit <= 0
    near = [jnp.roll(ext, sh, axis=ax) for ax in range(3) for sh in (-2, -1, 1, 2)]
    band = jnp.any(jnp.stack(near), axis=0) & ~ext  # the band of D within two cells of the exterior

    def post(t, v):
        reached = jnp.minimum(v, model.target_distance(zs, t, jnp))
        if exit == "reach":
            return jnp.minimum(reached, l_exit)
        if exit == "avoid":
            return jnp.maximum(reached, -l_exit)
        # reentry: the exterior is reached once the BRS of the target meets the band (its running minimum)
        plateau = jnp.minimum(jnp.min(jnp.where(ext, v, jnp.inf)), jnp.min(jnp.where(band, v, jnp.inf)))
        return jnp.where(ext, plateau, reached)

    settings = hj.SolverSettings.with_accuracy(
        accuracy,
        value_postprocessor=post,
        hamiltonian_postprocessor=hj.solver.identity if exit == "avoid" else hj.solver.backwards_reachable_tube,
        artificial_dissipation_scheme=hj.artificial_dissipation.local_local_lax_friedrichs,
    )
    v_end = post(horizon, jnp.where(ext & (exit == "reentry"), 1.0, model.target_distance(zs, horizon, jnp) + 1.0))
    values = np.asarray(jax.device_get(hj.step(settings, dyn, g, float(horizon), v_end, 0.0, progress_bar=False)))
    v0 = float(g.interpolate(jnp.asarray(values), jnp.asarray(z0)))
    values = values.astype(np.float64)
    target = np.asarray(model.target_distance(zs, 0.0, jnp), dtype=np.float64)
    exterior_reached = bool(np.any(np.asarray(ext)) and float(np.max(values[np.asarray(ext)])) <= 0.0)
    axes = tuple(np.asarray(a, dtype=np.float64) for a in g.coordinate_vectors)
    wall, veh, rad = time.perf_counter() - t_wall, sysm.vehicle, model.radius * model.scale_rates
    coarse = f" (coarser than the target: {dz.max():.3g} > {rad:.3g} rad/s)" if dz.max() > rad else ""
    meta = dict(
        vehicle=veh.name,
        gyro_sign=sysm.gyro_sign,
        damping=[float(x) for x in veh.rotational_damping],
        failure_mode=sysm.failure_mode,
        failed=list(sysm.failed),
        working=sysm.working,
        start_origin=st.origin,
        exit=exit,
        accuracy=accuracy,
        theta=theta,
        accel_limit=[float(a) for a in accel_limit],
        w_max=model.w_max,
        box=[[float(a), float(b)] for a, b in zip(lo, hi, strict=True)],
        spacing=[float(x) for x in dz],
        exterior_reached=exterior_reached,
        model="z = (I Omega + h e_z) / diag(I); working rotor speed an input in [0, w_max]; failed rotors in closed "
        "form (duty 0); target = projection of the 0.2 ball in (p, q, r, w) onto z",
    )
    return ReachResult(
        meta=meta,
        axes=axes,
        values=values,
        target=target,
        domain=np.asarray(l_exit > 0),
        start_state=np.asarray(st.x, dtype=float),
        start=z0,
        target_center=zc,
        value_at_start=v0,
        horizon=float(horizon),
        wall_time=wall,
        verdict=_verdict(v0 > 0.0, exit, horizon, shape, v0, coarse),
    )


def plot_reach(result: ReachResult, ax=None, plane: str = "qr", through: str = "start"):
    """Plot a slice of the BRS (filled), the target (solid line) and the domain ``D`` (dashed).

    Parameters
    ----------
    result : ReachResult
        The backward-reachable set to plot.
    ax : matplotlib Axes, optional
        Where to draw (default the current axes).
    plane : {"pq", "pr", "qr"}
        The two axes of ``z`` (rad/s) shown; the third is fixed at the point named by ``through``.
    through : {"start", "target"}
        The slice passes through the start's or the target centre's reduced coordinates.

    Returns
    -------
    matplotlib Axes
        ``ax``.
    """
    import matplotlib.pyplot as plt

    if ax is None:
        ax = plt.gca()
    if len(plane) != 2 or any(c not in _AXES for c in plane) or plane[0] == plane[1]:
        raise InputError(f"plane must name two of p, q, r, got {plane!r}")
    if through not in ("start", "target"):
        raise InputError(f"through must be 'start' or 'target', got {through!r}")
    i, j = _AXES.index(plane[0]), _AXES.index(plane[1])
    k = 3 - i - j
    point = result.start if through == "start" else result.target_center
    idx = int(np.argmin(np.abs(result.axes[k] - point[k])))

    def cut(a):
        s = [slice(None)] * 3
        s[k] = idx
        return np.asarray(a, dtype=float)[tuple(s)].transpose((0, 1) if i < j else (1, 0))

    xx, yy = np.meshgrid(result.axes[i], result.axes[j], indexing="ij")
    ax.contourf(xx, yy, cut(result.values), levels=[-1e9, 0.0], colors=["tab:blue"], alpha=0.35)
    for arr, lev, style in ((result.values, 0.0, "b-"), (result.target, 0.0, "r-"), (result.domain, 0.5, "k--")):
        a = cut(arr)
        if a.min() < lev < a.max():
            ax.contour(xx, yy, a, levels=[lev], colors=[style[0]], linestyles=style[1:], linewidths=1.0)
    ax.plot(result.start[i], result.start[j], "kx", ms=8, label="start")
    ax.plot(result.target_center[i], result.target_center[j], "r+", ms=10, label="target centre")
    ax.set_xlabel(f"{plane[0]}_L = L_{'xyz'[i]} / I_{'xyz'[i] * 2} [rad/s]")
    ax.set_ylabel(f"{plane[1]}_L = L_{'xyz'[j]} / I_{'xyz'[j] * 2} [rad/s]")
    ax.set_title(f"BRS slice at {_AXES[k]}_L = {result.axes[k][idx]:.1f} rad/s ({through}), {result.horizon:g} s")
    ax.legend(loc="best", fontsize="small")
    return ax
