"""The ``relaxhover`` console command (composition root).

Each subcommand lives in ``relaxhover/cli/<name>.py`` and provides ``register(subparsers)``;
the module's ``run(args)`` is a thin layer over a library function that returns a result
object. Errors: :class:`~relaxhover.errors.InputError` -> one line, exit 2;
:class:`~relaxhover.errors.SolverError` -> one line, exit 1.
"""

from __future__ import annotations

import argparse
import functools
import importlib
import importlib.util
import sys

from ..errors import InputError, SolverError
from .common import check_outputs

__all__ = ["main", "build_parser", "SUBCOMMANDS"]

SUBCOMMANDS = (
    "equilibrium",
    "simulate",
    "ocp",
    "gains",
    "stability",
    "report",
    "sweep",
    "export_controller",
    "spinup",
    "lqr_basin",
    "certify",
)


class OneLineParser(argparse.ArgumentParser):
    """ArgumentParser whose usage errors are one line on stderr and exit code 2."""

    def error(self, message):  # noqa: D401 - argparse API
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """Build the top-level parser with every installed subcommand."""
    from .. import __version__

    parser = OneLineParser(
        prog="relaxhover",
        allow_abbrev=False,
        description="Relaxed-hover equilibria, passive INDI/CA simulation and optimal benchmarks "
        "for multirotors that lose rotors (Beyer et al., EuroGNC 2022).",
    )
    parser.add_argument("--version", action="version", version=f"relaxhover {__version__}")
    # no abbreviations: `--fail` must not silently mean `--failed`
    sub = parser.add_subparsers(
        dest="command", metavar="COMMAND", parser_class=functools.partial(OneLineParser, allow_abbrev=False)
    )
    for name in SUBCOMMANDS:
        modname = f"{__name__}.{name}"
        if importlib.util.find_spec(modname) is None:
            continue
        importlib.import_module(modname).register(sub)
    return parser


def main(argv=None) -> int:
    """Entry point: parse ``argv`` and run the subcommand; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help(sys.stderr)
        return 2
    try:
        # every declared output path is checked before any work starts (one line, exit 2)
        check_outputs(args)
        return int(args.func(args) or 0)
    except InputError as exc:
        print(f"relaxhover {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except SolverError as exc:
        print(f"relaxhover {args.command}: solver failed: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"relaxhover {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader of stdout went away (e.g. `relaxhover equilibrium | head -3`): stop quietly, as Unix tools do
        _silence_stdout()
        return 0


def _silence_stdout() -> None:
    """Point stdout at /dev/null so that the interpreter's final flush does not raise again."""
    import os

    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass
    finally:
        os.close(devnull)
