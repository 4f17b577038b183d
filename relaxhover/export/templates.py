"""Build files and the example program of a controller export: Makefile, CMakeLists.txt, example_main.c.

``example_main`` replays ``test_vectors.csv`` through ``NAME_step_diag``: for every row it feeds the
recorded inputs, compares the outputs with the recorded ones and prints the largest deviation and the
CPU time per step. It exits 0 if every output matches to the tolerance (1e-12 absolute in double
precision; in single precision ``|c - e| <= tol (1 + max_k |e|)`` per output element, the scale being its
largest magnitude over the file, with the tolerance the export states), 1 if not, 2 if the file cannot
be read. It is the only part of the export that uses stdio, stdlib or time.h.
"""

from __future__ import annotations

__all__ = ["makefile", "cmakelists", "example_main"]


def makefile(prefix: str) -> str:
    """GNU Makefile: ``make`` (double), ``make REAL=float``, ``make check``, ``make clean``.

    Each precision builds into its own folder ``build-$(REAL)``, so ``make REAL=float check`` after ``make check``
    compiles and replays the single-precision build instead of reusing the double-precision objects.
    """
    P = prefix.upper()
    return f"""# Makefile of the exported controller {prefix} (GNU make).
#   make               build build-double/lib{prefix}.a and build-double/example_main
#   make REAL=float    the same in single precision, in build-float/
#   make check         replay test_vectors.csv through the C step of that precision (exit status 0 = all match)
CC ?= cc
REAL ?= double
CFLAGS ?= -std=c99 -O2 -Wall -Wextra -Werror
DEFS = -D{P}_REAL=$(REAL)
LDLIBS = -lm
BUILD = build-$(REAL)

all: $(BUILD)/lib{prefix}.a $(BUILD)/example_main

$(BUILD):
\tmkdir -p $@

$(BUILD)/{prefix}.o: {prefix}.c {prefix}.h | $(BUILD)
\t$(CC) $(CFLAGS) $(DEFS) -c {prefix}.c -o $@

$(BUILD)/lib{prefix}.a: $(BUILD)/{prefix}.o
\t$(AR) rcs $@ $^

$(BUILD)/example_main: example_main.c {prefix}.h $(BUILD)/lib{prefix}.a
\t$(CC) $(CFLAGS) $(DEFS) example_main.c $(BUILD)/lib{prefix}.a -o $@ $(LDLIBS)

check: $(BUILD)/example_main
\t./$(BUILD)/example_main test_vectors.csv

clean:
\trm -rf build-double build-float

.PHONY: all check clean
"""


def cmakelists(prefix: str) -> str:
    """CMake fragment: ``add_subdirectory(<export>)`` then ``target_link_libraries(app PRIVATE {prefix})``."""
    P = prefix.upper()
    return f"""# CMake fragment of the exported controller {prefix}.
# In a parent project:   add_subdirectory(path/to/this/folder)
#                        target_link_libraries(my_app PRIVATE {prefix})
# Single precision:      -D{P}_SINGLE=ON   (compiles with {P}_REAL=float, also for users of the target)
# Stand-alone:           cmake -S . -B build && cmake --build build && ./build/example_main test_vectors.csv
cmake_minimum_required(VERSION 3.10)
project({prefix} C)

option({P}_SINGLE "build {prefix} in single precision ({P}_REAL=float)" OFF)

add_library({prefix} STATIC {prefix}.c)
target_include_directories({prefix} PUBLIC ${{CMAKE_CURRENT_SOURCE_DIR}})
set_target_properties({prefix} PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
if({P}_SINGLE)
  target_compile_definitions({prefix} PUBLIC {P}_REAL=float)
endif()
find_library({P}_LIBM m)
if({P}_LIBM)
  target_link_libraries({prefix} PUBLIC ${{{P}_LIBM}})
endif()

if(CMAKE_SOURCE_DIR STREQUAL CMAKE_CURRENT_SOURCE_DIR)
  add_executable(example_main example_main.c)
  target_link_libraries(example_main PRIVATE {prefix})
  set_target_properties(example_main PROPERTIES C_STANDARD 99 C_EXTENSIONS OFF)
endif()
"""


