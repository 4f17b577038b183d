"""Argument helpers shared by the subcommands (vehicle, gyro sign, damping, motor lists)."""

from __future__ import annotations

import json
import sys

from ..errors import InputError

__all__ = [
    "add_vehicle_args",
    "vehicle_from_args",
    "parse_motor_list",
    "parse_damping",
    "print_json",
    "load_state",
]


def add_vehicle_args(p, *, damping=True, gyro=True, scenarios=False):
    """Add ``--vehicle``, ``--damping`` and ``--gyro-sign`` to parser ``p``.

    Parameters
    ----------
    p : argparse.ArgumentParser
    damping, gyro : bool
        Add ``--damping`` / ``--gyro-sign``.
    scenarios : bool
        The command has scenarios that may set a damping (the help of ``--damping`` says so).
    """
    p.add_argument(
        "--vehicle",
        default="minnie",
        metavar="V",
        help="bundled vehicle name or path to a vehicle TOML file (default: minnie)",
    )
    if damping:
        p.add_argument(
            "--damping",
            default=None,
            metavar="G",
            help="rotational damping Gamma in N m s/rad: one value for all axes or Gx,Gy,Gz "
            + (
                "(default: the scenario's where it sets one, else the vehicle file's)"
                if scenarios
                else "(default: the vehicle file's)"
            ),
        )
    if gyro:
        p.add_argument(
            "--gyro-sign",
            choices=("physical", "paper"),
            default="physical",
            help="rotor gyroscopic moment: physical (-Omega x h, default) or paper (+Omega x h, "
            "reproduces the published figures)",
        )


def parse_damping(text):
    """``"0.002"`` or ``"1e-3,1e-3,2e-3"`` -> list of floats (N m s/rad); None stays None."""
    if text is None:
        return None
    try:
        vals = [float(t) for t in str(text).split(",")]
    except ValueError:
        raise InputError(f"--damping: expected one or three numbers, got {text!r}") from None
    if len(vals) not in (1, 3) or any(not (v >= 0) or v == float("inf") for v in vals):
        raise InputError(f"--damping: expected one or three non-negative numbers, got {text!r}")
    return vals


def vehicle_from_args(args):
    """Load the vehicle named by ``args.vehicle`` with ``args.damping`` applied."""
    from ..vehicle import load_vehicle

    veh = load_vehicle(args.vehicle)
    damping = parse_damping(getattr(args, "damping", None))
    if damping is not None:
        veh = veh.with_damping(damping)
    return veh


def parse_motor_list(text, n_rotors: int, option="--failed") -> tuple[int, ...]:
    """Parse ``"2,3,4"`` into sorted 1-based motor numbers, validated against ``n_rotors``.

    An empty string means no motor. Unknown or duplicate numbers raise InputError.
    """
    if text is None:
        return ()
    text = str(text).strip()
    if not text:
        return ()
    out = []
    for tok in text.split(","):
        tok = tok.strip()
        try:
            m = int(tok)
        except ValueError:
            raise InputError(f"{option}: {tok!r} is not a motor number") from None
        if not 1 <= m <= n_rotors:
            raise InputError(f"{option}: unknown motor {m} (the vehicle has motors 1..{n_rotors})")
        if m in out:
            raise InputError(f"{option}: motor {m} given twice")
        out.append(m)
    return tuple(sorted(out))


def print_json(obj, stream=None):
    """Print a JSON document (NumPy values converted, non-finite -> null)."""
    from ..io import to_jsonable

    print(json.dumps(to_jsonable(obj), indent=2), file=stream or sys.stdout)


def load_state(path, option="--x0"):
    """Read a state vector from ``.npy`` or ``.npz`` (key ``state``); one-line InputError if it cannot be read.

    Parameters
    ----------
    path : str or Path
        The file; a 2-D array gives its first row.
    option : str
        The option named in the error message.
    """
    import numpy as np

    try:
        if str(path).endswith(".npz"):
            with np.load(path, allow_pickle=False) as z:
                if "state" not in z.files:
                    raise InputError(f"{option} {path}: no array 'state' in the file")
                arr = z["state"]
        else:
            arr = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise InputError(f"{option} {path}: cannot read: {exc}") from None
    arr = np.asarray(arr, dtype=float)
    return arr[0] if arr.ndim == 2 else arr
