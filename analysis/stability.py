"""Stability of the passive closed loop (controller + plant) at the relaxed hover.

Method: Floquet multipliers of one revolution, by AD through the compiled closed-loop step.
After a double or triple failure the closed loop settles into a relaxed hover: constant in the body
frame, periodic in NED (spin about the vertical, period ``T = 2 pi/|Omega|``). The sampled closed loop is
``z_k+1 = F(z_k)``, ``z = [controller state; plant state]``: one controller step (Ts = 2.5 ms) with the
plant's Heun sub-steps, the SX Function the simulator maps and compiles
(:func:`relaxhover.simulate.build_step_function`); ``J = dF/dz`` by CasADi AD (one MX Jacobian Function,
mapped over the orbit in one call).

1. The steady motion is reached by simulation (from the hover through the failures, or from the orbit of
   a neighbouring design) and, if possible, moved exactly onto the periodic orbit (:func:`refine_orbit`).
2. Every block of the loop is equivariant under a rotation of the NED frame about the vertical (NED
   vectors rotate, ``M_bg -> M_bg A^T``, body quantities are invariant; docs/model.md §M15-§M23; the yaw error
   ``e_psi``, weighted 0.01 in the allocation, changes the duty by ~1e-6 only). So the monodromy of one
   revolution of ``N = round(T/Ts)`` steps is ``Phi = G(-Theta) J_N-1 ... J_0`` with ``Theta`` the measured
   yaw advance and ``G`` the linear action of the rotation (:meth:`ClosedLoopModel.group`): start and end
   perturbations are compared in the co-rotating frame. Moduli are normalised to exactly one revolution.
3. Five multipliers are neutral by symmetry and removed (quotient by their subspace): translation of the
   whole loop (3; the horizontal pair appears as ``e^-+j Theta``), the yaw phase and the yaw reference.
4. Modes living on the controller's states of the *failed* motors (motor model, u0 path, last increment of
   a dead motor, which the passive controller still commands; they act on the plant only through the
   allocation box) are reported separately (``bound_multipliers``), not in the verdict.
5. Stable if the spectral radius of the remaining multipliers is < 1; :func:`confirm_by_simulation`
   perturbs the orbit along the dominant mode and measures that mode's growth in the true simulation.

Caveats: without a refined orbit the settled motion is only approximately periodic (``residual`` =
max scaled ``|G(-Theta) z_N - z_0|``); the WLS active set and the clips are piecewise smooth (Jacobian of
the active pieces); ``0 * inf`` derivatives of saturated guards are set to 0 (:meth:`ClosedLoopModel.clean_jacobian`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from relaxhover.control import ControllerParams, PassiveController
from relaxhover.errors import InputError, SolverError
from relaxhover.failures import failure_arrays, validate_failures
from relaxhover.frames import dcm_from_quat_np
from relaxhover.io import load_npz, save_npz
from relaxhover.plant import Plant, gyro_factor
from relaxhover.simulate import build_run_function, build_step_function, substeps_for
from relaxhover.trim import hover_trim

__all__ = [
    "GAMMA_DEFAULT",
    "SWEEP_PARAMETERS",
    "ClosedLoopModel",
    "FloquetResult",
    "analyse",
    "floquet",
    "refine_orbit",
    "monodromy",
    "confirm_by_simulation",
    "sweep",
    "apply_parameter",
]

#: Rotational damping of the paper's Fig. 7 scenario (docs/model.md §M13), N m s/rad, default here.
GAMMA_DEFAULT = 0.0019
_PARAM_FIELDS = (
    "leanfreq",
    "leandamp",
    "dwz_max",
    "r_mid",
    "r_range",
    "k_n",
    "k_nd",
    "k_ndd",
    "k_psi",
    "k_r",
    "k_rd",
    "t_mot",
    "omega_sens",
    "vertfreq",
    "gamma",
    "k_s",
    "k_v",
    "k_a",
)
#: Parameters accepted by :func:`sweep`: scales, the damping Gamma and ControllerParams fields.
SWEEP_PARAMETERS = ("k_n_scale", "lean_gain_scale", "damping", *_PARAM_FIELDS)
_T_AFTER = 10.0  # evaluation time of the step map: all failures (at t = 0) have happened


def apply_parameter(params: ControllerParams, damping: float, name: str, value: float):
    """Set one sweep parameter.

    Parameters
    ----------
    params : ControllerParams
        Controller parameters to start from.
    damping : float
        Rotational damping Gamma to start from, N m s/rad (all three axes).
    name : str
        One of :data:`SWEEP_PARAMETERS`: ``"damping"``, ``"k_n_scale"`` (k_n relative to Table 2),
        ``"lean_gain_scale"`` (all three lean gains relative to Table 2) or a ControllerParams field.
    value : float
        New value (SI units of the field; scales are dimensionless).

    Returns
    -------
    params : ControllerParams
        Validated again by ControllerParams.
    damping : float

    Raises
    ------
    InputError
        Unknown parameter, negative damping or an invalid ControllerParams value.
    """
    if name == "damping":
        if not value >= 0:
            raise InputError(f"damping must be >= 0, got {value:g}")
        return params, float(value)
    if name == "k_n_scale":
        return dataclasses.replace(params, k_n=ControllerParams().k_n * value), damping
    if name == "lean_gain_scale":
        b = ControllerParams()
        return dataclasses.replace(params, k_n=b.k_n * value, k_nd=b.k_nd * value, k_ndd=b.k_ndd * value), damping
    if name in _PARAM_FIELDS:
        return dataclasses.replace(params, **{name: float(value)}), damping
    raise InputError(f"unknown parameter {name!r} (choose from {', '.join(SWEEP_PARAMETERS)})")


def _rot(theta):
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class ClosedLoopModel:
    """One-step closed-loop map, its AD Jacobian and the rotation/translation symmetries.

    Parameters: ``vehicle``; ``failed`` (1-based, failed at t = 0, abrupt: duty 0); ``gyro_sign``;
    ``damping`` Gamma (N m s/rad, all axes); ``params`` (ControllerParams); ``plant_rate`` (Heun, Hz).
    """

    def __init__(self, vehicle, failed, gyro_sign="physical", damping=GAMMA_DEFAULT, params=None, plant_rate=1200.0):
        gyro_factor(gyro_sign)
        self.vehicle = vehicle.with_damping(damping)
        self.failed = tuple(sorted(int(f) for f in failed))
        self.gyro_sign, self.damping = gyro_sign, float(damping)
        self.params = params or ControllerParams()
        self.plant = Plant(self.vehicle, gyro_sign=gyro_sign)
        self.controller = PassiveController(self.vehicle, self.params)
        self.ts = float(self.controller.Ts)
        self.substeps = substeps_for(plant_rate, self.ts)
        self.plant_rate = float(plant_rate)
        self.step = build_step_function(self.plant, self.controller, self.substeps)
        n = self.vehicle.n_rotors
        self.nxc, self.nx = self.controller.nxc, self.plant.nx
        self.nz = self.nxc + self.nx
        self.names = list(self.controller.state_names) + ["plant." + s for s in self.plant.layout.names]
        fails = validate_failures([f"{m}@0" for m in self.failed], n)
        self.fail_time, self.fail_slew = failure_arrays(fails, n)
        z = ca.MX.sym("z", self.nz)
        out = self.step(
            z[: self.nxc], z[self.nxc :], _T_AFTER, ca.DM.zeros(4), ca.DM(self.fail_time), ca.DM(self.fail_slew)
        )
        f = ca.vertcat(out[0], out[1])
        self._f = ca.Function("cl_map", [z], [f])
        self._jac = ca.Function("cl_map_jacobian", [z], [ca.jacobian(f, z), f])
        self._build_symmetries()

    # ------------------------------------------------------------------ symmetries
    def _build_symmetries(self):
        idx = {nm: i for i, nm in enumerate(self.names)}
        triples, trans = [], {c: [] for c in "xyz"}
        pairs = [
            ("sf_y", "vn ve vd"),
            ("sf_yd", "vn ve vd"),
            ("sf_y", "sn se sd"),
            ("sf_yd", "sn se sd"),
            ("v_prev", "vn ve vd"),
            ("v_ref", "x y z"),
            ("s_ref", "x y z"),
            ("lean_y", "x y z"),
            ("lean_yd", "x y z"),
            ("plant", "x_ned y_ned z_ned"),
        ]
        for blk in ("sf_y", "sf_yd"):
            pairs += [(blk, f"m{i}1 m{i}2 m{i}3") for i in (1, 2, 3)]  # rows of M_f -> row A^T
        for blk in ("pos_delay_y", "pos_delay_yd"):
            pairs += [(blk, f"{a}_x {a}_y {a}_z") for a in ("s", "v", "a")]
        for blk in ("att_delay_y", "att_delay_yd"):
            pairs += [(blk, f"{a}_x {a}_y {a}_z") for a in ("n", "nd", "ndd")]
        for blk, comp in pairs:
            triples.append([idx[f"{blk}.{c}"] for c in comp.split()])
        for blk, comp in (
            ("sf_y", "sn se sd"),
            ("s_ref", "x y z"),
            ("pos_delay_y", "s_x s_y s_z"),
            ("plant", "x_ned y_ned z_ned"),
        ):
            for c, nm in zip("xyz", comp.split(), strict=True):
                trans[c].append(idx[f"{blk}.{nm}"])
        self._triples = triples
        self._quat = [idx[f"plant.q{i}"] for i in range(4)]
        self.psi_index = idx["psi_ref"]
        self.translations = np.zeros((3, self.nz))
        for r, c in enumerate("xyz"):
            self.translations[r, trans[c]] = 1.0

    def group(self, theta: float) -> np.ndarray:
        """Linear part of the action of a rotation by ``theta`` about the NED down axis (nz x nz)."""
        g = np.eye(self.nz)
        a = _rot(theta)
        for tr in self._triples:
            g[np.ix_(tr, tr)] = a
        c, s = math.cos(theta / 2), math.sin(theta / 2)
        # q' = q_a (x) q with M(q_a) = A^T (passive yaw theta): q_a = [c, 0, 0, s]; Hamilton left product
        g[np.ix_(self._quat, self._quat)] = np.array([[c, 0, 0, -s], [0, c, -s, 0], [0, s, c, 0], [s, 0, 0, c]])
        return g

    def generator(self, z) -> np.ndarray:
        """d/dtheta of ``group(theta) @ z`` at theta = 0 (the rotation direction at ``z``; psi_ref fixed)."""
        h = 1e-6  # act is trigonometric in theta: central difference error ~1e-13
        return (self.group(h) @ z - self.group(-h) @ z) / (2 * h)

    # ------------------------------------------------------------------ evaluation
    def f(self, z) -> np.ndarray:
        """Evaluate the one-step closed-loop map ``z_k+1 = F(z_k)``."""
        return np.array(self._f(z)).ravel()

    def jacobian(self, z) -> tuple[np.ndarray, np.ndarray]:
        """``(dF/dz, F(z))`` by CasADi AD (non-finite guard entries handled by :meth:`clean_jacobian`)."""
        j, f = self._jac(z)
        return self.clean_jacobian(np.array(j)), np.array(f).ravel()

    def clean_jacobian(self, j: np.ndarray) -> np.ndarray:
        """Set the ``0 * inf`` entries of saturated guards to their one-sided derivative 0.

        ``acos(clip(M_f,33))`` and ``sqrt(max(0, .))`` (yaw about the thrust axis) sit at the bound when the
        filtered, not re-orthonormalised M_bg is near upright; only those columns may be affected.
        """
        bad = ~np.isfinite(j)
        if np.any(bad):
            cols = {self.names[c] for c in np.nonzero(bad.any(axis=0))[0]}
            if not cols <= {"sf_y.m31", "sf_y.m32", "sf_y.m33"}:
                raise SolverError(f"non-finite closed-loop Jacobian in columns {sorted(cols)}")
            j = np.where(bad, 0.0, j)
            self.nonfinite_entries = getattr(self, "nonfinite_entries", 0) + int(bad.sum())
        return j

    def simulate(self, z0, n_steps: int, failures=None, t0: float = _T_AFTER) -> np.ndarray:
        """States z_0..z_n (rows) of the closed loop from ``z0`` (one mapaccum call, CasADi VM)."""
        n_steps = int(n_steps)
        run, n_pad = build_run_function(self.step, n_steps)
        if failures is None:
            ftime, fslew = self.fail_time, self.fail_slew
        else:
            ftime, fslew = failure_arrays(validate_failures(failures, self.vehicle.n_rotors), self.vehicle.n_rotors)
        t = t0 + np.arange(n_pad) * self.ts
        out = run(z0[: self.nxc], z0[self.nxc :], ca.DM(t).T, ca.DM.zeros(4, n_pad), ca.DM(ftime), ca.DM(fslew))
        zs = np.vstack([np.array(out[0]), np.array(out[1])]).T[:n_steps]
        return np.vstack([np.asarray(z0, dtype=float)[None], zs])

    def failure_sequence(self, sequence: str = "staggered") -> tuple[list, float]:
        """Failures (``"M@T"``) used to reach the steady motion from hover, and the last failure time.

        ``staggered``: an opposing pair of the failed motors (rotor positions symmetric about the CG)
        fails at 1 s and the others 1 s later, as in the paper's Fig. 7 (2, 4 then 3); without such a
        pair, or with ``simultaneous``, all fail at 1 s.
        """
        if sequence not in ("staggered", "simultaneous"):
            raise InputError(f"sequence must be 'staggered' or 'simultaneous', got {sequence!r}")
        pos = self.vehicle.rotors.position
        pairs = [
            (a, b)
            for a in self.failed
            for b in self.failed
            if a < b and np.allclose(pos[a - 1, :2], -pos[b - 1, :2], atol=1e-6)
        ]
        if sequence == "simultaneous" or len(self.failed) < 3 or not pairs:
            return [f"{m}@1" for m in self.failed], 1.0
        return [f"{m}@1" for m in pairs[0]] + [f"{m}@2" for m in self.failed if m not in pairs[0]], 2.0

    def from_hover(self, sequence: str = "staggered", settle: float = 6.0) -> np.ndarray:
        """Return the final state z of a run from the hover trim through :meth:`failure_sequence` plus ``settle`` s."""
        tr = hover_trim(self.vehicle)
        x0 = tr.state
        z0 = np.concatenate([self.controller.initial_state(x0, tr.duty), x0])
        fails, t_last = self.failure_sequence(sequence)
        return self.simulate(z0, int(round((t_last + settle) / self.ts)), failures=fails, t0=0.0)[-1]

    def yaw_advance(self, z, z_next) -> float:
        """Rotation angle about NED down between the attitudes of two plant states (rad)."""
        m0 = dcm_from_quat_np(z[self.nxc + 6 : self.nxc + 10])
        m1 = dcm_from_quat_np(z_next[self.nxc + 6 : self.nxc + 10])
        at = m0.T @ m1  # = A^T for M1 = M0 A^T
        return float(math.atan2(at[0, 1], at[0, 0]))


def _scale(model: ClosedLoopModel, zs) -> np.ndarray:
    """Typical magnitude of each state over the samples ``zs`` (rows), for scaled norms.

    ``max_k |z_i|``, floored at 1e-3 of the largest magnitude in the same block (e.g. all sensor-filter
    derivative states), so that states that happen to be ~0 do not dominate scaled residuals.
    """
    zs = np.atleast_2d(zs)
    mag = np.max(np.abs(zs), axis=0)
    blocks = [nm.split(".")[0] for nm in model.names]
    s = mag.copy()
    for b in set(blocks):
        idx = [i for i, bb in enumerate(blocks) if bb == b]
        s[idx] = np.maximum(mag[idx], 1e-3 * max(float(np.max(mag[idx])), 1e-3))
    return s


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
    """
    zs = model.simulate(z0, n_steps)
    jm = model._jac.map(n_steps)
    js = np.array(jm(zs[:-1].T)[0]).reshape(model.nz, n_steps, model.nz).transpose(1, 0, 2)
    prod = np.eye(model.nz)
    for jk in js:
        prod = model.clean_jacobian(jk) @ prod
    theta_tot = float(sum(model.yaw_advance(zs[k], zs[k + 1]) for k in range(n_steps)))
    return model.group(-theta_tot) @ prod, zs, theta_tot


