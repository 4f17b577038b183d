"""Tests of analysis.certificate.interval and analysis.certificate.verify (the rigorous certificate checker).

The certificates are built by hand where the truth is known in closed form: a minnie file whose barrier is a
failed braking rotor's speed (it only decays) in a domain bounded by a kinetic-energy ellipsoid (invariant
because the damping outgrows the rotor moments), its corruptions, and 2-D linear systems for invariance.
"""

import ast
import copy
import json
from fractions import Fraction
from pathlib import Path

import flint
import numpy as np
import pytest

from analysis.certificate import interval as iv
from analysis.certificate.verify import ExactProblem, parse_certificate, verify_certificate, verify_problem
from relaxhover.errors import InputError

Q = flint.fmpq
KT, RES, VBAT, JR, KF, DF = 5.6172e-3, 0.32, 22.2, 2.6e-6, 1.06e-6, 9.9e-9
INERTIA = [[1.14e-3, 0.0, 1.6094e-5], [0.0, 9.925e-4, -2.1e-8], [1.6094e-5, -2.1e-8, 1.75e-3]]
POSITION = [[0.0795, -0.099, 0.01], [0.0795, 0.099, 0.01], [-0.0795, 0.099, 0.01], [-0.0795, -0.099, 0.01]]
SPIN = [1, -1, 1, -1]
GAMMA = 0.0019
ALPHA = KT**2 / (RES * JR)  # back-EMF decay rate of a braking rotor, 1/s
S_RATE = 4096.0  # scale of p, q, r (a power of two: the ellipsoid's coefficients 2048 I_ab are exact)


def _vehicle(**motor):
    rotors = {
        "position": POSITION,
        "spin": SPIN,
        "thrust_coefficient": [KF] * 4,
        "drag_coefficient": [DF] * 4,
        "inertia": [JR] * 4,
    }
    mot = {"torque_constant": KT, "resistance": RES, "battery_voltage": VBAT, "duty_min": 0.0, "duty_max": 1.0}
    return {
        "name": "minnie",
        "mass": 0.43,
        "gravity": 9.81,
        "inertia": INERTIA,
        "rotational_damping": [GAMMA] * 3,
        "rotors": rotors,
        "motor": mot | motor,
    }


def _mono(exps, c):
    e = [0] * 7
    for i, k in exps:
        e[i] += k
    return {"exponents": e, "coefficient": float(c)}


def _certificate(level=1.25):
    """Minnie, rotors 2-4 braking, rotor 1 working; B = y_w3 - 0.93 with sigma = -ALPHA (exactly valid).

    D: box ∩ {level - 2048 y_pqr^T I y_pqr >= 0}, i.e. Omega^T I Omega <= 8192 level. On its surface
    ``Gamma |Omega|^2`` exceeds ``|Omega| |M_rotors|`` for level 1.25, so D is invariant; the rotor faces point
    inwards (w = -50 accelerates, w = 1100 / 3300 decelerates); the rate faces miss the ellipsoid.
    """
    g = [_mono([], level)] + [
        _mono([(a, 1), (b, 1)], -2048.0 * INERTIA[a][b]) for a in range(3) for b in range(3) if INERTIA[a][b]
    ]
    cert = {
        "format": "relaxhover-barrier-1",
        "vehicle": _vehicle(),
        "gyro_sign": "physical",
        "damping": [GAMMA] * 3,
        "failure_mode": "brake",
        "failed": [2, 3, 4],
        "working": 1,
        "states": ["p", "q", "r", "w1", "w2", "w3", "w4"],
        "scale": [S_RATE] * 3 + [3300.0, 1000.0, 1000.0, 1000.0],
        "barrier": [_mono([(5, 1)], 1.0), _mono([], -0.93)],
        "multipliers": {"duty_min": [_mono([], -ALPHA)], "duty_max": [_mono([], -ALPHA)]},
        "domain": {"polynomials": [g], "bounding_box": [[-3600, 3600]] * 3 + [[-50, 3300]] + [[-50, 1100]] * 3},
        "initial": {"point": [0, 0, 0, 1500, 500, 900, 500]},
        "target": {"center": [0, 0, 0, 2000, 0, 1000, 0], "radius_scaled": 0.05},
        "duty_min": 0.0,
        "duty_max": 1.0,
    }
    return copy.deepcopy(cert)  # no shared lists: tests corrupt their copy


