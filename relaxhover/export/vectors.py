"""Test vectors of the exported controller: inputs and outputs of the Python step along a closed-loop run.

The plant states and stick inputs come from :func:`relaxhover.simulate.simulate`; the controller-state
sequence is re-computed by running the controller's step Function over the recorded inputs with
``mapaccum`` (one CasADi call). The re-run commands and diagnostics must equal the simulation's records
exactly, which proves the vectors are those of the simulated closed loop.

CSV layout (``test_vectors.csv``): one header line of column names, then one line per step ``k``::

    k, t, x_ctrl.<name> (NX), meas.<name> (NM), sticks.<name> (NS),
    u_cmd.<name> (NU), x_ctrl_next.<name> (NX), diag.<name> (ND)

values printed with 17 significant digits (``%.17g``, exact round trip of a double). ``x_ctrl`` of row
``k + 1`` equals ``x_ctrl_next`` of row ``k``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..errors import InputError

__all__ = ["TestVectors", "closed_loop_vectors", "plant_states", "write_vectors_csv", "read_vectors_csv"]


@dataclass(frozen=True, eq=False)
class TestVectors:
    """Per-step inputs and expected outputs of the controller step (rows = steps).

    Attributes
    ----------
    t : (N,) s
    x_ctrl, meas, sticks : (N, NX), (N, NM), (N, NS) inputs
    u_cmd, x_ctrl_next, diag : (N, NU), (N, NX), (N, ND) outputs of the Python step Function
    names : dict
        Element names per array (``"x_ctrl"``, ``"meas"``, ``"sticks"``, ``"u_cmd"``, ``"diag"``).
    meta : dict
        Scenario, gyro sign, plant rate and the deviation of the re-run from the simulation records.
    """

    t: np.ndarray
    x_ctrl: np.ndarray
    meas: np.ndarray
    sticks: np.ndarray
    u_cmd: np.ndarray
    x_ctrl_next: np.ndarray
    diag: np.ndarray
    names: dict
    meta: dict = field(default_factory=dict)

    @property
    def n_steps(self) -> int:
        """Number of steps (rows)."""
        return int(self.t.size)

    def columns(self) -> list[str]:
        """CSV column names."""
        cols = ["k", "t"]
        for key, names in (
            ("x_ctrl", self.names["x_ctrl"]),
            ("meas", self.names["meas"]),
            ("sticks", self.names["sticks"]),
            ("u_cmd", self.names["u_cmd"]),
            ("x_ctrl_next", self.names["x_ctrl"]),
            ("diag", self.names["diag"]),
        ):
            cols += [f"{key}.{n}" for n in names]
        return cols

    def table(self) -> np.ndarray:
        """(N, columns) array in CSV column order."""
        k = np.arange(self.n_steps, dtype=float)[:, None]
        parts = [k, self.t[:, None], self.x_ctrl, self.meas, self.sticks, self.u_cmd, self.x_ctrl_next, self.diag]
        return np.hstack(parts)


def plant_states(res) -> np.ndarray:
    """Full plant states ``(N, 13+n)`` (:class:`relaxhover.plant.StateLayout`) from a SimulationResult."""
    from ..plant import StateLayout

    n = res.motor_speed.shape[1]
    lay = StateLayout(n)
    x = np.empty((res.t.size, lay.nx))
    x[:, lay.velocity_body] = res.velocity_body
    x[:, lay.omega_body] = res.omega_body
    x[:, lay.quaternion_bg] = res.quaternion_bg
    x[:, lay.position_ned] = res.position_ned
    x[:, lay.rotor_speed] = res.motor_speed
    return x


def closed_loop_vectors(
    controller,
    vehicle,
    meas_index,
    *,
    steps: int = 2000,
    scenario="fig7",
    gyro_sign: str = "paper",
    plant_rate: float = 1200.0,
    names: dict | None = None,
) -> TestVectors:
    """Run ``scenario`` in closed loop and record ``steps`` controller steps as test vectors.

    Parameters
    ----------
    controller : PassiveController
        The exported controller (its parameters are passed to the simulation).
    vehicle : Vehicle or str
        The simulated vehicle (bundled name, file or object).
    meas_index : (NM,) int array
        Plant-state indices that form ``meas`` (see :func:`relaxhover.export.export_function`).
    steps : int
        Number of controller steps (>= 2); the run lasts ``(steps - 1) Ts``.
    scenario : str or Scenario
        Closed-loop scenario (see :func:`relaxhover.simulate.simulate`).
    gyro_sign : {"physical", "paper"}
        Gyroscopic sign of the plant.
    plant_rate : float
        Heun rate of the plant, Hz.
    names : dict, optional
        Element names that replace the derived ones, per array (keys as in :attr:`TestVectors.names`).

    Returns
    -------
    TestVectors
        Inputs and outputs of the ``steps`` controller steps, with the run's metadata.

    Raises
    ------
    RuntimeError
        If the re-run of the controller step does not reproduce the simulation's commands exactly.
    """
    from ..simulate import simulate
    from ..trim import hover_trim
    from ..vehicle import load_vehicle

    steps = int(steps)
    if steps < 2:
        raise InputError(f"test vectors need at least 2 steps, got {steps}")
    ts = float(controller.Ts)
    res = simulate(
        vehicle,
        scenario=scenario,
        duration=(steps - 1) * ts,
        gyro_sign=gyro_sign,
        plant_rate=plant_rate,
        controller_params=controller.params,
    )
    if res.t.size != steps:
        raise RuntimeError(f"simulation recorded {res.t.size} samples, expected {steps}")
    xp = plant_states(res)
    sticks = np.asarray(res.meta["sticks"]["values"], dtype=float)
    from ..scenarios import StickSchedule

    sticks = StickSchedule(np.asarray(res.meta["sticks"]["times"], dtype=float), sticks).at(res.t)
    veh = load_vehicle(vehicle)
    x0 = np.asarray(res.meta["x0"], dtype=float)
    xc0 = controller.initial_state(x0, hover_trim(veh).duty)

    step = controller.step
    run = step.mapaccum("vectors", steps, [0], [1])
    u, xcn, diag = run(ca.DM(xc0), ca.DM(xp.T), ca.DM(sticks.T))
    u, xcn, diag = (np.asarray(ca.densify(a)).T for a in (u, xcn, diag))
    dev_u = float(np.max(np.abs(u - res.duty_command)))
    dev_d = float(np.nanmax(np.abs(diag - res.controller_diag))) if diag.size else 0.0
    if dev_u != 0.0 or dev_d != 0.0:
        raise RuntimeError(
            f"the controller step does not reproduce the simulation (max |du| {dev_u:g}, |d diag| {dev_d:g})"
        )
    x_ctrl = np.vstack([xc0[None, :], xcn[:-1]])
    state_names = list(getattr(controller, "state_names", [str(i) for i in range(xc0.size)]))
    from ..plant import StateLayout

    lay_names = StateLayout(xp.shape[1] - 13).names
    all_names = {
        "x_ctrl": state_names,
        "meas": [lay_names[int(i)] for i in meas_index],
        "sticks": ["ch1_lateral", "ch2_pitch", "ch3_yaw", "ch4_throttle"][: sticks.shape[1]],
        "u_cmd": [f"u{i + 1}" for i in range(u.shape[1])],
        "diag": list(getattr(controller, "diag_names", [str(i) for i in range(diag.shape[1])])),
    }
    if names:
        all_names.update(names)
    return TestVectors(
        t=res.t,
        x_ctrl=x_ctrl,
        meas=xp[:, np.asarray(meas_index, dtype=int)],
        sticks=sticks,
        u_cmd=u,
        x_ctrl_next=xcn,
        diag=diag,
        names=all_names,
        meta={
            "scenario": res.meta.get("scenario"),
            "gyro_sign": gyro_sign,
            "plant_rate_hz": float(plant_rate),
            "steps": steps,
            "failures": res.meta["options"]["failures"],
            "rerun_max_abs_deviation": {"u_cmd": dev_u, "diag": dev_d},
        },
    )


def write_vectors_csv(path, vectors: TestVectors) -> None:
    """Write ``vectors`` as CSV (layout in the module docstring) to ``path``.

    Parameters
    ----------
    path : str or Path
        CSV file to write.
    vectors : TestVectors
        The test vectors.
    """
    np.savetxt(path, vectors.table(), fmt="%.17g", delimiter=",", header=",".join(vectors.columns()), comments="")


def read_vectors_csv(path) -> tuple[list[str], np.ndarray]:
    """Read a test-vector CSV: ``(column names, (N, columns) array)``."""
    with open(path) as fh:
        cols = fh.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if data.shape[1] != len(cols):
        raise InputError(f"{path}: {data.shape[1]} values per row for {len(cols)} columns")
    return cols, data
