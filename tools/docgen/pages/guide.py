"""docs/user-guide.md and the README's prose: command-line output, and the values quoted from it.

Every block of command-line output in the user guide is the plain-text standard output of the command shown
above it, stored under ``docs/results/guide/``. The render drops what depends on the machine (the run-time
line of ``relaxhover simulate``, the solve time of ``relaxhover ocp``) and the temporary folder of the
output files, so a re-run renders the same text. ``docs/results/guide/hexa.toml`` is the hexarotor file that
the user guide lists (an input, not a result).
"""

from __future__ import annotations

import json
import re

from ..core import Fragment, Source

__all__ = [
    "SOURCES",
    "FRAGMENTS",
    "shown_command",
    "clean_output",
    "cli_block",
    "equilibrium_reading",
    "equilibrium_json",
    "ocp_loss",
    "failed_command_block",
    "report_lines",
    "api_block",
    "first_optimum_delay",
    "HEXA",
    "API_CODE",
]

#: The hexarotor vehicle file of the user guide (its TOML block is this file).
HEXA = "docs/results/guide/hexa.toml"

_EQ_234 = "relaxhover equilibrium --failed 2,3,4"
_EQ_24 = "relaxhover equilibrium --failed 2,4"
_SIM_FIG7 = "relaxhover simulate --scenario fig7 --gyro-sign paper --out {tmp}/fig7.npz --plot {tmp}/fig7.png"
_SIM_OWN = "relaxhover simulate --fail 2@1 --fail 4@1 --fail 3@2:0.2 --duration 8"
_GAINS = "relaxhover gains"
_STABILITY = "relaxhover stability --failed 2,4"
_OCP_PAPER = "relaxhover ocp --quick --gyro-sign paper --damping 0.0019 --out {tmp}/ocp_paper.npz"
_OCP_PHYSICAL = "relaxhover ocp --quick"
_HEXA_1 = f"relaxhover equilibrium --vehicle {HEXA} --failed 1"
_HEXA_135 = f"relaxhover equilibrium --vehicle {HEXA} --failed 1,3,5"
_HEXA_SIM = f"relaxhover simulate --vehicle {HEXA} --fail 1@0.5 --duration 3"

#: The Python example of the user guide; its output is rendered from the JSON of the same computations.
API_CODE = """\
import relaxhover as rh

veh = rh.load_vehicle("minnie")  # or a path to a TOML file
eq = rh.solve_equilibrium(veh, failed=(2, 4))  # Equilibrium
print(eq.exists, f"{eq.spin_rate:.2f} rad/s", eq.rotor_speed.round())
lin = rh.linearize(veh, eq)  # Linearization (python-control StateSpace in lin.sys)
print(lin.state_names)
print(lin.A.shape, lin.controllable_attitude)
res = rh.simulate(veh, scenario="double", duration=4.0)  # SimulationResult
print(type(res).__name__, f"{res.summary['max_altitude_loss']:.3f} m", res.summary["lost"])
"""
#: What the two middle lines of :data:`API_CODE` print: the state layout of the model, not a result.
_API_STATE_LINES = (
    "['p', 'q', 'r', 'xi1', 'xi2', 'w_rotor1', 'w_rotor2', 'w_rotor3', 'w_rotor4', 'v_down']\n(10, 10) True\n"
)


def _src(what: str, command: str, ext: str = "txt", quick: bool = True) -> Source:
    return Source(f"guide.{what}", f"docs/results/guide/{what}.{ext}", command, quick=quick)


SOURCES = [
    _src("eq_234", _EQ_234),
    _src("eq_24", _EQ_24),
    _src("eq_234_json", _EQ_234 + " --json", "json"),
    _src("sim_fig7", _SIM_FIG7),
    # quick=False: re-run by `python -m tools.docgen make`, not by the tests (their time budget)
    _src("sim_own", _SIM_OWN, quick=False),
    _src("gains", _GAINS, quick=False),
    _src("stability", _STABILITY, quick=False),
    _src("ocp_paper", _OCP_PAPER, quick=False),
    # fails by design (exit 1): its standard error and exit code are the output; slow (a pulse search)
    _src("ocp_physical", _OCP_PHYSICAL + ' 2>&1; echo "exit code $?"', quick=False),
    _src("hexa_eq_1", _HEXA_1),
    _src("hexa_eq_135", _HEXA_135),
    _src("hexa_sim", _HEXA_SIM, quick=False),
    _src("api_eq", _EQ_24 + " --json", "json"),
    _src("api_sim", "relaxhover simulate --scenario double --duration 4 --json", "json", quick=False),
]

_RUN_TIME = re.compile(r"^\s*run time .*\n?", re.M)  # relaxhover simulate: wall time and real-time factor
_SOLVE_TIME = re.compile(r", \d+\.\d+ s(?=;)")  # relaxhover ocp: the solve's wall time
_ABS_DIR = re.compile(r"(?<![\w.])/(?:[^\s/]+/)+(?=[^\s/]+)")  # the folder part of an absolute path


def shown_command(command: str) -> str:
    """The command as the reader types it: output files in the current folder, the hexarotor as ``hexa.toml``."""
    return command.replace("{tmp}/", "").replace(HEXA, "hexa.toml")


def clean_output(text: str) -> str:
    """Standard output without what depends on the machine: run times and temporary folders."""
    text = _RUN_TIME.sub("", text)
    text = _SOLVE_TIME.sub("", text)
    return _ABS_DIR.sub("", text)


