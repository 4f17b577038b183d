"""C code of the passive controller step: CasADi codegen, portability rewrites and the ``NAME_step`` wrapper.

The exported Function is the controller's own step Function ``ctrl_step(xc, x_plant, sticks)`` with the
plant-state argument reduced to the entries the step actually reads (``meas``, found from the structural
Jacobian sparsity, so it follows the controller if that changes). Every vehicle and controller parameter
is a literal constant of the SX graph, so the C file needs no parameter input.

CasADi's generated C is used as it is, with five mechanical rewrites that change no operation on
``double``:

* ``#include <math.h>`` becomes ``#include <tgmath.h>`` (C99 type-generic maths: ``sqrt`` on a ``double``
  is ``sqrt``, on a ``float`` ``sqrtf``), so a single-precision build calls the float functions;
* the few literals CasADi writes inside an expression (``2.*a``) are cast to ``casadi_real`` (exact for
  every literal it emits), so a single-precision build does no double arithmetic;
* parameters a generated function does not use get a ``(void)`` statement (``-Wextra -Werror`` clean);
* the calls of CasADi's ``casadi_copy`` helper (vector copies at the interfaces of nested Functions, e.g.
  the early-exit WLS iterations) are expanded into element-wise assignments and the helper is removed: its
  loops would otherwise be turned into ``memset``/``memcpy`` calls by an optimizing compiler, a libc
  dependency beyond ``math.h``;
* the generated file includes ``NAME.h`` first, which defines the scalar type ``NAME_real``.
"""

from __future__ import annotations

import keyword
import re
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import InputError

__all__ = [
    "ExportFunction",
    "export_function",
    "validate_prefix",
    "generate_core_source",
    "remaining_double_literals",
    "code_work_sizes",
]

_C_KEYWORDS = set(
    "auto break case char const continue default do double else enum extern float for goto if inline int "
    "long register restrict return short signed sizeof static struct switch typedef union unsigned void "
    "volatile while _Bool _Complex _Imaginary main".split()
)


def validate_prefix(prefix: str) -> str:
    """Check that ``prefix`` is a usable C identifier prefix (letters, digits, ``_``; at most 40 chars)."""
    if not isinstance(prefix, str) or not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]{0,39}", prefix):
        raise InputError(
            f"--prefix: {prefix!r} is not a C identifier (a letter, then letters, digits or _; at most 40)"
        )
    if prefix in _C_KEYWORDS or keyword.iskeyword(prefix) or prefix.lower().startswith("casadi"):
        raise InputError(f"--prefix: {prefix!r} is reserved, choose another name")
    if prefix.endswith("_"):
        raise InputError(f"--prefix: {prefix!r} must not end in '_'")
    return prefix


@dataclass(frozen=True, eq=False)
class ExportFunction:
    """The Function that is compiled to C, with its array layout.

    Attributes
    ----------
    function : casadi.Function
        ``NAME_eval(x_ctrl[nx], meas[nm], sticks[ns]) -> (u_cmd[nu], x_ctrl_next[nx], diag[nd])``.
    meas_index : (nm,) ndarray of int
        Plant-state indices (:class:`relaxhover.plant.StateLayout`) that form ``meas``, in order.
    nx, nm, ns, nu, nd : int
        Sizes of the controller state, measurement, sticks, command and diagnostics vectors.
    plant_nx : int
        Size of the full plant state the controller step takes.
    """

    function: ca.Function
    meas_index: np.ndarray
    nx: int
    nm: int
    ns: int
    nu: int
    nd: int
    plant_nx: int

    def work_sizes(self) -> dict:
        """CasADi work sizes of the Function: ``sz_arg``/``sz_res`` (pointers), ``sz_iw`` (ints), ``sz_w`` (reals).

        ``sz_w`` counts the real work registers of the Function and of the Functions it calls; the
        generated C keeps the scalars of each generated function as local variables, so the work array it
        asks for (:func:`code_work_sizes`) is smaller.
        """
        fn = self.function
        return {
            "sz_arg": int(fn.sz_arg()),
            "sz_res": int(fn.sz_res()),
            "sz_iw": int(fn.sz_iw()),
            "sz_w": int(fn.sz_w()),
        }


