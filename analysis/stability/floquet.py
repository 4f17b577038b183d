"""Floquet multipliers of the relaxed hover of the passive closed loop, by AD through the compiled step.

After a double or triple failure the closed loop settles into a relaxed hover: constant in the body
frame, periodic in NED (spin about the vertical, period ``T = 2 pi/|Omega|``). On the sampled closed loop
``z_k+1 = F(z_k)`` of :class:`analysis.stability.closed_loop_model.ClosedLoopModel`:

1. The steady motion is, if possible, moved exactly onto the periodic orbit (:func:`refine_orbit`).
2. The rotation about the vertical is a symmetry of the loop (:meth:`ClosedLoopModel.group
   <analysis.stability.closed_loop_model.ClosedLoopModel.group>`), so the monodromy of one revolution of
   ``N = round(T/Ts)`` steps is ``Phi = G(-Theta) J_N-1 ... J_0`` with ``Theta`` the measured yaw advance
   and ``G`` the linear action of the rotation (:func:`monodromy`): start and end perturbations are
   compared in the co-rotating frame. Moduli are normalised to exactly one revolution.
3. Five multipliers are neutral by symmetry and removed (quotient by their subspace): translation of the
   whole loop (3; the horizontal pair appears as ``e^-+j Theta``), the yaw phase and the yaw reference.
4. Modes living on the controller's states of the *failed* motors (motor model, u0 path, last increment of
   a dead motor, which the passive controller still commands; they act on the plant only through the
   allocation box) are reported separately (``bound_multipliers``), not in the verdict.
5. Stable if the spectral radius of the remaining multipliers is < 1 (:func:`floquet`);
   :func:`confirm_by_simulation` perturbs the orbit along the dominant mode and measures that mode's
   growth in the true simulation.

Caveats: without a refined orbit the settled motion is only approximately periodic (``residual`` =
max scaled ``|G(-Theta) z_N - z_0|``); the Jacobian is that of the active pieces of the piecewise smooth
loop (:meth:`ClosedLoopModel.clean_jacobian <analysis.stability.closed_loop_model.ClosedLoopModel.clean_jacobian>`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from analysis.stability.closed_loop_model import ClosedLoopModel, yaw_rotation
from relaxhover.errors import SolverError
from relaxhover.io import load_npz, save_npz

__all__ = ["FloquetResult", "monodromy", "refine_orbit", "floquet", "confirm_by_simulation"]


def _failed_motor_states(model: ClosedLoopModel) -> list[int]:
    """Return the indices of the controller states of the failed motors (motor model, u0 path, previous increment)."""
    return [
        model.names.index(f"{blk}.{m}")
        for m in model.failed
        for blk in ("x_ref", "u0_delay", "u0_y", "u0_yd", "du_prev")
    ]


def _neutral_basis(model: ClosedLoopModel, z, s):
    e_psi = np.eye(model.nz)[model.psi_index]
    q, _ = np.linalg.qr(np.array([v / s for v in (*model.translations, model.generator(z), e_psi)]).T)
    return q


@dataclass(frozen=True, eq=False)
class FloquetResult:
    """Floquet analysis of the relaxed hover of the passive closed loop (module docstring).

    Attributes
    ----------
    failed, gyro_sign, damping : tuple of int, str, float
        Failure set (1-based), gyroscopic sign, Gamma (N m s/rad).
    parameter : dict
        The swept/changed parameter (empty for the nominal design).
    theta : float
        Yaw advance per controller step, rad (about NED down).
    spin_rate : float
        |Omega_b| on the orbit, rad/s.
    steps_per_revolution : float
        2 pi / |theta|.
    multipliers : ndarray
        Non-neutral Floquet multipliers per revolution, sorted by decreasing modulus.
    neutral : ndarray
        The five symmetry multipliers per revolution (modulus 1 up to round-off).
    spectral_radius : float
        max |multiplier| (non-neutral), per revolution.
    stable : bool (``spectral_radius < 1``)
    dominant : list of dict
        Leading modes: multiplier, modulus, frequency (rad/s, from the per-step angle), largest states.
    z : ndarray
        Closed-loop state on the orbit (controller then plant), ``names`` its state names.
    residual : float
        Periodicity of the analysed revolution, max scaled ``|G(-Theta) z_N - z_0|``; ``method``: orbit used.
    limit_cycle_ptp : float
        > 0: the settled motion keeps oscillating (spin-rate peak-to-peak over 1 s, rad/s, not decaying over
        4 s): the relaxed hover does not attract, ``stable`` is False whatever the multipliers.
    bound_multipliers : ndarray
        Multipliers of the "dead-motor" modes (> 90 % of their scaled norm on failed-motor controller states).
    """

    failed: tuple
    gyro_sign: str
    damping: float
    parameter: dict
    theta: float
    spin_rate: float
    steps_per_revolution: float
    multipliers: np.ndarray
    neutral: np.ndarray
    spectral_radius: float
    stable: bool
    dominant: list
    z: np.ndarray
    names: list
    residual: float
    method: str = ""
    limit_cycle_ptp: float = 0.0
    bound_multipliers: np.ndarray = field(default=None)
    modes: np.ndarray = field(repr=False, default=None)
    left_modes: np.ndarray = field(repr=False, default=None)
    scale: np.ndarray = field(repr=False, default=None)
    confirmation: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """Return the scalar results as a JSON-ready dict (``relaxhover stability --json``)."""

        def cplx(v):
            return [[float(np.real(x)), float(np.imag(x))] for x in np.atleast_1d(v)]

        return {
            "failed": list(self.failed),
            "gyro_sign": self.gyro_sign,
            "damping": self.damping,
            "parameter": self.parameter,
            "theta_per_step": self.theta,
            "spin_rate": self.spin_rate,
            "steps_per_revolution": self.steps_per_revolution,
            "spectral_radius": self.spectral_radius,
            "stable": self.stable,
            "multipliers": cplx(self.multipliers[:12]),
            "neutral": cplx(self.neutral),
            "dominant": self.dominant,
            "periodicity_residual": self.residual,
            "method": self.method,
            "limit_cycle_ptp": self.limit_cycle_ptp,
            "bound_multipliers": cplx(self.bound_multipliers if self.bound_multipliers is not None else []),
            "confirmation": self.confirmation,
        }

    def to_npz(self, path) -> None:
        """Write the result to ``path`` (``.npz`` + ``.meta.json``)."""
        arrays = {
            "multipliers": self.multipliers,
            "neutral": self.neutral,
            "z": self.z,
            "bound_multipliers": np.asarray(self.bound_multipliers, dtype=complex),
        }
        save_npz(path, arrays, {**self.to_dict(), "names": self.names})

    @classmethod
    def from_npz(cls, path) -> FloquetResult:
        """Read a result written by :meth:`to_npz`."""
        arr, m = load_npz(path)
        keys = (
            "gyro_sign",
            "damping",
            "parameter",
            "spin_rate",
            "steps_per_revolution",
            "spectral_radius",
            "stable",
            "dominant",
            "names",
            "method",
            "confirmation",
            "limit_cycle_ptp",
        )
        arrs = {k: arr[k] for k in ("multipliers", "neutral", "z", "bound_multipliers")}
        return cls(
            failed=tuple(m["failed"]),
            theta=m["theta_per_step"],
            residual=m["periodicity_residual"],
            **{k: m[k] for k in keys},
            **arrs,
        )


def monodromy(model: ClosedLoopModel, z0, n_steps: int) -> tuple[np.ndarray, np.ndarray, float]:
    """Product of the AD step Jacobians along ``n_steps`` steps of the closed loop from ``z0``.

    Returns ``(Phi, zs, Theta)``: ``Phi = G(-Theta) dF^n/dz`` (co-rotating with the measured yaw advance
    ``Theta`` of the n steps), the states ``z_0..z_n`` and ``Theta`` (rad); one mapped CasADi call.

    Parameters
    ----------
    model : ClosedLoopModel
        The sampled closed loop.
    z0 : (nz,) array_like
        Start state (controller then plant).
    n_steps : int
        Number of controller steps.

    Returns
    -------
    Phi : (nz, nz) ndarray
        Co-rotating monodromy matrix.
    zs : (n_steps + 1, nz) ndarray
        States along the run.
    Theta : float
        Total yaw advance about NED down, rad.
    """
    zs = model.simulate(z0, n_steps)
    js = model.step_jacobians(zs[:-1])
    prod = np.eye(model.nz)
    for jk in js:
        prod = model.clean_jacobian(jk) @ prod
    theta_tot = float(sum(model.yaw_advance(zs[k], zs[k + 1]) for k in range(n_steps)))
    return model.group(-theta_tot) @ prod, zs, theta_tot


def refine_orbit(model: ClosedLoopModel, z0, tol: float = 1e-6, max_iter: int = 40, max_move: float = 1.0):
    """Relative equilibrium ``G(-theta) F(z) = z`` near ``z0`` by Levenberg-Marquardt, or None.

    Phase conditions fix the vertical position, the yaw phase and psi_ref; the horizontal position is
    first centred on the rotation axis. Because of the e_psi term the equation holds only approximately.
    Accepted if the scaled residual is below ``tol`` and the point moved less than ``max_move``
    (scaled) from ``z0``; returns ``(z, theta, residual)``.

    Parameters
    ----------
    model : ClosedLoopModel
        The sampled closed loop.
    z0 : (nz,) array_like
        Start state near the orbit (controller then plant).
    tol : float
        Largest accepted residual, scaled by :meth:`ClosedLoopModel.state_scale` (dimensionless).
    max_iter : int
        Largest number of Levenberg-Marquardt iterations.
    max_move : float
        Largest accepted scaled distance of the result from ``z0`` (after centring).

    Returns
    -------
    tuple or None
        ``(z, theta, residual)``: the state on the orbit ((nz,) ndarray), the yaw advance per step (rad)
        and the scaled residual; None if the start does not spin, the iteration fails or the result is
        not accepted.
    """
    z = np.asarray(z0, dtype=float).copy()
    f = model.f(z)
    th = model.yaw_advance(z, f)
    if not abs(th) > 1e-4 or not np.all(np.isfinite(f)):
        return None
    p, p1 = z[model.nxc + 10 : model.nxc + 12], f[model.nxc + 10 : model.nxc + 12]
    a = yaw_rotation(th)[:2, :2]
    c = np.linalg.solve(np.eye(2) - a, p1 - a @ p)
    z = z - model.translations[0] * c[0] - model.translations[1] * c[1]
    s = model.state_scale(model.simulate(z, int(round(2 * math.pi / abs(th)))))
    z_ref = z.copy()
    gen = model.generator(z) / s
    phase = np.vstack([model.translations[2] * s, gen / np.linalg.norm(gen), np.eye(model.nz)[model.psi_index] * s])

    def resid(zz, t):
        return np.concatenate([(model.group(-t) @ model.f(zz) - zz) / s, phase @ ((zz - z_ref) / s)])

    r, mu, hist = resid(z, th), 1e-3, []
    for it in range(max_iter):
        hist.append(float(np.linalg.norm(r)))
        if np.max(np.abs(r)) < 0.05 * tol or (it >= 10 and hist[-1] > 0.3 * hist[-10]):  # converged / too slow
            break
        j, f = model.jacobian(z)
        dg = model.generator(model.group(-th) @ f)
        jz = (model.group(-th) @ j - np.eye(model.nz)) * s[None, :] / s[:, None]
        jac = np.block([[jz, (-dg / s)[:, None]], [phase, np.zeros((3, 1))]])
        jtj, g = jac.T @ jac, jac.T @ r
        while mu < 1e8:
            step = -np.linalg.solve(jtj + mu * np.diag(np.diag(jtj) + 1e-12), g)
            zn, tn = z + step[:-1] * s, th + step[-1]
            rn = resid(zn, tn)
            if np.all(np.isfinite(rn)) and np.linalg.norm(rn) < np.linalg.norm(r):
                z, th, r, mu = zn, tn, rn, max(mu / 3.0, 1e-9)
                break
            mu *= 4.0
        else:
            break
    res = float(np.max(np.abs(r)))
    moved = float(np.max(np.abs((z - z_ref) / s)))
    if res < tol and moved < max_move and model.is_spinning(z):
        return z, float(th), res
    return None


def floquet(model: ClosedLoopModel, z0, parameter=None, n_dominant: int = 3, refine: bool = True) -> FloquetResult:
    """Floquet multipliers of the steady relaxed hover through ``z0`` (module docstring).

    With ``refine`` the start point is first moved onto the relative equilibrium (:func:`refine_orbit`,
    a periodic orbit up to the residual of the e_psi term); if that fails the settled simulation state is
    used as it is. The revolution has ``N = round(2 pi/|theta|)`` controller steps (theta: yaw advance per
    step); moduli are normalised to exactly one revolution, ``|mu|^(N_rev/N)``.

    Parameters
    ----------
    model : ClosedLoopModel
        The sampled closed loop.
    z0 : (nz,) array_like
        State on or near the steady relaxed hover (controller then plant).
    parameter : dict, optional
        The swept/changed parameter, recorded in the result.
    n_dominant : int
        Number of leading modes described in ``dominant``.
    refine : bool
        Move ``z0`` onto the relative equilibrium first.

    Returns
    -------
    FloquetResult
        Multipliers, verdict and modes.

    Raises
    ------
    SolverError
        The state does not spin about the vertical.
    """
    ref = refine_orbit(model, z0) if refine else None
    method = "relative equilibrium (Levenberg-Marquardt), monodromy along it" if ref else "settled trajectory"
    if ref is not None:
        z0 = ref[0]
    theta = model.yaw_advance(z0, model.f(z0))
    if not abs(theta) > 1e-4:
        raise SolverError("the state does not spin about the vertical: no relaxed hover to analyse")
    n_rev = 2 * math.pi / abs(theta)
    n = int(round(n_rev))
    phi, zs, theta_tot = monodromy(model, z0, n)
    s = model.state_scale(zs)
    ms = phi * s[None, :] / s[:, None]  # scaled coordinates zeta = z / s
    q = _neutral_basis(model, z0, s)
    u, _, _ = np.linalg.svd(q, full_matrices=True)
    comp = u[:, q.shape[1] :]  # quotient by the (nearly) invariant neutral subspace
    mq = comp.T @ ms @ comp
    ev, vec = np.linalg.eig(mq)
    evl, vecl = np.linalg.eig(mq.T)
    order = np.argsort(-np.abs(ev))
    ev, vec = ev[order], comp @ vec[:, order]
    left = comp @ vecl[:, [int(np.argmin(np.abs(evl - e))) for e in ev]]
    norm = n_rev / n
    mods = np.abs(ev) ** norm
    rev = mods * np.exp(1j * np.angle(ev))
    ev_all = np.linalg.eigvals(ms)
    dist = np.abs(ev_all[:, None] - ev[None, :]).min(axis=1)
    neutral = ev_all[np.argsort(dist)[-q.shape[1] :]]
    # modes living on the controller's states of the failed motors (its estimate of a dead motor's duty):
    # reported, not used for the verdict on the flight dynamics (module docstring)
    dead = _failed_motor_states(model)
    frac = np.sum(np.abs(vec[dead]) ** 2, axis=0) / np.sum(np.abs(vec) ** 2, axis=0) if dead else np.zeros(ev.size)
    at_bound = frac > 0.9
    keep = np.nonzero(~at_bound)[0]
    dominant = []
    for i in keep[:n_dominant]:
        v = np.abs(vec[:, i])
        top = np.argsort(-v)[:4]
        dominant.append(
            {
                "multiplier": [float(rev[i].real), float(rev[i].imag)],
                "modulus": float(mods[i]),
                "angle_per_revolution_rad": float(np.angle(ev[i])),
                "states": [model.names[k] for k in top],
            }
        )
    x = z0[model.nxc :]
    rho = float(np.max(mods[keep]))
    per = float(np.max(np.abs((model.group(-theta_tot) @ zs[-1] - z0) / s)))
    return FloquetResult(
        failed=model.failed,
        gyro_sign=model.gyro_sign,
        damping=model.damping,
        parameter=parameter or {},
        theta=float(theta),
        spin_rate=float(np.linalg.norm(x[3:6])),
        steps_per_revolution=float(n_rev),
        multipliers=rev[keep],
        neutral=neutral,
        spectral_radius=rho,
        stable=rho < 1.0,
        dominant=dominant,
        z=z0,
        names=model.names,
        residual=per,
        method=method,
        bound_multipliers=rev[at_bound],
        modes=vec[:, keep],
        left_modes=left[:, keep],
        scale=s,
    )


def confirm_by_simulation(model: ClosedLoopModel, res: FloquetResult, revolutions: int = 3, eps: float = 1e-5):
    """Perturb the steady motion along the dominant mode and measure its growth in the simulation.

    Perturbed and unperturbed runs are compared in the co-rotating frame after multiples of the N steps of
    the monodromy; the modal amplitude (left eigenvector) gives the measured modulus per revolution.

    Parameters
    ----------
    model : ClosedLoopModel
        The sampled closed loop of ``res``.
    res : FloquetResult
        The analysis to confirm (its ``modes``, ``left_modes``, ``scale`` and ``z``).
    revolutions : int
        Number of revolutions simulated.
    eps : float
        Size of the perturbation in scaled coordinates (largest scaled entry).

    Returns
    -------
    dict
        ``predicted_modulus``, ``measured_modulus`` (per revolution), ``modal_amplitude`` (per
        revolution), ``revolutions``, ``eps``, ``deviation_start``/``deviation_end`` (scaled norms) and
        ``agrees`` (the simulation gives the same verdict).
    """
    s = res.scale
    mode = res.modes[:, 0]
    v = np.real(mode) if np.max(np.abs(np.real(mode))) >= 0.1 * np.max(np.abs(mode)) else np.imag(mode)
    v = v / np.max(np.abs(v))
    w = res.left_modes[:, 0]  # left eigenvector (transpose sense): w @ M = mu w
    w = w / (w @ mode)
    n = int(round(res.steps_per_revolution))
    zp = model.simulate(res.z + eps * v * s, revolutions * n)
    zn = model.simulate(res.z, revolutions * n)
    amps, theta = [], 0.0
    for r in range(revolutions + 1):
        k = r * n
        if r:
            theta += sum(model.yaw_advance(zn[j], zn[j + 1]) for j in range(k - n, k))
        d = model.group(-theta) @ (zp[k] - zn[k]) / s
        amps.append(abs(w @ d))
    amps = np.array(amps)
    measured = float((amps[-1] / amps[0]) ** (res.steps_per_revolution / (revolutions * n)))
    dev = np.linalg.norm((zp - zn) / s, axis=1)
    return {
        "predicted_modulus": float(abs(res.multipliers[0])),
        "measured_modulus": measured,
        "modal_amplitude": amps.tolist(),
        "revolutions": revolutions,
        "eps": eps,
        "deviation_start": float(dev[0]),
        "deviation_end": float(dev[-1]),
        "agrees": bool((measured < 1.0) == res.stable),
    }