@pytest.fixture(scope="module")
def valid_report():
    return verify_certificate(_certificate())


# ------------------------------------------------------------------------------------------- valid certificate


def test_trivially_valid_minnie_certificate_is_proven_with_the_closed_form_margins(valid_report):
    rep = valid_report
    assert rep.ok and rep.failed_at is None and rep.dynamics_mismatch is None
    cond = {c.name: c for c in rep.conditions}
    assert all(c.proven and c.status == "proven" for c in rep.conditions)
    assert len(cond) == 2 + 1 + 2 + 2 + 28  # initial x2, target, decrease x2, g1 x2, 14 faces x2
    assert cond["initial"].margin == pytest.approx(0.03, abs=1e-15)  # B(y0) = 0.9 - 0.93, exact
    assert cond["initial in domain"].margin == 1.25  # g(0) = level
    assert cond["target"].margin == pytest.approx(0.02, abs=1e-12)  # min of y3 - 0.93 on y3 >= 0.95
    # L - sigma B = -beta y3^2 - 0.93 ALPHA: its sup over D is -0.93 ALPHA (at y3 = 0)
    assert cond["decrease u=duty_max"].margin == pytest.approx(0.93 * ALPHA, rel=1e-12)
    # failed rotor face w = -50 rad/s: w_dot = (K_T^2/R 50 - d 50^2)/J, in y units of 1000 rad/s
    wdot = (KT**2 / RES * 50 - DF * 2500) / JR
    assert cond["invariance w3=lo u=duty_min"].margin == pytest.approx(wdot / 1000, rel=1e-12)
    assert cond["invariance g1 u=duty_max"].margin > 0
    assert cond["invariance p=hi u=duty_min"].margin is None  # the face misses the ellipsoid: vacuous
    assert rep.boxes_total == sum(c.boxes for c in rep.conditions) < 5000
    text = json.dumps(rep.to_dict(), allow_nan=False)
    assert json.loads(text)["margins"]["target"] == cond["target"].margin


def test_rotor_faces_at_zero_speed_hold_exactly():
    # w_i = 0: a braking rotor's w_dot is identically 0 there (the face polynomial is the zero polynomial, so
    # "outward component <= 0" holds with margin exactly 0); the working rotor's w_dot = K_T V u / (R J) >= 0
    cert = _certificate()
    cert["domain"]["bounding_box"][3:] = [[0, 3300]] + [[0, 1100]] * 3
    calls = []
    rep = verify_certificate(cert, progress=lambda name, boxes, pending: calls.append((name, boxes)))
    cond = {c.name: c for c in rep.conditions}
    assert rep.ok and cond["invariance w3=lo u=duty_max"].margin == 0.0
    assert cond["invariance w1=lo u=duty_max"].margin == pytest.approx(KT * VBAT / (RES * JR) / 3300, rel=1e-12)
    assert calls and calls[-1][1] == rep.boxes_total and [b for _, b in calls] == sorted(b for _, b in calls)


def test_target_on_a_subset_of_the_states():
    # target.states = ["w3"]: the slab |y_w3 - 1| <= 0.05 with the other states over the bounding box
    cert = _certificate()
    cert["target"]["states"] = ["w3"]
    rep = verify_certificate(cert)
    assert rep.ok and {c.name: c for c in rep.conditions}["target"].margin == pytest.approx(0.02, abs=1e-12)
    cert["barrier"][1]["coefficient"] = -0.96
    rep = _fails(cert, "target")
    lo, hi = np.array(rep.failed_at["box"]).T
    assert 950 <= rep.failed_at["point"][5] <= 960 and hi[0] - lo[0] > 100  # p is free in the slab


def test_initial_box_instead_of_a_point():
    cert = _certificate()
    cert["initial"] = {"box": [[-10, 10]] * 3 + [[1400, 1600], [400, 600], [850, 920], [400, 600]]}
    rep = verify_certificate(cert)
    cond = {c.name: c for c in rep.conditions}
    assert rep.ok and cond["initial"].margin == pytest.approx(0.01, abs=1e-12)  # sup B = 0.92 - 0.93


