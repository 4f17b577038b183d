"""Argument helpers shared by the subcommands (vehicle, gyro sign, damping, motor lists, outputs, compilation).

The command-line grammar (docs/reference/cli.md) in one place: :func:`add_outputs` declares a command's
output options and :func:`check_outputs` applies the one overwrite rule to them before any work starts;
:func:`add_jit` is the one compilation switch.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

from ..errors import InputError

__all__ = [
    "add_vehicle_args",
    "vehicle_from_args",
    "parse_motor_list",
    "parse_damping",
    "print_json",
    "load_state",
    "OUTPUT_KINDS",
    "add_outputs",
    "check_outputs",
    "add_jit",
    "staged_folder",
]

#: Kinds of output option: ``file`` (one file, refused if it exists unless ``--force``), ``dir`` (a folder,
#: refused if it is not empty unless ``--force``) and ``cache`` (a folder the command reuses: its own cache).
OUTPUT_KINDS = ("file", "dir", "cache")


def add_outputs(p, force_help="replace an existing output (default: refuse)", force=True, **kinds):
    """Declare the output options of parser ``p`` and add ``--force`` where an output can be refused.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The subcommand's parser.
    force_help : str
        Help text of ``--force``.
    force : bool
        Add ``--force`` (False where the command adds its own).
    **kinds : str
        Option destination -> kind of :data:`OUTPUT_KINDS`, e.g. ``out="file", plot="file"``. The options
        themselves are added by the command (their help says what is written).
    """
    bad = {k: v for k, v in kinds.items() if v not in OUTPUT_KINDS}
    if bad:
        raise ValueError(f"unknown output kinds {bad}")
    p.set_defaults(outputs=dict(kinds))
    if force and any(v != "cache" for v in kinds.values()):
        p.add_argument("--force", action="store_true", help=force_help)


def check_outputs(args) -> None:
    """Check the declared outputs of ``args`` (:func:`add_outputs`) before any work: writable, overwrite rule.

    Raises
    ------
    InputError
        An output cannot be created (:func:`relaxhover.io.check_writable`); an output file exists, or an output
        folder is not empty, and ``--force`` was not given; or a file is where a folder is expected (or the
        reverse).
    """
    from pathlib import Path

    from ..io import check_writable

    force = bool(getattr(args, "force", False))
    for name, kind in getattr(args, "outputs", {}).items():
        value = getattr(args, name, None)
        if not value:
            continue
        opt, path = "--" + name.replace("_", "-"), Path(value)
        check_writable(path, opt)
        if kind == "file":
            if path.is_dir():
                raise InputError(f"{opt} {path}: is a folder, a file name is expected")
            if path.exists() and not force:
                raise InputError(f"{opt} {path}: exists (--force replaces it)")
        else:
            if path.exists() and not path.is_dir():
                raise InputError(f"{opt} {path}: exists and is not a folder")
            if kind == "dir" and path.is_dir() and any(path.iterdir()) and not force:
                raise InputError(f"{opt} {path}: folder is not empty (--force replaces what it holds)")


def add_jit(p) -> None:
    """Add the compilation switch ``--jit`` / ``--no-jit`` (default on; dest ``jit``)."""
    import argparse

    p.add_argument(
        "--jit",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="compile the CasADi functions with gcc, cached on disk (default); --no-jit runs CasADi's virtual "
        "machine (also the fallback, with a warning, where gcc fails)",
    )


def add_vehicle_args(p, *, damping=True, gyro=True, scenarios=False):
    """Add ``--vehicle``, ``--damping`` and ``--gyro-sign`` to parser ``p``.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The subcommand's parser.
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

    Parameters
    ----------
    text : str or None
        Comma-separated 1-based motor numbers; None or empty means none.
    n_rotors : int
        Number of rotors of the vehicle (valid motors are 1..n_rotors).
    option : str, default "--failed"
        The option named in the error message.

    Returns
    -------
    tuple of int
        The motor numbers, sorted.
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
    """Print a JSON document (NumPy values converted, non-finite -> null).

    Parameters
    ----------
    obj : object
        JSON-serialisable after :func:`relaxhover.io.to_jsonable`.
    stream : file-like, optional
        Where to print (default ``sys.stdout``); indented by 2.
    """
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

    Returns
    -------
    ndarray
        The state vector (float; the first row of a 2-D array).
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


@contextlib.contextmanager
def staged_folder(out, prefix: str):
    """Write a command's files into a temporary folder inside ``out``, moved into ``out`` when all succeeded.

    Parameters
    ----------
    out : str or pathlib.Path
        The output folder (created; checked before the run by :func:`check_outputs`).
    prefix : str
        Name prefix of the temporary folder (hidden: starts with a dot).

    Yields
    ------
    pathlib.Path
        The temporary folder. On success its files replace those of the same name in ``out``; it is removed
        in every case, so a failed run leaves no partial output.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=prefix, dir=out))
    try:
        yield tmp
        for f in sorted(tmp.iterdir()):
            os.replace(f, out / f.name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
