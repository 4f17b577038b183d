"""Exception types shared by the library and the CLI.

The CLI maps :class:`InputError` to exit code 2 with a one-line message and
:class:`SolverError` to exit code 1.
"""

__all__ = ["InputError", "SolverError"]


class InputError(ValueError):
    """Bad user input (vehicle file, option value, failure set). One-line message."""


class SolverError(RuntimeError):
    """A numerical solver did not converge or returned an infeasible point."""