# ---------------------------------------------------------------------------------------------- corruptions


def _fails(cert, condition, counterexample=True, **kw):
    rep = verify_certificate(cert, **kw)
    assert not rep.ok and rep.failed_at["condition"] == condition, rep.failed_at
    assert rep.failed_at["counterexample"] is counterexample
    return rep


def test_corrupted_barrier_constant_fails_at_the_target_with_a_counterexample():
    cert = _certificate()
    cert["barrier"][1]["coefficient"] = -0.96  # B = y3 - 0.96 < 0 on the ball part y3 in [0.95, 0.96)
    rep = _fails(cert, "target")
    x = np.array(rep.failed_at["point"])
    y = x / np.array(cert["scale"])
    yc = np.array(cert["target"]["center"]) / np.array(cert["scale"])
    assert np.linalg.norm(y - yc) <= 0.05 and y[5] - 0.96 <= 0
    assert {c.status for c in rep.conditions if c.name.startswith("decrease")} == {"skipped"}


def test_corrupted_multiplier_fails_at_the_decrease_condition():
    cert = _certificate()
    cert["multipliers"]["duty_max"] = [_mono([], ALPHA)]  # L - sigma B = -2 ALPHA y3 + 0.93 ALPHA - ... > 0 at 0
    rep = _fails(cert, "decrease u=duty_max")
    y3 = rep.failed_at["point"][5] / 1000.0
    assert -2 * ALPHA * y3 + 0.93 * ALPHA > 0
    assert {c.name: c for c in rep.conditions}["decrease u=duty_min"].proven


@pytest.mark.parametrize(
    ("key", "value", "condition"),
    [("w3", 950, "initial"), ("box", [-50, 800], "initial in domain"), ("p", 3000, "initial in domain")],
)
def test_initial_point_conditions_are_decided_exactly(key, value, condition):
    cert = _certificate()
    if key == "box":
        cert["domain"]["bounding_box"][5] = value  # w3 = 900 outside [-50, 800]
    else:
        cert["initial"]["point"]["pqr".index(key) if key in "pqr" else 5] = value  # p = 3000: outside g >= 0
    rep = _fails(cert, condition)
    assert rep.boxes_total == 0


def test_small_ellipsoid_is_not_invariant_and_a_surface_counterexample_is_proven():
    cert = _certificate(level=0.02)  # |Omega| ~ 300 rad/s on the surface: the rotor moments win
    cert["domain"]["bounding_box"][:3] = [[-2000, 2000]] * 3
    rep = _fails(cert, "invariance g1 u=duty_min", max_boxes=100_000)
    lo, hi = np.array(rep.failed_at["box"]).T
    rel = (hi - lo) / np.maximum(1, np.abs(hi))
    assert np.sum(rel > 1e-12) == 1 and rel.max() < 1e-5  # a short segment along one axis


def test_rate_face_crossing_the_ellipsoid_fails():
    cert = _certificate()
    cert["domain"]["bounding_box"][2] = [-1000, 1000]  # r = -1000 cuts the ellipsoid; p q term pushes out
    rep = _fails(cert, "invariance r=lo u=duty_min")
    assert rep.failed_at["point"][2] == -1000.0


def test_unresolved_within_the_box_cap_is_not_a_counterexample():
    cert = _certificate(level=0.1)  # near the invariance threshold
    cert["domain"]["bounding_box"][:3] = [[-2000, 2000]] * 3
    rep = _fails(cert, "invariance g1 u=duty_min", counterexample=False, max_boxes=3000)
    assert rep.boxes_total == 3000 and "not proven" in rep.failed_at["message"]


def test_dynamics_field_is_compared_with_the_rebuilt_dynamics():
    cert = _certificate()
    pb = parse_certificate(cert)

    def encode(p):
        return [
            {"exponents": [int(k) for k in e], "coefficient": float(Fraction(int(c.p), int(c.q)))} for e, c in p.terms()
        ]

    cert["dynamics"] = {"drift": [encode(f) for f in pb.drift], "input": [encode(g) for g in pb.input]}
    rep = verify_certificate(cert)
    assert rep.ok and 0 <= rep.dynamics_mismatch < 1e-15
    f_p = cert["dynamics"]["drift"][0]
    max(f_p, key=lambda m: abs(m["coefficient"]))["coefficient"] *= 1 + 1e-8  # relative 1e-8 > 1e-9
    rep = verify_certificate(cert)
    assert not rep.ok and rep.failed_at["condition"] == "dynamics" and rep.dynamics_mismatch > 1e-9
    assert rep.boxes_total == 0