def export_function(controller, name: str) -> ExportFunction:
    """Wrap ``controller.step`` so that it takes ``meas`` (what it reads of the plant state) instead of it.

    Parameters
    ----------
    controller : object with ``step``
        ``step(xc, x_plant, sticks) -> (u_cmd, xc_next, diag)`` (:class:`relaxhover.control.PassiveController`).
    name : str
        Name of the resulting Function (the C symbol).

    Returns
    -------
    ExportFunction
        The composed Function evaluates exactly the operations of ``controller.step`` (the plant entries
        the step does not read are structural zeros that never enter an operation).
    """
    step = controller.step
    if step.n_in() != 3 or step.n_out() < 2:
        raise InputError("controller step must be (xc, x_plant, sticks) -> (u_cmd, xc_next[, diag])")
    nxp = int(step.nnz_in(1))
    cols: set[int] = set()
    for o in range(step.n_out()):
        cols |= set(int(c) for c in step.jac_sparsity(o, 1).get_col())
    meas_index = np.array(sorted(cols), dtype=int)
    sym = ca.SX.sym if step.is_a("SXFunction") else ca.MX.sym
    xc = sym("x_ctrl", int(step.nnz_in(0)))
    meas = sym("meas", int(meas_index.size))
    sticks = sym("sticks", int(step.nnz_in(2)))
    where = {int(j): i for i, j in enumerate(meas_index)}
    x_plant = ca.vertcat(*[meas[where[j]] if j in where else 0 for j in range(nxp)])
    outs = step(xc, x_plant, sticks)
    u, xn = outs[0], outs[1]
    diag = outs[2] if len(outs) > 2 else ca.DM.zeros(0, 1)
    fn = ca.Function(
        name,
        [xc, meas, sticks],
        [ca.densify(u), ca.densify(xn), ca.densify(diag)],
        ["x_ctrl", "meas", "sticks"],
        ["u_cmd", "x_ctrl_next", "diag"],
    )
    return ExportFunction(
        function=fn,
        meas_index=meas_index,
        nx=int(xc.numel()),
        nm=int(meas_index.size),
        ns=int(sticks.numel()),
        nu=int(fn.nnz_out(0)),
        nd=int(fn.nnz_out(2)),
        plant_nx=nxp,
    )


# ------------------------------------------------------------------------------------------- rewrites

_LIT = r"\d+\.\d*(?:e[-+]?\d+)?"
_LIT_LEFT = re.compile(rf"\(({_LIT})([*/+-])")
_LIT_RIGHT = re.compile(rf"([*/+-])({_LIT})\)")
_ASSIGN_LIT = re.compile(rf"^\s*a\d+=-?{_LIT};\s*$")
_INIT_ROW = re.compile(r"^\{?[-+0-9.e, ]+(?:\};?)?$")  # rows of a constant array initializer ("{0.};")
_FUNC_DEF = re.compile(r"^(?:static )?[A-Za-z_][\w \*]*?\b(\w+)\(([^()]*)\)\s*\{\s*$")


def _cast_literals(src: str) -> str:
    src = _LIT_LEFT.sub(r"((casadi_real)\1\2", src)
    return _LIT_RIGHT.sub(r"\1(casadi_real)\2)", src)


def remaining_double_literals(src: str) -> list[str]:
    """Lines of generated code with a floating literal used in arithmetic without a ``casadi_real`` cast.

    Assignments ``aN=<literal>;``, rows of constant initializers and literals in preprocessor lines or
    comments are conversions at compile time and are not reported. An empty list means a ``float``
    build does no double arithmetic.
    """
    bad = []
    in_body = False
    for line in src.splitlines():
        s = line.strip()
        if "casadi_f" in s and s.endswith("{"):
            in_body = True
        if not in_body or s.startswith(("#", "/*", "*")) or _ASSIGN_LIT.match(line) or _INIT_ROW.match(s):
            continue
        stripped = re.sub(rf"\(casadi_real\){_LIT}", "", s)
        if re.search(rf"(?<![\w.]){_LIT}", stripped):
            bad.append(s)
    return bad


def _void_unused_parameters(src: str) -> str:
    lines = src.split("\n")
    out: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        m = _FUNC_DEF.match(line)
        if not m:
            out.append(line)
            i += 1
            continue
        # body: up to the closing brace in column 0 (or a one-line body ending in "}")
        j = i + 1
        while j < len(lines) and not lines[j].startswith("}"):
            j += 1
        body = "\n".join(lines[i + 1 : j])
        names = []
        for par in m.group(2).split(","):
            par = par.strip()
            if not par or par == "void":
                continue
            pname = re.findall(r"\w+", par)[-1]
            if not re.search(rf"\b{pname}\b", body):
                names.append(pname)
        out.append(line)
        if names:
            out.append("  " + " ".join(f"(void){p};" for p in names))
        i += 1
    return "\n".join(out)


_COPY_CALL = re.compile(r"^(?P<ind>[ \t]*)casadi_copy\((?P<x>[^,;()]+(?:\[\d+\])?), (?P<n>\d+), (?P<y>[^,;()]+)\);$")
_COPY_DEF = re.compile(r"^void casadi_copy\(.*?^\}\n\n?", re.M | re.S)


