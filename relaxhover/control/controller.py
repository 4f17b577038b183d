"""The passive INDI + WLS controller step as one CasADi SX Function (docs/model.md §M14-§M24).

``PassiveController(vehicle, params).step`` is ``ctrl_step(xc[nxc], x_plant[13+n], sticks[4]) ->
(u_cmd[n], xc_next[nxc], diag[nd])``: pure SX, branch-free (``if_else``), so it can be mapped with
``mapaccum`` and jit-compiled. Execution order within step k (docs/model.md §M14): sensor filters and backward
differences (§M15) -> position loop (§M16) -> lean command (§M17) -> reference models, delays, body
transformation, upset logic, yaw about n (§M18) -> attitude/vertical increments (§M19) and
Delta W_z (§M23) -> G1, G2 from x_ref,k (§M21) and WLS (§M22) -> u_k = clip(Delta u + u_bar) (§M20).

Measurements taken from the plant state (true, noise-free, docs/model.md §M12): body rates Omega_b (FRD,
rad/s), NED velocity ``V_Kg = M_bg^T V_Kb`` (m/s), NED position (m) and ``M_bg``. Never rotor speeds
and never the failure state (passive FTC). Sticks ``[ch1 lateral, ch2 pitch, ch3 yaw rate, ch4
throttle]`` in [-1, 1] (clipped inside); the forward command is ``-ch2``.

Diagnostics (``diag_names``): ``delta_w_z`` (Eq. 28, s^2/m), ``wls_iterations``, ``wls_converged``
(1/0), ``gamma`` (effective WLS gamma), ``upset`` (1 if the Eq. 11 upset branch is active),
``psi_meas`` (yaw about the thrust axis, rad, [0, 2 pi)), ``e_psi`` (wrapped yaw error, rad),
``dnu_1..4`` (pseudo-control increments, 1/s^2 and m/s^2), ``dnu_tot_1..4`` (the same plus
``G2 Delta u_{k-1}``, the WLS demand), ``du_1..n`` (allocation output), ``nu_s_n/e/d`` (commanded NED
acceleration, m/s^2) and ``n_cmd_n/e/d`` (lean command, NED unit vector).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import InputError
from ..frames import dcm_from_quat
from ..plant import StateLayout
from ..vehicle import Vehicle, load_vehicle
from .actuator import actuator_update, duty_command, u0_output
from .allocation import wls_solve_sx
from .attitude import attitude_increment, vertical_increment
from .effectiveness import control_effectiveness, g1_g2
from .filters import clip, discrete_derivative, pt2_step
from .lean import lean_command
from .params import ControllerParams
from .position import position_loop
from .reference import (
    attitude_delay,
    lean_reference,
    lean_to_body,
    upset_modification,
    vertical_reference,
    yaw_about_thrust_axis,
    yaw_reference,
)
from .weighting import delta_w_z

__all__ = ["PassiveController"]

_M_NAMES = [f"m{i}{j}" for i in range(1, 4) for j in range(1, 4)]
_SENSOR_NAMES = ["p", "q", "r", "vn", "ve", "vd", "sn", "se", "sd", *_M_NAMES]


def _blocks(n: int, warm_start: bool = False):
    """(name, size, element names) of the controller state, in storage order (``wls_w``: warm start only)."""
    xyz = ["x", "y", "z"]
    ref9 = [f"{a}_{c}" for a in ("s", "v", "a") for c in xyz]
    att9 = [f"{a}_{c}" for a in ("n", "nd", "ndd") for c in xyz]
    mot = [str(i + 1) for i in range(n)]
    return [
        ("sf_y", 18, _SENSOR_NAMES),
        ("sf_yd", 18, _SENSOR_NAMES),
        ("om_prev", 3, ["p", "q", "r"]),
        ("v_prev", 3, ["vn", "ve", "vd"]),
        ("v_ref", 3, xyz),
        ("s_ref", 3, xyz),
        ("pos_delay_y", 9, ref9),
        ("pos_delay_yd", 9, ref9),
        ("lean_y", 3, xyz),
        ("lean_yd", 3, xyz),
        ("r_ref", 1, [""]),
        ("psi_ref", 1, [""]),
        ("vert_y", 1, [""]),
        ("vert_yd", 1, [""]),
        ("att_delay_y", 9, att9),
        ("att_delay_yd", 9, att9),
        ("x_ref", n, mot),
        ("u0_delay", n, mot),
        ("u0_y", n, mot),
        ("u0_yd", n, mot),
        ("du_prev", n, mot),
    ] + ([("wls_w", n, mot)] if warm_start else [])


class PassiveController:
    """Passive fault-tolerant INDI + WLS controller of Beyer et al. (EuroGNC 2022).

    Parameters
    ----------
    vehicle : Vehicle or str
        Vehicle whose parameters give G1, G2 (docs/model.md §M21) and the trim duty.
    params : ControllerParams, optional
        Defaults: paper Table 2 and docs/model.md.

    Attributes
    ----------
    Ts : float
        Sample time, s.
    nxc : int
        Controller state size.
    step : casadi.Function
        ``ctrl_step(xc, x_plant, sticks) -> (u_cmd, xc_next, diag)``.
    state_names, diag_names : list of str
    layout : dict of slice
        Controller-state blocks (see :func:`_blocks`).
    effectiveness : ControlEffectiveness
    u_trim : (n,) ndarray
        Scaling duty of G1 (default: steady duty of the hover trim).
    wls_max_iter : int
        Iteration cap of the allocation (default 4 per rotor).
    """

    def __init__(self, vehicle: Vehicle | str, params: ControllerParams | None = None):
        self.vehicle = load_vehicle(vehicle)
        self.params = ControllerParams() if params is None else params
        self.n = self.vehicle.n_rotors
        for name in ("w_u", "u_trim"):
            val = getattr(self.params, name)
            if isinstance(val, tuple) and len(val) != self.n:
                raise InputError(f"controller parameter {name}: {len(val)} entries for a vehicle with {self.n} rotors")
        self.plant_layout = StateLayout(self.n)
        self.effectiveness = control_effectiveness(self.vehicle, self.params.u_trim)
        self.u_trim = np.array(self.effectiveness.u_trim)
        self.Ts = self.params.ts
        self.wls_max_iter = self.params.wls_iterations_for(self.n)
        self.layout = {}
        self.state_names = []
        offset = 0
        for name, size, elems in _blocks(self.n, self.params.wls_warm_start):
            self.layout[name] = slice(offset, offset + size)
            self.state_names += [f"{name}.{e}" if e else name for e in elems]
            offset += size
        self.nxc = offset
        self.step, self.diag_names = self._build_step()
        self._init_fn = self._build_init()

    # ------------------------------------------------------------------ helpers
    def _split(self, xc):
        return {name: xc[sl] for name, sl in self.layout.items()}

    def _join(self, states: dict):
        missing = set(self.layout) - set(states)
        if missing:
            raise RuntimeError(f"controller state blocks not updated: {sorted(missing)}")
        return ca.vertcat(*[states[name] for name in self.layout])

    def _measure(self, xp):
        lay = self.plant_layout
        m_bg = dcm_from_quat(xp[lay.quaternion_bg])
        v_g = ca.mtimes(m_bg.T, xp[lay.velocity_body])
        m_flat = ca.vertcat(*[m_bg[i, j] for i in range(3) for j in range(3)])
        return ca.vertcat(xp[lay.omega_body], v_g, xp[lay.position_ned], m_flat), m_bg

    @staticmethod
    def _unflatten(m9):
        return ca.vertcat(*[ca.horzcat(m9[3 * i], m9[3 * i + 1], m9[3 * i + 2]) for i in range(3)])

    # ------------------------------------------------------------------ the step
    def _build_step(self):
        """Build the ``ctrl_step`` SX Function and the list of its diagnostic names.

        Notes
        -----
        It stays one function so that the blocks appear in the execution order of docs/model.md §M14, one
        symbolic pass from the sensor filters to the motor model, in one place.
        """
        p, n = self.params, self.n
        xc = ca.SX.sym("xc", self.nxc)
        xp = ca.SX.sym("x_plant", self.plant_layout.nx)
        sticks_in = ca.SX.sym("sticks", 4)
        sticks = clip(sticks_in, -1.0, 1.0)
        st = self._split(xc)
        nxt = {}

        # 3.1 sensor filters (outputs = y states, no feedthrough) and backward differences
        meas, _ = self._measure(xp)
        _, nxt["sf_y"], nxt["sf_yd"] = pt2_step(st["sf_y"], st["sf_yd"], meas, p.omega_sens, p.zeta_sens, p.ts)
        yf = st["sf_y"]
        om_f, v_f, s_f, m_f = yf[0:3], yf[3:6], yf[6:9], self._unflatten(yf[9:18])
        omd_f = discrete_derivative(om_f, st["om_prev"], p.ts)
        sdd_f = discrete_derivative(v_f, st["v_prev"], p.ts)
        nxt["om_prev"], nxt["v_prev"] = om_f, v_f

        # 3.2 position loop, 3.3 lean command
        nu_s, pos_next, _ = position_loop(p, sticks, s_f, v_f, sdd_f, st)
        nxt.update(pos_next)
        n_cmd = lean_command(p, nu_s, sdd_f, m_f)

        # 3.4 reference models
        n_ref, nd_ref, ndd_ref, lean_next = lean_reference(p, n_cmd, st)
        r_ref, rd_ref, psi_ref, yaw_next = yaw_reference(p, sticks[2], st)
        nu_z_ref, vert_next = vertical_reference(p, nu_s[2], st)
        n_d, nd_d, ndd_d, dly_next = attitude_delay(p, n_ref, nd_ref, ndd_ref, st)
        for dct in (lean_next, yaw_next, vert_next, dly_next):
            nxt.update(dct)

        # 3.5 body transformation (undelayed -> feed-forward, delayed -> errors), upset logic, yaw
        _, _, ndd_ff = lean_to_body(n_ref, nd_ref, ndd_ref, m_f, om_f, omd_f)
        n_bd, nd_bd, ndd_bd = lean_to_body(n_d, nd_d, ndd_d, m_f, om_f, omd_f)
        n_fl, nd_fl, ndd_fl, upset = upset_modification(n_bd, nd_bd, ndd_bd, p.eps)
        psi_meas = yaw_about_thrust_axis(m_f, p.eps)

        # 3.6-3.7 pseudo-control increments, 3.11 adaptive vertical weight
        dnu_att, e_psi = attitude_increment(
            p, ndd_ff, n_fl, nd_fl, ndd_fl, psi_ref, psi_meas, r_ref, rd_ref, om_f[2], omd_f[2]
        )
        dnu_4 = vertical_increment(nu_z_ref, sdd_f[2], n_fl[2], m_f[2, 2])
        dnu = ca.vertcat(dnu_att, dnu_4)
        dwz = delta_w_z(p, om_f, m_f)

        # 3.9 effectiveness, 3.10 WLS allocation
        x_ref = st["x_ref"]
        g1, g2 = g1_g2(self.effectiveness, x_ref, p.ts, p.u_min)
        dnu_tot = dnu + ca.mtimes(g2, st["du_prev"])
        thr01 = clip(0.5 * sticks[3] + 0.5, 0.0, 1.0)
        gamma = p.gamma * (1.0 - p.gamma_cut * clip((0.2 - thr01) / 0.1, 0.0, 1.0))
        w_v = ca.vertcat(p.w_v[0], p.w_v[1], p.w_v[2], p.w_v[3] + dwz)
        ones = ca.DM.ones(n)
        du, w_set, n_it, conv = wls_solve_sx(
            g1,
            dnu_tot,
            p.u_min - x_ref,
            p.u_max - x_ref,
            w_v,
            p.w_u,
            p.u_d * ones - x_ref,
            gamma,
            self.wls_max_iter,
            p.wls_lambda_tol,
            st["wls_w"] if p.wls_warm_start else None,
            p.wls_early_exit,
        )
        if p.wls_warm_start:
            nxt["wls_w"] = w_set  # the final working set starts the next allocation

        # 3.8 command, motor model, u0 synchronisation
        u_cmd = duty_command(p, du, u0_output(st))
        nxt.update(actuator_update(p, u_cmd, st))
        nxt["du_prev"] = du

        diag = {
            "delta_w_z": dwz,
            "wls_iterations": n_it,
            "wls_converged": conv,
            "gamma": gamma,
            "upset": upset,
            "psi_meas": psi_meas,
            "e_psi": e_psi,
        }
        for i in range(4):
            diag[f"dnu_{i + 1}"] = dnu[i]
        for i in range(4):
            diag[f"dnu_tot_{i + 1}"] = dnu_tot[i]
        for i in range(n):
            diag[f"du_{i + 1}"] = du[i]
        for i, c in enumerate("ned"):
            diag[f"nu_s_{c}"] = nu_s[i]
        for i, c in enumerate("ned"):
            diag[f"n_cmd_{c}"] = n_cmd[i]
        names = list(diag)
        fn = ca.Function(
            "ctrl_step",
            [xc, xp, sticks_in],
            [u_cmd, self._join(nxt), ca.vertcat(*[diag[k] for k in names])],
            ["xc", "x_plant", "sticks"],
            ["u_cmd", "xc_next", "diag"],
        )
        return fn, names

    # ------------------------------------------------------------------ initialisation
    def _build_init(self):
        p = self.params
        xp = ca.SX.sym("x_plant", self.plant_layout.nx)
        ut = ca.SX.sym("u_trim", self.n)
        meas, m_bg = self._measure(xp)
        zeros = {name: ca.SX.zeros(sl.stop - sl.start) for name, sl in self.layout.items()}
        st = dict(zeros)
        st["sf_y"] = meas
        st["om_prev"] = meas[0:3]
        st["v_prev"] = meas[3:6]
        st["s_ref"] = meas[6:9]
        st["pos_delay_y"] = ca.vertcat(meas[6:9], ca.SX.zeros(6))
        n_cmd = lean_command(p, ca.SX.zeros(3), ca.SX.zeros(3), m_bg)
        st["lean_y"] = n_cmd
        n_ref = n_cmd / ca.fmax(ca.norm_2(n_cmd), p.eps)
        st["att_delay_y"] = ca.vertcat(n_ref, ca.SX.zeros(6))
        st["psi_ref"] = yaw_about_thrust_axis(m_bg, p.eps)
        for name in ("x_ref", "u0_delay", "u0_y"):
            st[name] = ut
        return ca.Function("ctrl_init", [xp, ut], [self._join(st)], ["x_plant", "u_trim"], ["xc0"])

    def initial_state(self, x_plant, u_trim=None) -> np.ndarray:
        """Trim initialisation of the controller state (docs/model.md §M14).

        Sensor filters = true signals (derivative states 0, previous samples = current, so the
        backward differences start at 0); velocity reference 0; position reference and its delay
        = current position; lean reference model and attitude delays = current (tilt-limited) lean
        vector with zero derivatives; vertical reference 0; yaw-rate reference 0; yaw reference =
        measured yaw about the thrust axis; motor model, u0 delay and u0 filter = ``u_trim``;
        Delta u_prev = 0; with ``wls_warm_start``, the allocation working set ``wls_w`` empty (all free).

        Parameters
        ----------
        x_plant : (13+n,) array_like
            Plant state (:class:`relaxhover.plant.StateLayout`: body velocity FRD m/s, body rates FRD rad/s,
            quaternion q_bg, NED position m, rotor speeds rad/s).
        u_trim : float or (n,) array_like, optional
            Duty cycles in steady state; default ``self.u_trim``, the G1 scaling duty (the vehicle's
            hover-trim duty unless ``params.u_trim`` is set).

        Returns
        -------
        (nxc,) ndarray
            Controller state (order ``state_names``).

        Notes
        -----
        The initialisation assumes a steady start: the lean reference is the lean command for
        ``nu_s = 0`` and the vertical reference is 0, which equal the reference's ``n_cmd(t0)`` and
        ``nu_s,z(t0)`` in trim. Started away from trim (e.g. with a velocity, where the position
        loop's ``nu_s(t0) = -k_v V``), the loop goes through a short start-up transient.
        """
        x_plant = np.asarray(x_plant, dtype=float).reshape(-1)
        if x_plant.shape != (self.plant_layout.nx,):
            raise ValueError(f"x_plant must have {self.plant_layout.nx} entries, got {x_plant.shape[0]}")
        ut = self.u_trim if u_trim is None else np.broadcast_to(np.asarray(u_trim, dtype=float), (self.n,))
        return np.array(self._init_fn(x_plant, ut)).reshape(-1)

    def state_slice(self, name: str) -> slice:
        """Slice of a named block in the controller state (e.g. ``"x_ref"``)."""
        return self.layout[name]