@pytest.mark.parametrize(
    "corrupt",
    [
        lambda c: c.update(format="relaxhover-barrier-2"),
        lambda c: c.update(states=["p", "q", "r", "w1", "w2", "w4", "w3"]),
        lambda c: c.update(failed=[1, 3, 4]),
        lambda c: c.update(failure_mode="explode"),
        lambda c: c.update(gyro_sign="left"),
        lambda c: c.update(damping=[0.001] * 3),
        lambda c: c.update(scale=[1.0] * 6),
        lambda c: c.pop("barrier"),
        lambda c: c["barrier"][0].update(coefficient=float("nan")),
        lambda c: c["barrier"][0].update(exponents=[1, 0]),
        lambda c: c["domain"]["bounding_box"].__setitem__(0, [1.0, 1.0]),
        lambda c: c["vehicle"]["inertia"][0].__setitem__(2, 1e-3),
        lambda c: c.update(initial={"point": [0] * 7, "box": [[0, 1]] * 7}),
        lambda c: c.update(duty_max=-1.0),
    ],
)
def test_malformed_files_raise_one_line_input_errors(corrupt):
    cert = _certificate()
    corrupt(cert)
    with pytest.raises(InputError) as err:
        verify_certificate(cert)
    assert "\n" not in str(err.value) and str(err.value).startswith("certificate:")


# --------------------------------------------------------------------------------- the rebuilt dynamics (exact)


def _direct(y, scale, *, mode, gyro, u, friction=0.0, bell=None):
    """docs/certificate.md equations, plain numpy floats, in the scaled state (working rotor 1)."""
    x = y * scale
    om, w = x[:3], x[3:]
    inertia = np.array(INERTIA)
    moment, wdot, h = np.zeros(3), [], 0.0
    for i in range(4):
        role = "working" if i == 0 else mode
        k, d, j = (0.0, 0.0, bell) if role == "prop-loss" else (KF, DF, JR)
        c = 0.0 if role == "coast" else 1.0
        ui = u if role == "working" else 0.0
        motor = KT / RES * (ui * VBAT - KT * w[i])
        tau, thrust = d * w[i] ** 2, k * w[i] ** 2
        jw = c * motor - tau - friction * w[i]
        wdot.append(jw / j)
        moment += np.cross(POSITION[i], [0, 0, -thrust])
        moment[2] -= SPIN[i] * (tau + jw)
        h += j * SPIN[i] * w[i]
    sig = -1.0 if gyro == "physical" else 1.0
    moment += sig * np.cross(om, [0, 0, h]) - GAMMA * om - np.cross(om, inertia @ om)
    return np.concatenate([np.linalg.solve(inertia, moment), wdot]) / scale


def _exact_rhs(pb, y, u):
    yq = [Q(*Fraction(float(v)).as_integer_ratio()) for v in y]
    uq = Q(*Fraction(u).as_integer_ratio())
    vals = [f(*yq) + uq * g(*yq) for f, g in zip(pb.drift, pb.input, strict=True)]
    return np.array([float(Fraction(int(v.p), int(v.q))) for v in vals])


@pytest.mark.parametrize("mode", ["brake", "coast", "prop-loss"])
@pytest.mark.parametrize("gyro", ["physical", "paper"])
def test_rebuilt_dynamics_match_a_direct_float_evaluation_of_the_documented_equations(mode, gyro):
    cert = _certificate()
    cert.update(failure_mode=mode, gyro_sign=gyro)
    cert["vehicle"]["motor"]["friction"] = 2e-7
    cert["vehicle"]["rotors"]["bell_inertia"] = 0.7e-6
    pb = parse_certificate(cert)
    scale = np.array(cert["scale"])
    rng = np.random.default_rng(3)
    for _ in range(5):
        y = rng.uniform(-1, 1, 7)
        u = float(rng.uniform())
        want = _direct(y, scale, mode=mode, gyro=gyro, u=u, friction=2e-7, bell=0.7e-6)
        np.testing.assert_allclose(_exact_rhs(pb, y, u), want, rtol=1e-11, atol=1e-11 * np.abs(want).max())