def cli_block(*commands: str):
    """A render function: a code block with ``$ command`` and its cleaned output, for each command in turn."""

    def render(*outputs: str) -> str:
        parts = [f"$ {shown_command(c)}\n{clean_output(o).rstrip()}" for c, o in zip(commands, outputs, strict=True)]
        return "```\n" + "\n\n".join(parts) + "\n```"

    return render


def equilibrium_reading(d: dict) -> str:
    """The values of one ``relaxhover equilibrium --json`` answer with one rotor left, as a phrase."""
    (i,) = [k for k, w in enumerate(d["rotor_speed"]) if w > 0]
    return (
        f"{d['spin_rate']:.2f} rad/s (r = {d['omega_body'][2]:.2f} rad/s), its thrust axis tilted "
        f"{d['tilt_deg']:.1f} deg from the body z axis, rotor {i + 1} at {d['rotor_speed'][i]:.0f} rad/s and "
        f"{100 * d['duty'][i]:.1f} % duty, using {d['power']:.1f} W of aerodynamic power"
    )


def _short(x):
    if isinstance(x, float):
        return float(f"{x:.4g}")
    if isinstance(x, list):
        return [_short(v) for v in x]
    return x


def equilibrium_json(d: dict) -> str:
    """A ``relaxhover equilibrium --json`` answer with each list on one line and numbers to four digits."""
    body = ",\n".join(f"  {json.dumps(k)}: {json.dumps(_short(v))}" for k, v in d.items())
    return f"```\n$ {_EQ_234} --json\n{{\n{body}\n}}\n```"


def ocp_loss(text: str) -> str:
    """The loss with its accuracy from the summary line of ``relaxhover ocp``."""
    m = re.search(r"max altitude loss (\S+ \+- \S+ m|\S+ m)", text)
    if m is None:
        raise ValueError("no 'max altitude loss' in the output of relaxhover ocp")
    return m.group(1)


def failed_command_block(command: str):
    """A render function for a command that fails: its merged output, then ``$ echo $?`` and the code."""

    def render(text: str) -> str:
        lines = text.rstrip("\n").split("\n")
        m = re.fullmatch(r"exit code (\d+)", lines[-1])
        if m is None or m.group(1) == "0":
            raise ValueError(f"{command}: expected a failing command, got {lines[-1]!r}")
        out = clean_output("\n".join(lines[:-1]))
        return f"```\n$ {command}\n{out}\n$ echo $?\n{m.group(1)}\n```"

    return render


def report_lines(summary: dict) -> str:
    """The lines ``relaxhover report`` prints when it finishes (after its progress lines), from its summary."""
    from analysis.report.render import closing_lines

    out = closing_lines(summary)
    return "```\n$ relaxhover report --out rep\n...\n" + "\n".join(out) + "\n```"


def api_block(eq: dict, sim: dict) -> str:
    """:data:`API_CODE` and what it prints, from ``relaxhover equilibrium --json`` and ``simulate --json``."""
    import numpy as np

    s = sim["summary"]
    out = (
        f"{eq['exists']} {eq['spin_rate']:.2f} rad/s {np.array(eq['rotor_speed']).round()}\n"
        + _API_STATE_LINES
        + f"SimulationResult {s['max_altitude_loss']:.3f} m {s['lost']}\n"
    )
    return f"```python\n{API_CODE}```\n\n```\n{out}```"


def first_optimum_delay(summary: dict) -> str:
    """The smallest third-failure delay of the report's sweep from which an optimum is found (physical, brake)."""
    hi = summary["delay_sweep_modes"]["physical"]["brake"]["optimal_bracket"].get("optimum_from")
    if hi is None:
        raise ValueError("the report found no optimum after a delayed third failure with the physical sign")
    return f"{hi:g} s"


FRAGMENTS = [
    Fragment("guide.equilibrium_234", ("guide.eq_234",), cli_block(_EQ_234)),
    Fragment("guide.equilibrium_reading", ("guide.eq_234_json",), equilibrium_reading, inline=True),
    Fragment("guide.equilibrium_24", ("guide.eq_24",), cli_block(_EQ_24)),
    Fragment("guide.equilibrium_json", ("guide.eq_234_json",), equilibrium_json),
    Fragment("guide.simulate_fig7", ("guide.sim_fig7",), cli_block(_SIM_FIG7)),
    Fragment("guide.simulate_own", ("guide.sim_own",), cli_block(_SIM_OWN)),
    Fragment("guide.gains", ("guide.gains",), cli_block(_GAINS)),
    Fragment("guide.stability", ("guide.stability",), cli_block(_STABILITY)),
    Fragment("guide.ocp_paper", ("guide.ocp_paper",), cli_block(_OCP_PAPER)),
    Fragment("guide.ocp_paper_loss", ("guide.ocp_paper",), ocp_loss, inline=True),
    Fragment("guide.ocp_physical", ("guide.ocp_physical",), failed_command_block(_OCP_PHYSICAL)),
    Fragment("guide.report", ("report.summary",), report_lines),
    Fragment("guide.hexa_equilibria", ("guide.hexa_eq_1", "guide.hexa_eq_135"), cli_block(_HEXA_1, _HEXA_135)),
    Fragment("guide.hexa_simulate", ("guide.hexa_sim",), cli_block(_HEXA_SIM)),
    Fragment("guide.api", ("guide.api_eq", "guide.api_sim"), api_block),
    Fragment("guide.first_optimum_delay", ("report.summary",), first_optimum_delay, inline=True),
]
