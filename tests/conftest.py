import matplotlib

matplotlib.use("Agg")

import dataclasses  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from relaxhover import load_vehicle  # noqa: E402


def pytest_collection_modifyitems(config, items):
    """Start with the modules that hold slow tests (long OCP solves), each module kept together.

    On two workers the long solves then overlap at the start instead of ending the run on one worker alone;
    the order inside a module and of the other modules is kept, so module fixtures are built once per worker.
    """
    slow_modules = {item.module.__name__ for item in items if item.get_closest_marker("slow")}
    items.sort(key=lambda item: item.module.__name__ not in slow_modules)


@pytest.fixture(scope="session")
def minnie():
    """Return the bundled vehicle minnie (frozen: shared by every test)."""
    return load_vehicle("minnie")


@pytest.fixture(scope="session")
def hexarotor():
    """A symmetric hexarotor built from minnie's rotors and motors (any-number-of-rotors tests)."""
    minnie = load_vehicle("minnie")
    ang = np.deg2rad(30 + 60 * np.arange(6))
    rot = dataclasses.replace(
        minnie.rotors,
        position=np.column_stack([0.15 * np.cos(ang), 0.15 * np.sin(ang), np.full(6, 0.01)]),
        spin=np.array([1.0, -1, 1, -1, 1, -1]),
        thrust_coefficient=np.full(6, 1.06e-6),
        drag_coefficient=np.full(6, 9.9e-9),
        inertia=np.full(6, 2.6e-6),
    )
    return dataclasses.replace(minnie, name="hex", rotors=rot, mass=0.8)


@pytest.fixture(scope="session")
def fam():
    """The one-rotor steady-spin family of minnie (failed 2, 3, 4; physical sign; Gamma = 1e-3)."""
    from analysis.spinup.family import steady_spin_family

    return steady_spin_family("minnie", (2, 3, 4), "physical", 1e-3)


@pytest.fixture(scope="session")
def sub():
    """The rates subsystem of the same case (``analysis.spinup.family.rate_subsystem``)."""
    from analysis.spinup.family import rate_subsystem

    return rate_subsystem("minnie", (2, 3, 4), "physical", 1e-3)
