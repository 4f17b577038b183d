"""Render functions of tools/docgen/pages/export.py on closed-form inputs."""

import pytest

from tools.docgen.pages.export import bench_value, m4f, m4f_verdict, replay_value, stack, text_size, unrolled_size

BENCH = """| build | us per step | share of the 2.5 ms period | text [bytes] | max deviation |
|---|---|---|---|---|
| gcc -O2 double | 1.07 | 0.043 % | 56262 | 0 (abs) |
| gcc -O3 float | 1.11 | 0.045 % | 54810 | 0.00016 (scaled) |
Stack frames (...): at most 13720 B in double and 8472 B in float for the whole call chain.
| best | 1 | 1.03e+04 | 61 (2 %) | 1.95e+05 | 1160 (46 %) |
| worst | 16 | 5.19e+04 | 309 (12 %) | 8.97e+05 | 5337 (213 %) |
"""


def test_m4f_rows_and_verdict():
    assert m4f(BENCH, "worst", "float") == (309.0, 12.0)
    assert m4f(BENCH, "best", "double") == (1160.0, 46.0)
    assert m4f_verdict(BENCH) == "the single-precision build fits the period, the double build overruns it"


def test_sizes_and_stack():
    assert text_size(BENCH) == "55-56 kB"
    assert stack(BENCH) == "13.7 kB in double and 8.5 kB in float"
    with pytest.raises(ValueError):
        bench_value(BENCH, r"WLS: (\d+) operations")


def test_replay_and_unrolled_size():
    def exp(text_d, text_f, line):
        chk = {r: {"size": {"text": t}, "replay": [line]} for r, t in (("double", text_d), ("float", text_f))}
        return {"check": chk}

    d = exp(
        57000, 55000, "x: 2000 steps replayed (float), max abs deviation 0.453, max scaled deviation 0.000156, 2 us"
    )
    assert replay_value(d, "float", "scaled") == 0.000156
    assert replay_value(d, "double", "abs") == 0.453
    u = exp(171000, 165000, "")
    assert unrolled_size(u, d).startswith("about 3 times larger (171 kB in double, 165 kB in float, against 57 kB")