def test_bell_inertia_defaults_to_a_quarter_of_the_rotor_inertia():
    cert = _certificate()
    cert["failure_mode"] = "prop-loss"
    pb = parse_certificate(cert)
    y = np.array([0.1, -0.2, 0.3, 0.5, 0.4, 0.3, 0.2])
    want = _direct(y, np.array(cert["scale"]), mode="prop-loss", gyro="physical", u=0.5, bell=0.25 * JR)
    np.testing.assert_allclose(_exact_rhs(pb, y, 0.5), want, rtol=1e-11, atol=1e-11 * np.abs(want).max())


@pytest.mark.parametrize("gyro", ["physical", "paper"])
def test_rebuilt_dynamics_match_relaxhover_plant_in_the_brake_mode(gyro):
    from relaxhover.plant import rotational_dynamics
    from relaxhover.vehicle import load_vehicle

    vehicle = load_vehicle("minnie").with_damping(GAMMA)
    cert = _certificate()
    cert["gyro_sign"] = gyro
    pb = parse_certificate(cert)
    scale = np.array(cert["scale"])
    rng = np.random.default_rng(4)
    for _ in range(4):
        y, u = rng.uniform(-0.5, 1, 7), float(rng.uniform())
        x = y * scale
        om_dot, w_dot, _ = rotational_dynamics(vehicle, x[:3], x[3:], np.array([u, 0, 0, 0]), gyro)
        want = np.concatenate([np.array(om_dot).ravel(), np.array(w_dot).ravel()])
        got = _exact_rhs(pb, y, u) * scale
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10 * np.abs(want).max())


