"""Progress of a running report: time-stamped messages and one status line for the tasks still running.

A long task (an OCP solve) runs in a worker process and reports each IPOPT iteration through a status
file next to its result file (:func:`status_writer`, :func:`status_file`); the report's main process
reads the status files of the running tasks (:func:`read_status`) and shows them on one line
(:meth:`ReportProgress.status`): on a terminal the line is rewritten in place; otherwise (a log file,
CI) a plain line is printed at most every :data:`LOG_INTERVAL_S` seconds.
"""

from __future__ import annotations

import os
import shutil
import sys
import time
from pathlib import Path

__all__ = ["LOG_INTERVAL_S", "ReportProgress", "read_status", "status_file", "status_writer"]

#: Seconds between two status lines when stderr is not a terminal.
LOG_INTERVAL_S = 60.0
#: Seconds between two writes of a status file (IPOPT iterations may follow each other much faster).
WRITE_INTERVAL_S = 0.5


def status_file(result_path) -> Path:
    """Path of the status file of the task whose result goes to ``result_path`` (``<key>.status``)."""
    return Path(result_path).with_suffix(".status")


def status_writer(path, label: str):
    """Return a progress callback that keeps the latest message, prefixed by ``label``, in ``path``.

    The file is replaced atomically at most every :data:`WRITE_INTERVAL_S` seconds, so a reader never sees
    a partial line; the callback never raises (progress must not break a solve).

    Parameters
    ----------
    path : str or Path
        The status file (:func:`status_file`).
    label : str
        Prefix of every message (which task is reporting).

    Returns
    -------
    callable
        ``write(msg)``: keeps ``"label: msg"`` (whitespace collapsed to single spaces) in ``path``.
    """
    path = Path(path)
    last = [0.0]

    def write(msg: str):
        now = time.perf_counter()
        if now - last[0] < WRITE_INTERVAL_S:
            return
        last[0] = now
        tmp = path.with_name(path.name + ".tmp")
        try:
            tmp.write_text(f"{label}: {' '.join(str(msg).split())}")
            os.replace(tmp, path)
        except OSError:
            pass

    return write


def read_status(path) -> str:
    """Latest message in a status file, or an empty string if there is none (yet)."""
    try:
        return Path(path).read_text().strip()
    except OSError:
        return ""


class ReportProgress:
    """Time-stamped progress messages and an updating status line on stderr.

    Parameters
    ----------
    quiet : bool
        No output at all.
    stream : file-like, optional
        Where to write (default ``sys.stderr``); a terminal gets the status line rewritten in place.
    """

    def __init__(self, quiet: bool, stream=None):
        self.quiet = quiet
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.perf_counter()
        self._line = False
        self._last_log = self.t0

    def _stamp(self) -> str:
        return f"[{time.perf_counter() - self.t0:7.1f} s]"

    def _clear(self):
        if self._line:
            self.stream.write("\r" + " " * self._width() + "\r")
            self._line = False

    def _width(self) -> int:
        return max(40, shutil.get_terminal_size((120, 24)).columns - 1)

    def __call__(self, msg: str):
        """Print one time-stamped message line."""
        if self.quiet:
            return
        self._clear()
        print(f"{self._stamp()} {msg}", file=self.stream, flush=True)

    def status(self, parts: list[str]):
        """Show what the running tasks are doing (one entry per task) on one line.

        On a terminal the line is rewritten in place (cut to the terminal width); otherwise it is
        printed as a plain message at most every :data:`LOG_INTERVAL_S` seconds.
        """
        if self.quiet or not parts:
            return
        text = f"{self._stamp()} running: " + " | ".join(parts)
        if self.tty:
            w = self._width()
            self.stream.write("\r" + text[:w].ljust(w))
            self.stream.flush()
            self._line = True
        elif time.perf_counter() - self._last_log >= LOG_INTERVAL_S:
            self._last_log = time.perf_counter()
            print(text, file=self.stream, flush=True)
