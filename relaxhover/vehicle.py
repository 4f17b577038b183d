"""Vehicle parameters: frozen dataclasses loaded from TOML and validated on load.

Frames and units
----------------
All vectors are in the body frame FRD (x forward, y right, z down), SI units.
Rotor thrust acts along ``-z_b`` (up). ``spin[i] = +1`` means the rotor's angular
velocity points along ``+z_b`` (clockwise seen from above); its angular momentum is
``J*spin_i*w_i*e_z`` and its drag reaction on the body is ``-spin_i*d*w_i**2*e_z``.
Motor numbers are 1-based in every user-facing place; arrays are 0-based.

The file schema is documented in docs/user-guide.md ("Adding a vehicle"). ``thrust_coefficient``,
``drag_coefficient`` and ``rotors.inertia`` accept one number for all rotors or one
number per rotor.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from .errors import InputError

__all__ = ["BELL_INERTIA_SHARE", "Rotors", "Motor", "Vehicle", "load_vehicle", "bundled_vehicles", "parse_vehicle"]

_TOP_KEYS = {"name", "description", "mass", "gravity", "inertia", "rotational_damping", "rotors", "motor"}
_TOP_REQUIRED = _TOP_KEYS - {"description"}
_ROTOR_KEYS = {"position", "spin", "thrust_coefficient", "drag_coefficient", "inertia", "bell_inertia"}
_ROTOR_REQUIRED = _ROTOR_KEYS - {"bell_inertia"}
_MOTOR_KEYS = {"torque_constant", "resistance", "battery_voltage", "duty_min", "duty_max", "friction"}
_MOTOR_REQUIRED = _MOTOR_KEYS - {"friction"}
#: Share of ``rotors.inertia`` that stays with the motor when the propeller is lost (``bell_inertia`` default):
#: a 5-inch-class propeller (about 4 g over 127 mm) on a 22xx motor bell (about 12 g at 12.5 mm radius).
BELL_INERTIA_SHARE = 0.25


def _frozen(a) -> np.ndarray:
    arr = np.array(a, dtype=float)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Rotors:
    """Rotor geometry and aerodynamics (simple model, docs/model.md §M5).

    Attributes
    ----------
    position : (n, 3) ndarray
        Rotor hub positions in FRD body coordinates relative to the CG, m.
    spin : (n,) ndarray
        +1: rotor angular velocity along +z_b (clockwise seen from above), -1: along -z_b.
    thrust_coefficient : (n,) ndarray
        k in T = k w^2, N/(rad/s)^2.
    drag_coefficient : (n,) ndarray
        d in tau = d w^2, N m/(rad/s)^2.
    inertia : (n,) ndarray
        J, rotor + bell inertia about the spin axis, kg m^2.
    bell_inertia : (n,) ndarray
        J_b, the part of ``inertia`` that stays on the motor when the propeller is lost (failure mode
        ``prop-loss``, docs/model.md §M11), kg m^2, ``0 < J_b <= J``; default
        :data:`BELL_INERTIA_SHARE` times ``inertia``.
    """

    position: np.ndarray
    spin: np.ndarray
    thrust_coefficient: np.ndarray
    drag_coefficient: np.ndarray
    inertia: np.ndarray
    bell_inertia: np.ndarray = None

    def __post_init__(self):
        """Fill the default bell inertia (:data:`BELL_INERTIA_SHARE` of ``inertia``)."""
        if self.bell_inertia is None:
            object.__setattr__(self, "bell_inertia", _frozen(BELL_INERTIA_SHARE * np.asarray(self.inertia)))

    @property
    def count(self) -> int:
        """Number of rotors."""
        return int(self.spin.shape[0])


@dataclass(frozen=True, eq=False)
class Motor:
    """Brushless DC motor (paper Eq. 7), identical for all rotors.

    Attributes
    ----------
    torque_constant : float
        K_T, N m/A (= V s/rad).
    resistance : float
        R, ohm.
    battery_voltage : float
        V_bat, V.
    duty_min, duty_max : float
        Admissible duty-cycle range, dimensionless, 0 <= duty_min < duty_max <= 1.
    friction : float
        b_f, viscous bearing friction between rotor and body, N m s/rad (>= 0, default 0: paper Eq. 7 has
        none). It loads every rotor, ``J w_dot = M - tau - b_f w``; a coasting rotor (failure mode ``coast``)
        slows on drag and this friction alone.
    """

    torque_constant: float
    resistance: float
    battery_voltage: float
    duty_min: float
    duty_max: float
    friction: float = 0.0


@dataclass(frozen=True, eq=False)
class Vehicle:
    """A multirotor: rigid body, rotors and motors (docs/model.md §M1-§M12).

    Attributes
    ----------
    name : str
    description : str
    mass : float
        kg.
    gravity : float
        m/s^2 (flat Earth, NED, gravity along +z_g).
    inertia : (3, 3) ndarray
        Inertia *tensor* about the CG in FRD, kg m^2, used as in ``I @ Omega_dot``.
    rotational_damping : (3,) ndarray
        Gamma, N m s/rad; damping moment ``-diag(Gamma) @ Omega_b``.
    rotors : Rotors
    motor : Motor
    source : str
        Where the parameters came from (bundled name or file path).
    """

    name: str
    description: str
    mass: float
    gravity: float
    inertia: np.ndarray
    rotational_damping: np.ndarray
    rotors: Rotors
    motor: Motor
    source: str = ""

    @property
    def n_rotors(self) -> int:
        """Number of rotors."""
        return self.rotors.count

    def with_damping(self, damping) -> Vehicle:
        """Return a copy with the rotational damping replaced.

        Parameters
        ----------
        damping : float or sequence of 3 floats
            Gamma in N m s/rad, one value for all axes or [Gx, Gy, Gz].
        """
        g = np.atleast_1d(np.asarray(damping, dtype=float))
        if g.shape == (1,):
            g = np.repeat(g, 3)
        if g.shape != (3,) or not np.all(np.isfinite(g)) or np.any(g < 0):
            raise InputError(f"damping must be one or three non-negative numbers, got {damping!r}")
        return dataclasses.replace(self, rotational_damping=_frozen(g))

    def to_dict(self) -> dict:
        """Plain-Python representation (the TOML schema), for meta.json files."""
        r, m = self.rotors, self.motor
        return {
            "name": self.name,
            "description": self.description,
            "source": self.source,
            "mass": self.mass,
            "gravity": self.gravity,
            "inertia": self.inertia.tolist(),
            "rotational_damping": self.rotational_damping.tolist(),
            "rotors": {
                "position": r.position.tolist(),
                "spin": [int(s) for s in r.spin],
                "thrust_coefficient": r.thrust_coefficient.tolist(),
                "drag_coefficient": r.drag_coefficient.tolist(),
                "inertia": r.inertia.tolist(),
                "bell_inertia": r.bell_inertia.tolist(),
            },
            "motor": dataclasses.asdict(m),
        }


def bundled_vehicles() -> list[str]:
    """Names of the vehicle files shipped with relaxhover."""
    folder = resources.files("relaxhover") / "vehicles"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_vehicle(vehicle: str | Path | Vehicle = "minnie") -> Vehicle:
    """Load and validate a vehicle.

    Parameters
    ----------
    vehicle : str, Path or Vehicle
        A bundled name (``"minnie"``, the default), a path to a TOML file, or a Vehicle
        (returned unchanged).

    Returns
    -------
    Vehicle
        The validated vehicle.

    Raises
    ------
    InputError
        Missing file, malformed TOML or invalid field; the message is one line naming
        the file and the field.
    """
    if isinstance(vehicle, Vehicle):
        return vehicle
    text = str(vehicle)
    if text in bundled_vehicles() and not Path(text).exists():
        res = resources.files("relaxhover") / "vehicles" / f"{text}.toml"
        return parse_vehicle(res.read_text(), source=text)
    path = Path(text)
    if not path.is_file():
        names = ", ".join(bundled_vehicles())
        raise InputError(f"vehicle {text!r}: no such file and not a bundled vehicle ({names})")
    try:
        content = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"vehicle file {path}: cannot read: {exc}") from None
    return parse_vehicle(content, source=str(path))


def parse_vehicle(text: str, source: str = "<string>") -> Vehicle:
    """Parse and validate the TOML text of a vehicle file (see :func:`load_vehicle`).

    Parameters
    ----------
    text : str
        TOML content (schema in docs/user-guide.md, "Adding a vehicle"; SI units, FRD body frame).
    source : str, default "<string>"
        Where the text came from (bundled name or file path): named in error messages and stored as
        ``Vehicle.source``.

    Returns
    -------
    Vehicle
        The validated vehicle (arrays read-only).

    Raises
    ------
    InputError
        Malformed TOML, an unknown or missing key, or an invalid value; one line naming the source and
        the field.

    Notes
    -----
    It stays one function because it checks the file schema field by field in file order, with local
    helpers that put ``source`` into every message, so the schema reads top to bottom in one place.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"vehicle file {source}: malformed TOML: {exc}") from None

    def fail(field, msg):
        raise InputError(f"vehicle file {source}: field {field}: {msg}")

    def check_keys(table, allowed, required, prefix):
        for key in table:
            if key not in allowed:
                fail(prefix + key, "unknown key")
        for key in sorted(required):
            if key not in table:
                fail(prefix + key, "missing")

    check_keys(data, _TOP_KEYS, _TOP_REQUIRED, "")
    for tname, keys, required in (("rotors", _ROTOR_KEYS, _ROTOR_REQUIRED), ("motor", _MOTOR_KEYS, _MOTOR_REQUIRED)):
        if not isinstance(data[tname], dict):
            fail(tname, "must be a table")
        check_keys(data[tname], keys, required, tname + ".")

    def number(field, value, *, positive=False, nonneg=False):
        if isinstance(value, bool) or not isinstance(value, int | float):
            fail(field, f"must be a number, got {value!r}")
        v = float(value)
        if not np.isfinite(v):
            fail(field, "must be finite")
        if positive and v <= 0:
            fail(field, f"must be positive, got {v:g}")
        if nonneg and v < 0:
            fail(field, f"must be non-negative, got {v:g}")
        return v

    def array(field, value, shape, **kw):
        try:
            arr = np.array(value, dtype=float)
        except (TypeError, ValueError):
            fail(field, f"must be an array of numbers with shape {shape}")
        if arr.shape != shape or isinstance(value, str):
            fail(field, f"must have shape {shape}, got {arr.shape}")
        flat = np.atleast_1d(np.asarray(value, dtype=object).ravel())
        for v in flat:
            number(field, v, **kw)
        return arr

    name = data["name"]
    if not isinstance(name, str) or not name.strip():
        fail("name", "must be a non-empty string")
    description = data.get("description", "")
    if not isinstance(description, str):
        fail("description", "must be a string")
    mass = number("mass", data["mass"], positive=True)
    gravity = number("gravity", data["gravity"], positive=True)
    inertia = array("inertia", data["inertia"], (3, 3))
    if not np.allclose(inertia, inertia.T, rtol=1e-9, atol=1e-15):
        fail("inertia", "must be symmetric")
    if np.min(np.linalg.eigvalsh(inertia)) <= 0:
        fail("inertia", "must be positive definite")
    damping = array("rotational_damping", data["rotational_damping"], (3,), nonneg=True)

    rot = data["rotors"]
    spin_raw = rot["spin"]
    if not isinstance(spin_raw, list) or len(spin_raw) < 1:
        fail("rotors.spin", "must be a non-empty list of +1/-1")
    n = len(spin_raw)
    for s in spin_raw:
        if isinstance(s, bool) or s not in (1, -1):
            fail("rotors.spin", f"every entry must be +1 or -1, got {s!r}")
    position = array("rotors.position", rot["position"], (n, 3))

    def per_rotor(field, value):
        if isinstance(value, list):
            return array(field, value, (n,), positive=True)
        return np.full(n, number(field, value, positive=True))

    k = per_rotor("rotors.thrust_coefficient", rot["thrust_coefficient"])
    d = per_rotor("rotors.drag_coefficient", rot["drag_coefficient"])
    jr = per_rotor("rotors.inertia", rot["inertia"])
    jb = BELL_INERTIA_SHARE * jr
    if "bell_inertia" in rot:
        jb = per_rotor("rotors.bell_inertia", rot["bell_inertia"])
        if np.any(jb > jr):
            fail("rotors.bell_inertia", "must not exceed rotors.inertia (the bell is part of the rotor)")

    mot = data["motor"]
    kt = number("motor.torque_constant", mot["torque_constant"], positive=True)
    res = number("motor.resistance", mot["resistance"], positive=True)
    vbat = number("motor.battery_voltage", mot["battery_voltage"], positive=True)
    dmin = number("motor.duty_min", mot["duty_min"], nonneg=True)
    dmax = number("motor.duty_max", mot["duty_max"], positive=True)
    if dmax > 1:
        fail("motor.duty_max", f"must be <= 1, got {dmax:g}")
    if dmin >= dmax:
        fail("motor.duty_min", f"must be smaller than duty_max ({dmin:g} >= {dmax:g})")
    friction = number("motor.friction", mot.get("friction", 0.0), nonneg=True)

    return Vehicle(
        name=name.strip(),
        description=description,
        mass=mass,
        gravity=gravity,
        inertia=_frozen(inertia),
        rotational_damping=_frozen(damping),
        rotors=Rotors(
            position=_frozen(position),
            spin=_frozen(spin_raw),
            thrust_coefficient=_frozen(k),
            drag_coefficient=_frozen(d),
            inertia=_frozen(jr),
            bell_inertia=_frozen(jb),
        ),
        motor=Motor(
            torque_constant=kt, resistance=res, battery_voltage=vbat, duty_min=dmin, duty_max=dmax, friction=friction
        ),
        source=source,
    )
