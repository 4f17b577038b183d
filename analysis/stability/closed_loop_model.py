"""The sampled passive closed loop (controller + plant) as one CasADi map, its AD Jacobian and its symmetries.

The sampled closed loop is ``z_k+1 = F(z_k)``, ``z = [controller state; plant state]``: one controller
step (Ts = 2.5 ms) with the plant's Heun sub-steps, the SX Function the simulator maps and compiles
(:func:`relaxhover.simulate.build_step_function`), evaluated after the failures (motors failed at t = 0,
abrupt: duty 0). ``J = dF/dz`` is by CasADi AD (one MX Jacobian Function, mapped over many states in one
call by :meth:`ClosedLoopModel.step_jacobians`).

Every block of the loop is equivariant under a rotation of the NED frame about the vertical (NED vectors
rotate, ``M_bg -> M_bg A^T``, body quantities are invariant; docs/model.md §M15-§M23), up to the small
term of the yaw error ``e_psi``, weighted 0.01 in the allocation: :meth:`ClosedLoopModel.group`
is the linear action of such a rotation on ``z``, :attr:`ClosedLoopModel.translations` the translations
of the whole loop (an exact symmetry). The Floquet analysis of the relaxed hover built on this model is
:mod:`analysis.stability.floquet`.

The WLS active set and the clips are piecewise smooth (Jacobian of the active pieces); ``0 * inf``
derivatives of saturated guards are set to 0 (:meth:`ClosedLoopModel.clean_jacobian`).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from relaxhover.control import ControllerParams, PassiveController
from relaxhover.errors import InputError, SolverError
from relaxhover.failures import failure_arrays, validate_failures
from relaxhover.frames import dcm_from_quat_np
from relaxhover.plant import Plant, gyro_factor
from relaxhover.simulate import build_run_function, build_step_function, substeps_for
from relaxhover.trim import hover_trim

__all__ = ["GAMMA_DEFAULT", "ClosedLoopModel", "yaw_rotation"]

#: Rotational damping of the paper's Fig. 7 scenario (docs/model.md §M13), N m s/rad, default here.
GAMMA_DEFAULT = 0.0019
_T_AFTER = 10.0  # evaluation time of the step map: all failures (at t = 0) have happened


def yaw_rotation(theta: float) -> np.ndarray:
    """Rotation matrix about the NED down axis.

    Parameters
    ----------
    theta : float
        Angle, rad (positive from north towards east).

    Returns
    -------
    (3, 3) ndarray
        ``[[c, -s, 0], [s, c, 0], [0, 0, 1]]`` with ``c = cos(theta)``, ``s = sin(theta)``.
    """
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class ClosedLoopModel:
    """One-step closed-loop map, its AD Jacobian and the rotation/translation symmetries.

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle (its damping is replaced by ``damping``).
    failed : iterable of int
        1-based failed motors, failed at t = 0 (abrupt: duty 0).
    gyro_sign : {"physical", "paper"}
        Gyroscopic sign of the plant.
    damping : float
        Rotational damping Gamma, N m s/rad (all three body axes).
    params : ControllerParams, optional
        Controller parameters (default paper Table 2).
    plant_rate : float
        Heun rate of the plant, Hz.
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
        a = yaw_rotation(theta)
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
        """States z_0..z_n (rows) of the closed loop from ``z0`` (one mapaccum call, CasADi VM).

        Parameters
        ----------
        z0 : (nz,) array_like
            Start state (controller state, then plant state).
        n_steps : int
            Number of controller steps (Ts each).
        failures : iterable, optional
            Failures of the run (``"M@T"`` strings, tuples or MotorFailure, see
            :func:`relaxhover.failures.validate_failures`; times in s on the clock of ``t0``); default the
            model's (``failed`` at t = 0).
        t0 : float
            Time of the first step, s (default: after all of the model's failures).

        Returns
        -------
        (n_steps + 1, nz) ndarray
            ``z_0 = z0`` and the states after each step.
        """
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
        """Return the final state z of a run from the hover trim through :meth:`failure_sequence` plus ``settle`` s.

        Parameters
        ----------
        sequence : {"staggered", "simultaneous"}
            Order of the failures (:meth:`failure_sequence`).
        settle : float
            Run time after the last failure, s.

        Returns
        -------
        (nz,) ndarray
            Closed-loop state at the end of the run (controller then plant).
        """
        tr = hover_trim(self.vehicle)
        x0 = tr.state
        z0 = np.concatenate([self.controller.initial_state(x0, tr.duty), x0])
        fails, t_last = self.failure_sequence(sequence)
        return self.simulate(z0, int(round((t_last + settle) / self.ts)), failures=fails, t0=0.0)[-1]

    def yaw_advance(self, z, z_next) -> float:
        """Rotation angle about NED down between the attitudes of two plant states (rad).

        Parameters
        ----------
        z, z_next : (nz,) array_like
            Closed-loop states (controller then plant); only their quaternions q_bg are used.

        Returns
        -------
        float
            Angle ``theta`` in (-pi, pi], rad, with ``M_bg(z_next) = M_bg(z) A(theta)^T`` for a rotation
            about NED down (positive from north towards east).
        """
        m0 = dcm_from_quat_np(z[self.nxc + 6 : self.nxc + 10])
        m1 = dcm_from_quat_np(z_next[self.nxc + 6 : self.nxc + 10])
        at = m0.T @ m1  # = A^T for M1 = M0 A^T
        return float(math.atan2(at[0, 1], at[0, 0]))

    def step_jacobians(self, zs) -> np.ndarray:
        """AD Jacobians ``dF/dz`` at the states ``zs`` (rows), in one mapped CasADi call.

        Parameters
        ----------
        zs : (n, nz) array_like
            Closed-loop states (controller then plant).

        Returns
        -------
        (n, nz, nz) ndarray
            The raw Jacobians (non-finite guard entries not yet handled: :meth:`clean_jacobian`).
        """
        zs = np.atleast_2d(np.asarray(zs, dtype=float))
        n = zs.shape[0]
        return np.array(self._jac.map(n)(zs.T)[0]).reshape(self.nz, n, self.nz).transpose(1, 0, 2)

    def state_scale(self, zs) -> np.ndarray:
        """Typical magnitude of each state over the samples ``zs`` (rows), for scaled norms.

        ``max_k |z_i|``, floored at 1e-3 of the largest magnitude in the same block (e.g. all sensor-filter
        derivative states), so that states that happen to be ~0 do not dominate scaled residuals.
        """
        zs = np.atleast_2d(zs)
        mag = np.max(np.abs(zs), axis=0)
        blocks = [nm.split(".")[0] for nm in self.names]
        s = mag.copy()
        for b in set(blocks):
            idx = [i for i, bb in enumerate(blocks) if bb == b]
            s[idx] = np.maximum(mag[idx], 1e-3 * max(float(np.max(mag[idx])), 1e-3))
        return s

    def is_spinning(self, z) -> bool:
        """Whether the closed-loop state ``z`` is in a relaxed hover.

        True if ``z`` is finite, the thrust axis points up (``M_33 > 0.5``), the body spins
        (``|Omega_b| > 1`` rad/s) and the vehicle neither climbs nor falls (velocity along the thrust axis
        below 0.5 m/s).
        """
        x = z[self.nxc :]
        if not np.all(np.isfinite(z)):
            return False
        m = dcm_from_quat_np(x[6:10])
        # thrust axis up, spinning, and not climbing/falling (a clipped position error would leave a neutral mode)
        return bool(m[2, 2] > 0.5 and np.linalg.norm(x[3:6]) > 1.0 and abs(x[0:3] @ m[:, 2]) < 0.5)
