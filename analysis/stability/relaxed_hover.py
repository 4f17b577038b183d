"""Stability of the passive closed loop (controller + plant) at the relaxed hover, and over one parameter.

:func:`analyse` reaches the steady relaxed hover of the sampled closed loop
(:class:`analysis.stability.closed_loop_model.ClosedLoopModel`) by simulation, from the hover through the failures
(the paper's Fig. 7 sequence) or from the orbit of a neighbouring design, computes the Floquet
multipliers of one revolution (:func:`analysis.stability.floquet.floquet`) and confirms the dominant one by
simulation (:func:`analysis.stability.floquet.confirm_by_simulation`). :func:`sweep` continues that analysis over
one controller parameter, the damping Gamma or a gain scale (:data:`SWEEP_PARAMETERS`,
:func:`apply_parameter`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from analysis.stability.closed_loop_model import GAMMA_DEFAULT, ClosedLoopModel
from analysis.stability.floquet import confirm_by_simulation, floquet, refine_orbit
from relaxhover.control import ControllerParams
from relaxhover.errors import InputError, SolverError

__all__ = ["SWEEP_PARAMETERS", "analyse", "apply_parameter", "sweep"]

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
        Rotational damping Gamma, N m s/rad.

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

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle.
    failed : tuple of int
        1-based failed motors.
    gyro_sign : {"physical", "paper"}
        Gyroscopic sign of the plant.
    damping : float, optional
        Rotational damping Gamma, N m s/rad (all three body axes); default :data:`GAMMA_DEFAULT`.
    params : ControllerParams, optional
        Controller parameters (default paper Table 2).
    plant_rate : float
        Heun rate of the plant, Hz.
    z_start : (nz,) array_like, optional
        Start state (controller then plant), e.g. a neighbouring design's orbit; default from the hover.
    settle : float
        Settling run, s: after the last failure (from the hover) or from ``z_start`` when it does not
        refine.
    confirm : bool
        Confirm the dominant multiplier by simulation (:func:`confirm_by_simulation`).
    parameter : dict, optional
        The swept/changed parameter, recorded in the result.

    Returns
    -------
    result : FloquetResult
        The Floquet analysis (``stable`` False also for a persistent oscillation, ``limit_cycle_ptp``).
    model : ClosedLoopModel
        The closed-loop model it was computed on.

    Raises
    ------
    SolverError
        No spinning relaxed hover is reached.
    """
    damping = GAMMA_DEFAULT if damping is None else float(damping)
    model = ClosedLoopModel(vehicle, failed, gyro_sign, damping, params, plant_rate)
    if z_start is None:
        z0 = model.from_hover(settle=settle)
        if not model.is_spinning(z0):
            other = "paper" if gyro_sign == "physical" else "physical"
            z_other = ClosedLoopModel(vehicle, failed, other, damping, params, plant_rate).from_hover(settle=settle)
            if model.is_spinning(z_other):
                z0 = model.simulate(z_other, int(round(settle / model.ts)))[-1]
    else:
        ref = refine_orbit(model, z_start)
        z0 = ref[0] if ref else model.simulate(np.asarray(z_start, dtype=float), int(round(settle / model.ts)))[-1]
    if not model.is_spinning(z0):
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

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle.
    param : str
        One of :data:`SWEEP_PARAMETERS` (see :func:`apply_parameter`).
    values : array_like of float
        Values of the parameter (its SI unit; scales dimensionless).
    failed : tuple of int
        1-based failed motors.
    gyro_sign : {"physical", "paper"}
        Gyroscopic sign of the plant.
    damping : float, optional
        Nominal rotational damping Gamma, N m s/rad; default :data:`GAMMA_DEFAULT`.
    params : ControllerParams, optional
        Nominal controller parameters (default paper Table 2).
    plant_rate : float
        Heun rate of the plant, Hz.
    settle : float
        Settling run from the start orbit when it does not refine, s.

    Returns
    -------
    dict
        ``parameter``, ``values`` and per value (arrays in the order of ``values``) ``spectral_radius``,
        ``spin_rate`` (rad/s), ``periodicity_residual``, ``refined``, ``stable``, ``limit_cycle_ptp``
        (rad/s) and ``diverged``; ``nominal_value``, ``failed``, ``nominal_spectral_radius``, ``gyro_sign``,
        ``damping``.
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
