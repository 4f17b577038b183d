"""Own vehicle: a TOML vehicle file, its relaxed hover after a double failure and the passive controller on it.

The script copies the bundled vehicle file of ``minnie`` into a temporary folder, makes the vehicle 10 %
heavier, loads the new file with :func:`relaxhover.load_vehicle`, solves the relaxed-hover equilibrium after
the failure of motors 2 and 4 and flies the double-failure scenario (motors 2 and 4 fail at 1 s, Gamma =
0.0019 N m s/rad) with the passive INDI/WLS controller, for the new vehicle and for ``minnie``. It writes
``own_vehicle.png`` (altitude and spin rate against time) into the folder given as the first argument
(default: the current folder).

Run it with ``python examples/own_vehicle.py [OUT_DIR]``.
"""

import re
import sys
import tempfile
from importlib import resources
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import relaxhover as rh  # noqa: E402

DAMPING = 0.0019  # N m s/rad, the value of the "double" scenario (docs/model.md §M13)


def heavier_vehicle_file(folder: Path) -> Path:
    """Write ``minnie-heavier.toml`` into ``folder``: the bundled minnie file with 10 % more mass."""
    text = (resources.files("relaxhover") / "vehicles" / "minnie.toml").read_text()
    mass = float(re.search(r"^mass = ([0-9.eE+-]+)", text, flags=re.M).group(1))
    text = re.sub(r'^name = ".*"', 'name = "minnie-heavier"', text, count=1, flags=re.M)
    text = re.sub(r"^mass = [0-9.eE+-]+", f"mass = {1.1 * mass:.4g}", text, count=1, flags=re.M)
    path = folder / "minnie-heavier.toml"
    path.write_text(text)
    return path


def main(out: Path) -> None:
    """Solve, simulate and plot; write ``out/own_vehicle.png``."""
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        own = rh.load_vehicle(heavier_vehicle_file(Path(tmp)))  # validated when it is loaded
    fig, (ax_alt, ax_spin) = plt.subplots(2, 1, sharex=True, figsize=(7, 5.5))
    for veh, color in ((rh.load_vehicle("minnie"), "0.55"), (own, "C0")):
        eq = rh.solve_equilibrium(veh, failed=(2, 4), damping=DAMPING)
        if not eq.exists:
            sys.exit(f"{veh.name}: no relaxed hover after failures 2, 4 ({eq.reason})")
        res = rh.simulate(veh, scenario="double", duration=5.0)  # motors 2 and 4 fail at 1 s
        s = res.summary
        print(
            f"{veh.name} ({veh.mass:.3f} kg): relaxed hover spin {eq.spin_rate:.1f} rad/s, rotor speeds "
            f"{eq.rotor_speed.round(0)} rad/s, duty {eq.duty.round(3)}"
        )
        print(f"  passive controller: max altitude loss {s['max_altitude_loss']:.2f} m, lost: {s['lost']}")
        altitude = -(res.position_ned[:, 2] - res.position_ned[0, 2])  # NED z is down
        spin = np.linalg.norm(res.omega_body, axis=1)
        ax_alt.plot(res.t, altitude, color=color, label=f"{veh.name}, {veh.mass:.3f} kg")
        ax_spin.plot(res.t, spin, color=color, label=f"{veh.name}")
        ax_spin.axhline(eq.spin_rate, color=color, ls=":", lw=1.0)
    ax_alt.set_ylabel("altitude change [m]")
    ax_alt.set_title("passive controller, motors 2 and 4 fail at 1 s")
    ax_alt.legend(loc="lower left", fontsize="small")
    ax_spin.set_ylabel("spin rate |Omega| [rad/s]")
    ax_spin.set_xlabel("time [s]")
    ax_spin.legend(loc="lower right", fontsize="small", title="dotted: relaxed hover", title_fontsize="small")
    for ax in (ax_alt, ax_spin):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    path = out / "own_vehicle.png"
    fig.savefig(path, dpi=100)
    print(f"wrote {path}")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "."))
