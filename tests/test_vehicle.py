"""Vehicle files: the bundled minnie and rejection of malformed files (one line naming file and field)."""

import numpy as np
import pytest

from relaxhover import InputError, bundled_vehicles, load_vehicle
from relaxhover.vehicle import parse_vehicle

GOOD = """
name = "t"
mass = 0.5
gravity = 9.81
inertia = [[1e-3, 0, 0], [0, 1e-3, 0], [0, 0, 2e-3]]
rotational_damping = [1e-3, 1e-3, 1e-3]
[rotors]
position = [[0.1, -0.1, 0], [0.1, 0.1, 0], [-0.1, 0.1, 0], [-0.1, -0.1, 0]]
spin = [1, -1, 1, -1]
thrust_coefficient = 1e-6
drag_coefficient = 1e-8
inertia = 2e-6
[motor]
torque_constant = 5e-3
resistance = 0.3
battery_voltage = 12.0
duty_min = 0.0
duty_max = 1.0
"""


def test_minnie_matches_paper_table1_and_the_model():
    """Minnie equals the paper's Table 1 with the inertia tensor of docs/model.md §M9."""
    v = load_vehicle("minnie")
    assert "minnie" in bundled_vehicles()
    assert v.mass == 0.43 and v.n_rotors == 4
    np.testing.assert_array_equal(v.rotors.spin, [1, -1, 1, -1])
    # docs/model.md §M9: tensor entry +1.6094e-5 (Table 1 lists the product of inertia -1.6e-5)
    assert v.inertia[0, 2] == 1.6094e-5
    assert v.rotors.thrust_coefficient[0] == 1.06e-6 and v.rotors.drag_coefficient[0] == 9.9e-9
    np.testing.assert_array_equal(v.rotational_damping, [1e-3] * 3)


def test_good_file_and_per_rotor_coefficients(tmp_path):
    """A valid vehicle file loads, with per-rotor coefficients."""
    v = parse_vehicle(GOOD)
    assert v.n_rotors == 4
    text = GOOD.replace("thrust_coefficient = 1e-6", "thrust_coefficient = [1e-6, 1.1e-6, 1e-6, 1.1e-6]")
    p = tmp_path / "v.toml"
    p.write_text(text)
    v2 = load_vehicle(p)
    np.testing.assert_array_equal(v2.rotors.thrust_coefficient, [1e-6, 1.1e-6, 1e-6, 1.1e-6])
    assert v2.source == str(p)


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (("mass = 0.5", "mass = -0.5"), "mass"),
        (("mass = 0.5\n", ""), "mass"),
        (("spin = [1, -1, 1, -1]", "spin = [1, -1, 2, -1]"), "rotors.spin"),
        (("spin = [1, -1, 1, -1]", "spin = [1, -1, 1]"), "rotors.position"),
        (("[[1e-3, 0, 0], [0, 1e-3, 0], [0, 0, 2e-3]]", "[[1e-3, 1e-4, 0], [0, 1e-3, 0], [0, 0, 2e-3]]"), "inertia"),
        (("[[1e-3, 0, 0], [0, 1e-3, 0], [0, 0, 2e-3]]", "[[1e-3, 0, 0], [0, -1e-3, 0], [0, 0, 2e-3]]"), "inertia"),
        (("[[1e-3, 0, 0], [0, 1e-3, 0], [0, 0, 2e-3]]", "[[1e-3, 0], [0, 1e-3]]"), "inertia"),
        (("duty_min = 0.0", "duty_min = 1.0"), "motor.duty_min"),
        (("duty_max = 1.0", "duty_max = 1.5"), "motor.duty_max"),
        (('name = "t"', 'name = "t"\ncolour = "red"'), "colour"),
        (("resistance = 0.3", "resistance = 0.3\nkv = 1700"), "motor.kv"),
        (("rotational_damping = [1e-3, 1e-3, 1e-3]", "rotational_damping = [1e-3, -1e-3, 1e-3]"), "rotational_damping"),
        (("thrust_coefficient = 1e-6", 'thrust_coefficient = "big"'), "rotors.thrust_coefficient"),
        (("drag_coefficient = 1e-8", "drag_coefficient = [1e-8, 1e-8]"), "rotors.drag_coefficient"),
    ],
)
def test_malformed_fields_are_named(edit, field):
    """Each malformed field is rejected with one line naming it."""
    text = GOOD.replace(*edit)
    assert text != GOOD
    with pytest.raises(InputError) as exc:
        parse_vehicle(text, source="bad.toml")
    msg = str(exc.value)
    assert "\n" not in msg
    assert "bad.toml" in msg and f"field {field}" in msg


def test_malformed_toml_and_missing_file(tmp_path):
    """A malformed TOML file and a missing file raise InputError."""
    with pytest.raises(InputError, match="malformed TOML"):
        parse_vehicle("mass = = 1", source="x.toml")
    with pytest.raises(InputError, match="no such file"):
        load_vehicle(tmp_path / "missing.toml")


def test_with_damping():
    """with_damping replaces the damping and validates it."""
    v = load_vehicle().with_damping(0.0019)
    np.testing.assert_array_equal(v.rotational_damping, [0.0019] * 3)
    with pytest.raises(InputError):
        load_vehicle().with_damping([1, 2])
