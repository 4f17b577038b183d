"""Optimum after a delayed third failure: the IPOPT benchmark from the passive controller's state.

The paper's Fig. 7 scenario (motors 2 and 4 fail at 1 s, motor 3 at 2 s, Gamma = 0.0019 N m s/rad) with the
paper gyro sign: the passive INDI/WLS controller flies it once; its plant state at the third failure is the
initial state of the optimal-control problem (:func:`ocp.solve_triple_failure` on the quick grid), which
finds the best duty of the one remaining rotor, as ``relaxhover ocp --x0`` and the report do. The optimum is
used only if the library reports it converged and its fine re-simulation passed; otherwise the script
prints the solver's reason and exits with status 1. It writes ``optimum_delayed_failure.png`` (altitude of
both responses, duty of rotor 1) into the folder given as the first argument (default: the current folder).

Run it with ``python examples/optimum_delayed_failure.py [OUT_DIR]``.
"""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import ocp  # noqa: E402
import relaxhover as rh  # noqa: E402

GYRO_SIGN = "paper"
DAMPING = 0.0019  # N m s/rad, the fig7 scenario's value
T_THIRD = 2.0  # s, motor 3 fails (fig7: motors 2 and 4 at 1 s)


def state_at(res: rh.SimulationResult, time: float) -> np.ndarray:
    """Return the plant state of a simulation result at its recorded instant nearest ``time``."""
    i = int(np.argmin(np.abs(res.t - time)))
    lay = rh.StateLayout(res.motor_speed.shape[1])
    x = np.zeros(lay.nx)
    x[lay.velocity_body] = res.velocity_body[i]
    x[lay.omega_body] = res.omega_body[i]
    q = res.quaternion_bg[i]
    x[lay.quaternion_bg] = q / np.linalg.norm(q)  # unit quaternion (integration keeps it only nearly so)
    x[lay.position_ned] = res.position_ned[i]
    x[lay.rotor_speed] = res.motor_speed[i]
    return x


def main(out: Path) -> int:
    """Run the passive controller, solve the optimum from its state at the third failure, plot both."""
    out.mkdir(parents=True, exist_ok=True)
    veh = rh.load_vehicle("minnie")
    passive = rh.simulate(veh, scenario="fig7", gyro_sign=GYRO_SIGN, damping=DAMPING)
    s = passive.summary
    print(f"passive INDI/WLS, fig7: max altitude loss {s['max_altitude_loss']:.2f} m, lost: {s['lost']}")
    x0 = state_at(passive, T_THIRD)
    spin0 = np.linalg.norm(x0[rh.StateLayout(veh.n_rotors).omega_body])
    print(f"state at the third failure (t = {T_THIRD:g} s): |Omega| = {spin0:.1f} rad/s")
    try:
        opt = ocp.solve_triple_failure(
            veh, failed=(2, 3, 4), gyro_sign=GYRO_SIGN, damping=DAMPING, x0=x0, quick=True, time_budget=600
        )
    except ocp.OcpSolverError as exc:  # no optimum: the library says why, never a number
        print(f"no optimum: {exc}", file=sys.stderr)
        return 1
    m = opt.meta
    if not (opt.converged and m["passed"]):  # solve_triple_failure raises instead; checked here all the same
        print(f"no optimum: status {m['status']}, re-simulation passed: {m['passed']}", file=sys.stderr)
        return 1
    print(
        f"optimum (IPOPT, quick grid): {m['status']} in {m['iterations_total']} iterations, strategy "
        f"{m['initialization']['strategy']}, {m['intervals']} intervals, re-simulation passed"
    )
    print(f"  max altitude loss after the third failure: {m['accuracy']['loss_text']}")

    # the passive loss after the third failure, measured like the optimum's: from the altitude at T_THIRD
    z = passive.position_ned[:, 2]
    after = passive.t >= T_THIRD
    print(f"  passive controller after the third failure: {np.max(z[after] - z[after][0]):.2f} m")
    lay = opt.layout
    z_opt = opt.state[:, lay.position_ned.start + 2]
    fig, (ax_alt, ax_duty) = plt.subplots(2, 1, sharex=True, figsize=(7, 5.5))
    ax_alt.plot(passive.t, -(z - z[0]), color="0.4", label="passive INDI/WLS")
    ax_alt.plot(T_THIRD + opt.t, -(z_opt - z[0]), color="C1", label="optimum from the state at 2 s")
    ax_alt.axvline(T_THIRD, color="0.7", lw=0.8, ls="--")
    ax_alt.set_ylabel("altitude change [m]")
    ax_alt.set_title(f"fig7 scenario, {GYRO_SIGN} gyro sign: motors 2, 4 fail at 1 s, motor 3 at 2 s")
    ax_alt.legend(loc="lower left", fontsize="small")
    ax_duty.plot(passive.t, passive.duty_applied[:, 0], color="0.4", lw=0.8, label="passive")
    ax_duty.step(T_THIRD + opt.t[:-1], opt.duty[:, 0], where="post", color="C1", lw=0.8, label="optimum")
    ax_duty.set_ylabel("duty of rotor 1")
    ax_duty.set_xlabel("time [s]")
    ax_duty.legend(loc="lower left", fontsize="small")
    for ax in (ax_alt, ax_duty):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    path = out / "optimum_delayed_failure.png"
    fig.savefig(path, dpi=100)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1] if len(sys.argv) > 1 else ".")))