def refine_orbit(model: ClosedLoopModel, z0, tol: float = 1e-6, max_iter: int = 40, max_move: float = 1.0):
    """Relative equilibrium ``G(-theta) F(z) = z`` near ``z0`` by Levenberg-Marquardt, or None.

    Phase conditions fix the vertical position, the yaw phase and psi_ref; the horizontal position is
    first centred on the rotation axis. Because of the e_psi term the equation holds only to ~1e-8
    (scaled). Accepted if the scaled residual is below ``tol`` and the point moved less than ``max_move``
    (scaled) from ``z0``; returns ``(z, theta, residual)``.
    """
    z = np.asarray(z0, dtype=float).copy()
    f = model.f(z)
    th = model.yaw_advance(z, f)
    if not abs(th) > 1e-4 or not np.all(np.isfinite(f)):
        return None
    p, p1 = z[model.nxc + 10 : model.nxc + 12], f[model.nxc + 10 : model.nxc + 12]
    a = _rot(th)[:2, :2]
    c = np.linalg.solve(np.eye(2) - a, p1 - a @ p)
    z = z - model.translations[0] * c[0] - model.translations[1] * c[1]
    s = _scale(model, model.simulate(z, int(round(2 * math.pi / abs(th)))))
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
    if res < tol and moved < max_move and _spinning(model, z):
        return z, float(th), res
    return None