def _inline_copies(src: str) -> str:
    """Expand ``casadi_copy(x, n, y);`` (n a literal) into assignments with the helper's semantics.

    ``casadi_copy`` writes ``y[0..n-1]`` from ``x``, or zeros when ``x`` is NULL, and does nothing when
    ``y`` is NULL. The helper's definition and prefix macro are removed; a call with a non-literal size
    is unexpected and an error.
    """
    out = []
    for line in src.split("\n"):
        m = _COPY_CALL.match(line)
        if not m:
            out.append(line)
            continue
        ind, x, n, y = m.group("ind"), m.group("x").strip(), int(m.group("n")), m.group("y").strip()
        out.append(f"{ind}if ({y}) {{")
        out.append(f"{ind}  if ({x}) {{")
        out += [f"{ind}    ({y})[{i}] = ({x})[{i}];" for i in range(n)]
        out.append(f"{ind}  }} else {{")
        out += [f"{ind}    ({y})[{i}] = 0;" for i in range(n)]
        out.append(f"{ind}  }}")
        out.append(f"{ind}}}")
    src = "\n".join(out)
    src = _COPY_DEF.sub("", src, count=1)
    src = re.sub(r"^#define casadi_copy CASADI_PREFIX\(copy\)\n", "", src, flags=re.M)
    if "casadi_copy" in src:
        raise RuntimeError("unexpected CasADi code: casadi_copy with a size that is not a literal")
    return src


def _one_line_bodies(src: str) -> str:
    # "void f(int mem) {\n}" and "... { return 3;}" -> keep; split "{ body }" on one line into three lines
    return re.sub(r"^([^\n]*\)) \{ ?([^\n{}]*?;) ?\}$", r"\1 {\n  \2\n}", src, flags=re.M)


def generate_core_source(fn: ca.Function, prefix: str, header: str) -> str:
    """CasADi C code of ``fn`` with the portability rewrites of this module (see the module docstring).

    Parameters
    ----------
    fn : casadi.Function
        The :func:`export_function` Function (its name is the C symbol of the evaluation routine).
    prefix : str
        Prefix of CasADi's internal symbols (``prefix_f0``, ``prefix_sq``, ...) and of ``prefix_real``.
    header : str
        File name of the header to include first (defines ``prefix_real``).

    Returns
    -------
    str
        C source text of ``prefix_core.c`` after the rewrites, with ``#include "header"`` first.

    Raises
    ------
    RuntimeError
        The generated code does not have the expected form (no ``math.h`` include, a libc or MEX call,
        a ``casadi_copy`` of non-literal size).
    """
    import os
    import tempfile

    opts = {
        "with_header": False,
        "casadi_real": f"{prefix}_real",
        "casadi_int": "int",
        "prefix": prefix,
        "with_export": False,
        "verbose": False,
    }
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{prefix}_core.c", opts)
        cg.add(fn)
        cg.generate(tmp + os.sep)
        with open(os.path.join(tmp, f"{prefix}_core.c")) as fh:
            src = fh.read()
    if "#include <math.h>" not in src:
        raise RuntimeError("unexpected CasADi code: no '#include <math.h>'")
    for forbidden in ("malloc", "free(", "printf", "#include <stdlib.h>", "#include <stdio.h>", "mexFunction"):
        if forbidden in src:
            raise RuntimeError(f"unexpected CasADi code: it uses {forbidden!r}")
    src = src.replace("#include <math.h>", "#include <tgmath.h>", 1)
    src = _cast_literals(src)
    src = _inline_copies(src)
    src = _one_line_bodies(src)
    src = _void_unused_parameters(src)
    first = src.find("#ifdef __cplusplus")
    inc = f'#include "{header}"\n\n'
    return src[:first] + inc + src[first:] if first >= 0 else inc + src


def code_work_sizes(src: str, name: str) -> dict:
    """Work sizes (``sz_arg``, ``sz_res``, ``sz_iw``, ``sz_w``) that the generated ``name_work`` reports.

    Parameters
    ----------
    src : str
        Generated C source (:func:`generate_core_source`).
    name : str
        Name of the generated Function (the C symbol prefix of ``name_work``).

    Returns
    -------
    dict
        ``sz_arg``, ``sz_res`` (pointers), ``sz_iw`` (integers) and ``sz_w`` (reals), int each.

    Raises
    ------
    RuntimeError
        ``name_work`` is missing or does not set one of the sizes.
    """
    i = src.find(f"int {name}_work(")
    if i < 0:
        raise RuntimeError(f"generated code has no {name}_work")
    body = src[i : src.find("}", i)]
    out = {}
    for key in ("sz_arg", "sz_res", "sz_iw", "sz_w"):
        m = re.search(rf"\*{key} = (\d+);", body)
        if m is None:
            raise RuntimeError(f"generated code: {name}_work does not set {key}")
        out[key] = int(m.group(1))
    return out
