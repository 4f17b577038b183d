"""Result files: atomic writes of ``.npz`` + ``meta.json`` and version stamps.

Every writer goes through a temporary file in the destination folder followed by
``os.replace``, so an interrupted run never leaves a partial or corrupted file.
CasADi objects are never pickled; npz files are loaded with ``allow_pickle=False``.
"""

from __future__ import annotations

import io
import json
import os
import platform
import tempfile
from pathlib import Path

import numpy as np

__all__ = [
    "check_writable",
    "atomic_write_bytes",
    "atomic_write_text",
    "save_npz",
    "load_npz",
    "write_json",
    "meta_path",
    "versions",
    "to_jsonable",
]


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def check_writable(path, option: str = "output") -> Path:
    """Check, before any work, that ``path`` (a file or a folder to be written) can be created.

    The nearest existing ancestor of ``path`` must be a folder in which a file can be created; this is
    tried for real (a temporary file is created and removed at once), so it also holds for root and for
    file systems such as ``/proc``. Nothing is left behind.

    Parameters
    ----------
    path : str or Path
        The output file or folder; missing parent folders are allowed (the writers create them).
    option : str
        Name of the option in the error message (e.g. ``"--out"``).

    Returns
    -------
    Path
        ``path`` as a Path.

    Raises
    ------
    InputError
        One line naming the option, the path and the reason.
    """
    from .errors import InputError

    path = Path(path)
    base = path.absolute()
    if base.exists() and not base.is_dir():
        base = base.parent
    while not base.exists():
        base = base.parent
    if not base.is_dir():
        raise InputError(f"{option} {path}: {base} is not a folder")
    try:
        fd, tmp = tempfile.mkstemp(prefix=".relaxhover-write-check.", dir=base)
    except OSError as exc:
        raise InputError(f"{option} {path}: cannot write in {base} ({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(tmp)
    return path


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temp file in the same folder, then rename).

    The file gets the permissions of a plainly created file (``0o666`` minus the umask), not the
    owner-only mode of the temporary file.

    Parameters
    ----------
    path : str or Path
        Destination file; missing parent folders are created.
    data : bytes
        File content.

    Returns
    -------
    Path
        ``path`` as a Path.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_write_text(path, text: str) -> Path:
    """Atomic text write (UTF-8).

    Parameters
    ----------
    path : str or Path
        Destination file; missing parent folders are created.
    text : str
        File content, encoded as UTF-8.

    Returns
    -------
    Path
        ``path`` as a Path.
    """
    return atomic_write_bytes(path, text.encode("utf-8"))


def to_jsonable(obj):
    """Convert NumPy scalars/arrays, tuples and Paths into JSON-serialisable values."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating | float):
        v = float(obj)
        return v if np.isfinite(v) else None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_json(path, data) -> Path:
    """Atomically write ``data`` as indented JSON (non-finite floats become null).

    Parameters
    ----------
    path : str or Path
        Destination file; missing parent folders are created.
    data : object
        JSON-serialisable after :func:`to_jsonable` (dicts, lists, numbers, strings, NumPy values, Paths).

    Returns
    -------
    Path
        ``path`` as a Path.
    """
    return atomic_write_text(path, json.dumps(to_jsonable(data), indent=2) + "\n")


def meta_path(npz_path) -> Path:
    """``run.npz`` -> ``run.meta.json`` (the metadata file that accompanies a result)."""
    p = Path(npz_path)
    return p.with_name(p.name[: -len(".npz")] + ".meta.json" if p.name.endswith(".npz") else p.name + ".meta.json")


def save_npz(path, arrays: dict, meta: dict | None = None) -> Path:
    """Atomically write ``arrays`` to ``path`` (.npz) and ``meta`` to the matching ``.meta.json``.

    The metadata is also embedded in the npz under the key ``meta_json`` (a string), so
    one file is enough to reload a result.

    Parameters
    ----------
    path : str or Path
        Destination ``.npz`` file; missing parent folders are created.
    arrays : dict of str -> array_like
        Arrays to store (no object arrays: files are read without pickles).
    meta : dict, optional
        Metadata, written to :func:`meta_path` of ``path`` and embedded under ``meta_json``; ``None`` writes
        neither.

    Returns
    -------
    Path
        ``path`` as a Path.
    """
    path = Path(path)
    payload = {k: np.asarray(v) for k, v in arrays.items()}
    if meta is not None:
        payload["meta_json"] = np.array(json.dumps(to_jsonable(meta)))
    buf = io.BytesIO()
    np.savez_compressed(buf, **payload)
    if meta is not None:
        write_json(meta_path(path), meta)
    atomic_write_bytes(path, buf.getvalue())
    return path


def load_npz(path) -> tuple[dict, dict]:
    """Load ``(arrays, meta)`` written by :func:`save_npz` (no pickles)."""
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files if k != "meta_json"}
        meta = json.loads(str(z["meta_json"])) if "meta_json" in z.files else {}
    return arrays, meta


def versions() -> dict:
    """Versions of relaxhover and its numerical dependencies, for meta.json."""
    import casadi
    import scipy

    from . import __version__

    out = {
        "relaxhover": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "casadi": casadi.__version__,
    }
    try:
        import control

        out["control"] = control.__version__
    except ImportError:  # pragma: no cover
        pass
    return out