def floquet(model: ClosedLoopModel, z0, parameter=None, n_dominant: int = 3, refine: bool = True) -> FloquetResult:
    """Floquet multipliers of the steady relaxed hover through ``z0`` (module docstring).

    With ``refine`` the start point is first moved onto the relative equilibrium (:func:`refine_orbit`,
    exact periodic orbit up to ~1e-8); if that fails the settled simulation state is used as it is. The
    revolution has ``N = round(2 pi/|theta|)`` controller steps (theta: yaw advance per step); moduli are
    normalised to exactly one revolution, ``|mu|^(N_rev/N)``.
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
    s = _scale(model, zs)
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


def _spinning(model, z) -> bool:
    x = z[model.nxc :]
    if not np.all(np.isfinite(z)):
        return False
    m = dcm_from_quat_np(x[6:10])
    # thrust axis up, spinning, and not climbing/falling (a clipped position error would leave a neutral mode)
    return bool(m[2, 2] > 0.5 and np.linalg.norm(x[3:6]) > 1.0 and abs(x[0:3] @ m[:, 2]) < 0.5)


def analyse(
    vehicle,
    failed=(2, 4),
    gyro_sign="physical",
    damping=None,
    params=None,
    plant_rate=1200.0,
    z_start=None,
    settle=20.0,
    confirm=True,
    parameter=None,
):
    """Steady motion by simulation, Floquet multipliers of one revolution, confirmation by simulation.

    Returns ``(FloquetResult, ClosedLoopModel)``. The steady motion comes from the hover through the failures
    (:meth:`ClosedLoopModel.from_hover`) or from ``z_start`` (a neighbouring design's orbit: refined directly,
    else after ``settle`` s). If the requested gyro sign does not reach a relaxed hover from the hover (the
    physical sign tumbles in the Fig. 7 sequence), the other sign's steady motion is continued with it.
    Raises SolverError if no spinning relaxed hover is left at the end of the settling run.
    """
    damping = GAMMA_DEFAULT if damping is None else float(damping)
    model = ClosedLoopModel(vehicle, failed, gyro_sign, damping, params, plant_rate)
    if z_start is None:
        z0 = model.from_hover(settle=settle)
        if not _spinning(model, z0):
            other = "paper" if gyro_sign == "physical" else "physical"
            z_other = ClosedLoopModel(vehicle, failed, other, damping, params, plant_rate).from_hover(settle=settle)
            if _spinning(model, z_other):
                z0 = model.simulate(z_other, int(round(settle / model.ts)))[-1]
    else:
        ref = refine_orbit(model, z_start)
        z0 = ref[0] if ref else model.simulate(np.asarray(z_start, dtype=float), int(round(settle / model.ts)))[-1]
    if not _spinning(model, z0):
        raise SolverError(
            f"no steady relaxed hover reached by simulation (failed motors {model.failed}, "
            f"{gyro_sign} gyro sign): the motion diverged"
        )
    res = floquet(model, z0, parameter=parameter)
    if not res.method.startswith("relative"):  # a persistent oscillation means the orbit does not attract
        spin = np.linalg.norm(model.simulate(z0, int(round(4.0 / model.ts)))[:, model.nxc + 3 : model.nxc + 6], axis=1)
        early, late = np.ptp(spin[: spin.size // 4]), np.ptp(spin[-(spin.size // 4) :])
        if late > 0.02 and late > 0.9 * early:
            res = dataclasses.replace(res, stable=False, limit_cycle_ptp=float(late))
    if confirm:
        res = dataclasses.replace(res, confirmation=confirm_by_simulation(model, res))
    return res, model


def sweep(
    vehicle,
    param: str,
    values,
    failed=(2, 4),
    gyro_sign="physical",
    damping=None,
    params=None,
    plant_rate=1200.0,
    settle=3.0,
) -> dict:
    """Spectral radius of the relaxed hover over one parameter (continuation from the nominal design).

    Values are visited outward from the nominal one, each started from the nearest stable steady motion
    (refined orbit, else ``settle`` s of simulation). A diverged run is marked with NaN spectral radius.
    """
    base_params = params or ControllerParams()
    damping = GAMMA_DEFAULT if damping is None else float(damping)
    values = np.asarray(values, dtype=float)
    for v in values:  # validate every value before the long computation
        apply_parameter(base_params, damping, param, float(v))
    nominal, _ = analyse(vehicle, failed, gyro_sign, damping, base_params, plant_rate, confirm=False)
    nom_value = {"k_n_scale": 1.0, "lean_gain_scale": 1.0, "damping": damping}.get(param)
    nom_value = float(getattr(base_params, param)) if nom_value is None else nom_value
    keys = ("spectral_radius", "spin_rate", "periodicity_residual", "refined", "stable", "limit_cycle_ptp")
    out = {k: np.full(values.size, np.nan) for k in keys}
    out["diverged"] = np.zeros(values.size, dtype=bool)
    starts = [(nom_value, nominal.z)]
    for i in np.argsort(np.abs(values - nom_value), kind="stable"):
        v = float(values[i])
        p, g = apply_parameter(base_params, damping, param, v)
        z_start = min(starts, key=lambda item: abs(item[0] - v))[1]
        try:
            res, _ = analyse(
                vehicle,
                failed,
                gyro_sign,
                g,
                p,
                plant_rate,
                z_start=z_start,
                settle=settle,
                confirm=False,
                parameter={param: v},
            )
        except SolverError:
            out["diverged"][i] = True
            continue
        for k, val in zip(
            keys,
            (res.spectral_radius, res.spin_rate, res.residual, res.method[0] == "r", res.stable, res.limit_cycle_ptp),
            strict=True,
        ):
            out[k][i] = val
        if res.stable or res.method.startswith("relative"):  # exact orbits continue also when unstable
            starts.append((v, res.z))
    out["refined"], out["stable"] = out["refined"] == 1, out["stable"] == 1
    return {
        "parameter": param,
        "values": values,
        **out,
        "nominal_value": nom_value,
        "failed": list(nominal.failed),
        "nominal_spectral_radius": nominal.spectral_radius,
        "gyro_sign": gyro_sign,
        "damping": damping,
    }