def test_checker_imports_neither_the_plant_nor_casadi_nor_the_search():
    allowed = {"__future__", "collections.abc", "dataclasses", "fractions", "math", "flint", "numpy", "scipy"}
    allowed |= {"relaxhover.errors", "interval"}
    folder = Path(__file__).resolve().parents[1] / "analysis" / "certificate"
    for name in ("verify.py", "interval.py"):
        tree = ast.parse((folder / name).read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                mods = [node.module]
            else:
                continue
            assert set(mods) <= allowed, (name, mods)


# ------------------------------------------------------------------------------------ interval arithmetic oracle


def _random_poly(rng, nvars, degree, terms):
    out = {}
    while len(out) < terms:
        e = [0] * nvars
        for _ in range(int(rng.integers(0, degree + 1))):
            e[int(rng.integers(nvars))] += 1
        out[tuple(e)] = Fraction(int(rng.integers(-999, 1000)), int(rng.integers(1, 97)))
    return out


def _arb_eval(poly, point):
    x = [flint.arb(Q(*Fraction(float(v)).as_integer_ratio())) for v in point]
    total = flint.arb(0)
    for e, c in poly.items():
        term = flint.arb(Q(c.numerator, c.denominator))
        for xi, k in zip(x, e, strict=True):
            term *= xi**k
        total += term
    return total


@pytest.mark.parametrize("form", ["naive", "centred", "taylor2", "both"])
def test_polynomial_enclosures_contain_arb_evaluations_at_points_and_corners(form):
    rng = np.random.default_rng(11)
    flint.ctx.prec = 200
    for trial in range(3):
        nv = 3 + trial * 2
        polys = [_random_poly(rng, nv, 8, 60) for _ in range(2)]
        ps = iv.PolySet(polys, nv, second_order=(0, 1))
        c = rng.uniform(-2, 2, (16, nv))
        r = rng.uniform(0, 0.5, (16, nv)) * (rng.uniform(size=(16, nv)) < 0.8) * 10.0 ** rng.integers(-12, 1, (16, 1))
        c[0] = 0.0  # a box straddling zero in every coordinate
        enc = ps.enclose(c - r, c + r, form=form)
        assert np.all(enc.lo <= enc.hi)
        for b in range(16):
            corner = np.where(rng.uniform(size=nv) < 0.5, c[b] - r[b], c[b] + r[b])
            inner = c[b] - r[b] + 2 * r[b] * rng.uniform(size=nv)
            for point in (corner, inner, enc.centre[b]):
                for j, p in enumerate(polys):
                    v = _arb_eval(p, point)
                    assert flint.arb(enc.lo[b, j]) <= v <= flint.arb(enc.hi[b, j]), (form, b, j)
            for j, p in enumerate(polys):
                v = _arb_eval(p, enc.centre[b])
                assert flint.arb(enc.cval_lo[b, j]) <= v <= flint.arb(enc.cval_hi[b, j])


def test_elementary_operations_enclose_the_exact_results():
    rng = np.random.default_rng(5)
    vals = np.concatenate([rng.normal(size=200) * 10.0 ** rng.integers(-300, 300, 200), [0.0, 5e-324, -(2.0**-1070)]])
    a, b = rng.choice(vals, 300), rng.choice(vals, 300)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    x, y = rng.choice(vals, 300), rng.choice(vals, 300)
    for op, exact in ((iv.iadd, lambda p, q: p + q), (iv.isub, lambda p, q: p - q), (iv.imul, lambda p, q: p * q)):
        rlo, rhi = op(lo, hi, np.minimum(x, y), np.maximum(x, y))
        for k in range(300):
            for p in (lo[k], hi[k]):
                for q in (min(x[k], y[k]), max(x[k], y[k])):
                    if np.isfinite(rlo[k]) and np.isfinite(rhi[k]):
                        assert Fraction(rlo[k]) <= exact(Fraction(p), Fraction(q)) <= Fraction(rhi[k])
    plo, phi = iv.ipowers(np.array([-3.0, -2.0, 0.5, -1e-200]), np.array([3.0, -1.0, 2.0, 1e-200]), 4)
    assert plo[0, 2] == 0 and plo[0, 4] == 0 and phi[0, 2] >= 9 and plo[0, 3] <= -27  # [-3, 3]^2 = [0, 9]
    assert plo[1, 2] <= 1 <= plo[1, 2] * (1 + 1e-14) and -1 <= phi[1, 3] <= -1 + 1e-14  # [-2, -1]^3 = [-8, -1]
    assert plo[3, 4] == 0 and phi[3, 4] > 0  # 1e-800 underflows: the upper bound stays positive
    for q in (Fraction(1, 3), Fraction(-7, 10**400), Fraction(2**60 + 1), 0.1):
        rl, rh = iv.rational_bounds(q)
        assert Fraction(rl) <= Fraction(q) <= Fraction(rh) and np.nextafter(rl, np.inf) >= rh


def _critical_poly(rng, nv, centre, curvature=0):
    """Exact random polynomial in ``z = y - centre`` without linear terms, minus ``curvature |z|^2``."""
    ctx = flint.fmpq_mpoly_ctx.get(("y", nv), "lex")
    z = [g - Q(*Fraction(float(c)).as_integer_ratio()) for g, c in zip(ctx.gens(), centre, strict=True)]
    q = ctx.from_dict({})
    for e, c in _random_poly(rng, nv, 6, 40).items():
        if sum(e) != 1:
            term = ctx.constant(Q(c.numerator, c.denominator))
            for zi, k in zip(z, e, strict=True):
                term *= zi**k
            q += term
    q -= curvature * sum((zi**2 for zi in z), ctx.from_dict({}))
    return {e: Fraction(int(c.p), int(c.q)) for e, c in q.terms()}


def test_centred_form_width_shrinks_quadratically_at_a_critical_point_and_natural_form_linearly():
    rng = np.random.default_rng(2)
    centre = rng.uniform(-0.5, 0.5, 5)
    ps = iv.PolySet([_critical_poly(rng, 5, centre)], 5)
    widths = {}
    for form in ("naive", "centred"):
        w = []
        for r in 0.01 * 2.0 ** -np.arange(5):
            enc = ps.enclose(centre - r, centre + r, form=form)
            w.append(enc.hi[0, 0] - enc.lo[0, 0])
        widths[form] = np.array(w)
    ratio_c = widths["centred"][:-1] / widths["centred"][1:]
    ratio_n = widths["naive"][:-1] / widths["naive"][1:]
    assert np.all(ratio_c[1:] > 3.6) and np.all(np.abs(ratio_n[1:] - 2) < 0.2), (ratio_c, ratio_n)


def test_second_order_form_is_sharp_at_a_strict_maximum():
    # at a strict maximum c (Hessian -2000 I + O(1)) the upper bound is p(c) up to rounding for small boxes,
    # while the mean-value form overestimates by O(width^2)
    rng = np.random.default_rng(8)
    centre = rng.uniform(-0.5, 0.5, 5)
    ps = iv.PolySet([_critical_poly(rng, 5, centre, curvature=1000)], 5, second_order=(0,))
    for r in (1e-2, 1e-3):
        enc = ps.enclose(centre - r, centre + r, form="taylor2")
        mvf = ps.enclose(centre - r, centre + r, form="centred")
        top = enc.cval_hi[0, 0]
        assert enc.hi[0, 0] - top < 1e-12 * max(1.0, abs(top)) < mvf.hi[0, 0] - top


def test_branch_and_bound_finds_the_maximum_and_counts_boxes():
    # p = 1 - |y|^2 - eps on [-1, 1]^3 (max 1 - eps at 0): prove p - 1 < 0, margin eps
    for eps, strict in ((1e-3, True), (1e-9, False)):
        poly = {(0, 0, 0): -Fraction(eps)} | {tuple(2 * (i == k) for i in range(3)): Fraction(-1) for k in range(3)}
        res = iv.branch_and_bound(iv.Search(iv.PolySet([poly], 3), strict=strict), -np.ones(3), np.ones(3), 10**5)
        assert res.status == "proven" and 0 < -res.bound <= eps and res.sampled <= -eps
    bad = {(0, 0, 0): Fraction(-1, 100), (2, 0, 0): Fraction(1)}  # y1^2 - 0.01 < 0 fails at |y1| > 0.1
    res = iv.branch_and_bound(iv.Search(iv.PolySet([bad], 3)), -np.ones(3), np.ones(3), 10**5)
    assert res.status == "counterexample" and abs(res.point[0]) >= 0.1 and res.witness == "point"
    res = iv.branch_and_bound(iv.Search(iv.PolySet([bad], 3)), -0.1 * np.ones(3), 0.1 * np.ones(3), 1000)
    assert res.status == "unresolved" and res.boxes <= 1000  # sup = 0 at the corners: never strict


# ------------------------------------------------------------------------------------ 2-D analytic invariance


def _planar(a, g_coeffs, gain=0, b2=1):
    """y_dot = A y + u (0, gain), u in [-1, 1]; B = y1^2 + b2 y2^2 - 0.5, sigma = -2; box [-1.5, 1.5]^2."""
    ctx = flint.fmpq_mpoly_ctx.get(("y", 2), "lex")
    y1, y2 = ctx.gens()
    f = tuple(Q(a[i][0]) * y1 + Q(a[i][1]) * y2 for i in range(2))
    g = tuple(ctx.constant(Q(v)) for v in (0, int(gain)))
    b = y1**2 + b2 * y2**2 - Q(1, 2)
    dom = tuple(ctx.constant(Q(c[0])) - Q(c[1]) * y1**2 - Q(c[2]) * y2**2 for c in g_coeffs)
    return ExactProblem(
        names=("a", "b"),
        scale=(Q(1), Q(1)),
        ctx=ctx,
        drift=f,
        input=g,
        barrier=b,
        multipliers=(ctx.constant(Q(-2)), ctx.constant(Q(-2))),
        domain=dom,
        box=((Q(-3, 2), Q(3, 2)),) * 2,
        initial_point=(Q(1, 2), Q(0)),
        initial_box=None,
        target_centre=(Q(9, 10), Q(0)),
        target_radius=Q(1, 20),
        duty=(Q(-1), Q(1)),
    )


SPIRAL = [[-1, 2], [-2, -1]]  # y.Ay = -|y|^2: circles shrink, B decreases


def test_invariant_circle_is_proven():
    rep = verify_problem(_planar(SPIRAL, [(1, 1, 1)]))
    assert rep.ok, rep.failed_at
    cond = {c.name: c for c in rep.conditions}
    assert cond["invariance g1 u=duty_min"].margin <= 2.0 + 1e-12  # grad g . f = 2 |y|^2 = 2 on the circle
    assert cond["decrease u=duty_max"].margin == pytest.approx(1.0, abs=1e-9)  # L - sigma B = -1


def test_non_invariant_ellipse_fails_with_a_counterexample_on_its_boundary():
    # g = 1 - y1^2 - 4 y2^2: grad g . A y = 2 y1^2 + 12 y1 y2 + 8 y2^2, negative on part of the ellipse
    rep = verify_problem(_planar(SPIRAL, [(1, 1, 4)]))
    assert not rep.ok and rep.failed_at["condition"] == "invariance g1 u=duty_min"
    assert rep.failed_at["counterexample"]
    y1, y2 = rep.failed_at["point"]
    assert abs(1 - y1**2 - 4 * y2**2) < 1e-9 and 2 * y1**2 + 12 * y1 * y2 + 8 * y2**2 < 0


def test_input_pushing_through_a_box_face_fails_on_that_face():
    # no domain polynomial: D is the box; y2_dot = -y2 + 3 u leaves through y2 = -1.5 for u = -1 (and 1.5, 1)
    rep = verify_problem(_planar([[-1, 0], [0, -1]], [], gain=3, b2=0))
    assert rep.failed_at["condition"] == "invariance b=lo u=duty_min" and rep.failed_at["counterexample"]
    assert rep.failed_at["point"][1] == -1.5
    failed = [c.name for c in rep.conditions if not c.proven and c.status != "skipped"]
    assert failed == ["invariance b=lo u=duty_min"]
    rep = verify_problem(_planar([[-1, 0], [0, -1]], [], gain=1, b2=0))  # -1.5 + 1 < 0: invariant
    assert rep.ok, rep.failed_at


# ------------------------------------------------------------------------------------------------- throughput


def test_box_count_against_the_margin_at_an_interior_maximum():
    # p = -|y - c|^2 - eps (max -eps at c, off the bisection grid) on [-1, 1]^4: with the mean-value form the box
    # count grows as the margin shrinks; the second-order form is exact for it (one box)
    c = [Fraction(1234567, 10**7)] * 4
    counts = {(): [], (0,): []}
    for eps in (Fraction(1, 10**2), Fraction(1, 10**4), Fraction(1, 10**6)):
        poly = {(0,) * 4: -eps - sum(ck**2 for ck in c)}
        for k in range(4):
            poly[tuple(2 * (i == k) for i in range(4))] = Fraction(-1)
            poly[tuple(int(i == k) for i in range(4))] = 2 * c[k]
        for so, cnt in counts.items():
            res = iv.branch_and_bound(iv.Search(iv.PolySet([poly], 4, so)), -np.ones(4), np.ones(4), 10**6)
            assert res.status == "proven"
            cnt.append(res.boxes)
    assert counts[(0,)] == [1, 1, 1]
    assert counts[()][0] < counts[()][1] < counts[()][2] < 50 * counts[()][0], counts


def test_seven_dimensional_degree_eight_proof_within_the_box_budget():
    # a random degree-8 polynomial in 7 variables (300 monomials, values in about [-8, 8]) is proven below its
    # maximum (found by sampling the corners, where it lies) plus 0.05
    rng = np.random.default_rng(300)
    poly = {}
    while len(poly) < 300:
        e = [0] * 7
        for _ in range(int(rng.integers(0, 9))):
            e[int(rng.integers(7))] += 1
        poly[tuple(e)] = float(rng.normal() / (1 + sum(e)))
    corners = np.array(np.meshgrid(*[[-1.0, 1.0]] * 7)).reshape(7, -1).T
    top = max(sum(c * np.prod(x ** np.array(e)) for e, c in poly.items()) for x in corners)
    poly[(0,) * 7] = poly.get((0,) * 7, 0.0) - (top + 0.05)
    ps = iv.PolySet([{e: Fraction(v) for e, v in poly.items()}], 7, second_order=(0,))
    res = iv.branch_and_bound(iv.Search(ps), -np.ones(7), np.ones(7), 400_000)
    assert res.status == "proven" and res.sampled < -0.05 + 1e-9, res
