"""The plotting convention of the three packages: plot functions take ax=/axes= and return it; writers avoid pyplot."""

import inspect

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.figure import Figure

import analysis.plots
import ocp.plot
import relaxhover.plotting
from relaxhover.plotting import png_bytes, save_png

MODULES = (relaxhover.plotting, ocp.plot, analysis.plots)
PLOTS = [(m.__name__, n) for m in MODULES for n in m.__all__ if n.startswith("plot_")]


def test_every_package_has_plot_functions():
    assert {m for m, _ in PLOTS} == {m.__name__ for m in MODULES}


@pytest.mark.parametrize(("module", "name"), PLOTS)
def test_plot_function_takes_ax_or_axes_defaulting_to_none(module, name):
    fn = getattr(next(m for m in MODULES if m.__name__ == module), name)
    params = inspect.signature(fn).parameters
    given = [p for p in ("ax", "axes") if p in params]
    assert len(given) == 1, f"{module}.{name} takes neither ax= nor axes="
    assert params[given[0]].default is None
    doc = inspect.getdoc(fn)
    assert "Returns\n-------" in doc and "Parameters\n----------" in doc  # numpydoc


def test_plot_draws_into_the_given_axes_and_returns_them():
    # the survival map of a 1 x 2 sweep: the smallest input a public plot function takes
    summary = {
        "grid": [["delay", [0.0, 1.0]]],
        "base": {"gyro_sign": "paper", "controller": "passive"},
        "cells": [
            {"params": {"delay": d}, "runs": 4, "survival_probability": p, "wilson95": [0.1, 0.9]}
            for d, p in ((0.0, 0.25), (1.0, 1.0))
        ],
    }
    fig = Figure()
    ax = fig.subplots()
    assert analysis.plots.plot_survival_map(summary, ax=ax) is ax
    # one varied dimension: a line of P(survive) over the delay with its Wilson band, not a one-row heat map
    assert not ax.images
    np.testing.assert_array_equal(ax.lines[0].get_xdata(), [0.0, 1.0])
    np.testing.assert_array_equal(ax.lines[0].get_ydata(), [0.25, 1.0])
    assert ax.collections, "the Wilson band is drawn"
    n = len(plt.get_fignums())
    made = analysis.plots.plot_survival_map(summary)  # ax=None: a new pyplot figure
    assert len(plt.get_fignums()) == n + 1 and made.figure is not fig
    plt.close(made.figure)


def test_writers_need_no_pyplot_and_release_pyplot_figures(tmp_path):
    fig = Figure(figsize=(2, 1))
    fig.subplots().plot([0, 1], [0, 1])
    n = len(plt.get_fignums())
    data = png_bytes(fig, dpi=50)
    assert data.startswith(b"\x89PNG") and len(plt.get_fignums()) == n
    assert save_png(fig, tmp_path / "a" / "x.png", dpi=50).read_bytes() == data  # same figure, same bytes
    pfig, _ = plt.subplots()
    png_bytes(pfig, dpi=50, tight=True)
    assert pfig.number not in plt.get_fignums()  # a pyplot figure is closed once written
    assert not list(tmp_path.rglob("*.tmp"))