def example_main(prefix: str, float_tol: float) -> str:
    """``example_main.c``: replay of ``test_vectors.csv`` (see the module docstring).

    Parameters
    ----------
    prefix : str
        C name prefix of the export.
    float_tol : float
        Default tolerance of the single-precision build on ``|c - e| / (1 + max_k |e|)`` per output
        element (dimensionless).

    Returns
    -------
    str
        C source of ``example_main.c``.

    Notes
    -----
    The function is one f-string template of the whole C program, which stays in one piece so that the
    C text reads as it is written.
    """
    P = prefix.upper()
    return f"""/* example_main.c -- replay test_vectors.csv through {prefix}_step_diag and compare the outputs.
 *
 * Usage: ./example_main [test_vectors.csv [tolerance]]
 * Each CSV row holds k, t, x_ctrl, meas, sticks and the expected u_cmd, x_ctrl_next, diag of the Python
 * controller step. Exit status 0: every output matches (double: |c - e| <= tol, default 1e-12; float:
 * |c - e| <= tol (1 + max_k |e|) with the largest magnitude of that output over the file, default
 * {float_tol:g}); 1: a mismatch; 2: unreadable file.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "{prefix}.h"

#define NCOL (2 + 2 * {P}_NX + {P}_NM + {P}_NS + {P}_NU + {P}_ND)
#define NIN (2 + {P}_NX + {P}_NM + {P}_NS)
#define NOUT ({P}_NU + {P}_NX + {P}_ND)

static double scale[NOUT + 1]; /* 1 + largest |expected output| over the file, per output */

static int read_row(FILE* f, double* v) {{
  int i, c;
  for (i = 0; i < NCOL; ++i) {{
    if (fscanf(f, " %lf", &v[i]) != 1) return i == 0 ? 0 : -1;
    c = fgetc(f);
    if (c != ',' && c != '\\n' && c != '\\r' && c != EOF) return -1;
    if (c == '\\r') (void)fgetc(f);
    if ((c == '\\n' || c == '\\r' || c == EOF) && i != NCOL - 1) return -1;
  }}
  return 1;
}}

static double compare(const {prefix}_real* c, const double* e, int n, const double* sc, double* rel) {{
  double worst = 0.0;
  int i;
  for (i = 0; i < n; ++i) {{
    double d = fabs((double)c[i] - e[i]);
    double r = d / sc[i];
    if (d > worst) worst = d;
    if (r > *rel) *rel = r;
  }}
  return worst;
}}

int main(int argc, char** argv) {{
  const char* path = argc > 1 ? argv[1] : "test_vectors.csv";
  const int single = sizeof({prefix}_real) < sizeof(double);
  const double tol = argc > 2 ? atof(argv[2]) : (single ? {float_tol!r} : 1e-12);
  static double row[NCOL];
  {prefix}_real xc[{P}_NX], meas[{P}_NM], sticks[{P}_NS], u[{P}_NU], xn[{P}_NX], diag[{P}_ND + 1];
  double dmax = 0.0, rmax = 0.0, cpu = 0.0;
  long rows = 0;
  int i, status;
  FILE* f = fopen(path, "r");
  if (!f) {{
    fprintf(stderr, "example_main: cannot open %s\\n", path);
    return 2;
  }}
  for (i = 0; i < NOUT; ++i) scale[i] = 1.0;
  while ((i = fgetc(f)) != EOF && i != '\\n') {{
  }} /* header line */
  while ((status = read_row(f, row)) == 1) {{ /* pass 1: scales of the outputs */
    for (i = 0; i < NOUT; ++i)
      if (1.0 + fabs(row[NIN + i]) > scale[i]) scale[i] = 1.0 + fabs(row[NIN + i]);
  }}
  rewind(f);
  while ((i = fgetc(f)) != EOF && i != '\\n') {{
  }}
  while ((status = read_row(f, row)) == 1) {{ /* pass 2: replay */
    const double* p = row + 2;
    clock_t c0;
    for (i = 0; i < {P}_NX; ++i) xc[i] = ({prefix}_real)p[i];
    p += {P}_NX;
    for (i = 0; i < {P}_NM; ++i) meas[i] = ({prefix}_real)p[i];
    p += {P}_NM;
    for (i = 0; i < {P}_NS; ++i) sticks[i] = ({prefix}_real)p[i];
    p += {P}_NS;
    c0 = clock();
    {prefix}_step_diag(xc, meas, sticks, u, xn, diag);
    cpu += (double)(clock() - c0) / CLOCKS_PER_SEC;
    {{
      double d = compare(u, p, {P}_NU, scale, &rmax);
      if (d > dmax) dmax = d;
      p += {P}_NU;
      d = compare(xn, p, {P}_NX, scale + {P}_NU, &rmax);
      if (d > dmax) dmax = d;
      p += {P}_NX;
      d = compare(diag, p, {P}_ND, scale + {P}_NU + {P}_NX, &rmax);
      if (d > dmax) dmax = d;
    }}
    ++rows;
  }}
  fclose(f);
  if (status < 0 || rows == 0) {{
    fprintf(stderr, "example_main: %s: malformed row %ld (expected %d values per row)\\n", path, rows + 1, NCOL);
    return 2;
  }}
  printf("{prefix}: %ld steps replayed (%s), max abs deviation %.3g, max scaled deviation %.3g, %.2f us/step\\n",
         rows, single ? "float" : "double", dmax, rmax, 1e6 * cpu / (double)rows);
  if (single ? rmax > tol : dmax > tol) {{
    printf("{prefix}: MISMATCH (tolerance %g)\\n", tol);
    return 1;
  }}
  printf("{prefix}: all outputs match (tolerance %g)\\n", tol);
  return 0;
}}
"""
