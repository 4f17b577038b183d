"""``relaxhover certify``: prove that no duty signal recovers the vehicle, or say why not.

The pipeline for one failure case (vehicle, failed motors, gyro sign, damping, failure mode, start state):

1. the polynomial rates subsystem, its start state and an invariant domain (:mod:`analysis.certificate.system`);
2. a barrier ``B`` and multipliers by sum-of-squares programming (:mod:`analysis.certificate.sos`), or a
   stored certificate of the same problem (``analysis/certificate/data``, keyed by :func:`problem_key`);
3. the rigorous check of every condition of docs/certificate.md by the independent checker
   (:mod:`analysis.certificate.verify`), which rebuilds the dynamics from the vehicle in exact arithmetic.

Only a file that passes step 3 is a certificate: the answer is then "certified: no recovery exists" (within the
model: any duty signal of the working rotor, any horizon). Otherwise it is "not certified" with the reason (no
barrier at this degree, or the check failed at a named box). A certificate is never claimed from step 2 alone.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from pathlib import Path

import numpy as np

from relaxhover.errors import InputError

from .system import RateSystem, StartState, invariant_domain, rate_system, start_state

__all__ = ["FORMAT", "DATA_DIR", "CertifyResult", "problem_key", "certificate_document", "find_stored", "certify"]

FORMAT = "relaxhover-barrier-1"
#: Bundled certificates (``<key>.json``); ``$RELAXHOVER_CERTIFICATES`` adds a folder searched first.
DATA_DIR = Path(__file__).resolve().parent / "data"


@dataclasses.dataclass(frozen=True)
class CertifyResult:
    """The answer of :func:`certify`.

    Attributes
    ----------
    certified : bool
        True only if the rigorous check proved every condition.
    verdict : str
        ``"certified: no recovery exists"`` or ``"not certified"``.
    reason : str
        One line: the margins of a certificate, or why there is none.
    case : dict
        Vehicle name, failed motors, working motor, gyro sign, damping (N m s/rad), failure mode, start state
        (SI) and its origin.
    degree : int
        Degree of the barrier polynomial that was searched (or of the stored one).
    document : dict or None
        The certificate file (docs/certificate.md) when a candidate was found, with its ``verification``.
    search : dict
        What the sum-of-squares search reported (status, solver, time, iterations) or ``{"stored": key}``.
    verification : dict or None
        The checker's report (:meth:`analysis.certificate.verify.VerificationReport.to_dict`).
    timing : dict
        Wall times of the stages, s.
    """

    certified: bool
    verdict: str
    reason: str
    case: dict
    degree: int
    document: dict | None
    search: dict
    verification: dict | None
    timing: dict

    def to_dict(self) -> dict:
        """Plain-Python summary (without the certificate document itself)."""
        d = dataclasses.asdict(self)
        d.pop("document")
        return d


def problem_key(system: RateSystem, start: StartState) -> str:
    """Hash of what defines the certification problem: vehicle, failure, gyro sign, mode and start state.

    The vehicle's name, description and source do not enter; the start state is rounded to 6 decimals.

    Parameters
    ----------
    system : RateSystem
        The rates subsystem (vehicle with its damping, failed motors, gyro sign, failure mode).
    start : StartState
        The start state (rates in rad/s, FRD body axes; rotor speeds in rad/s).

    Returns
    -------
    str
        16 hexadecimal digits (of a SHA-256): the file name of a stored certificate, ``<key>.json``.
    """
    veh = system.vehicle.to_dict()
    for k in ("name", "description", "source"):
        veh.pop(k, None)
    spec = {
        "vehicle": veh,
        "failed": list(system.failed),
        "gyro_sign": system.gyro_sign,
        "failure_mode": system.failure_mode,
        "x0": np.round(np.asarray(start.x, dtype=float), 6).tolist(),
    }
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:16]


def _folders() -> list[Path]:
    import os

    extra = os.environ.get("RELAXHOVER_CERTIFICATES")
    return ([Path(extra)] if extra else []) + [DATA_DIR]


def find_stored(key: str) -> dict | None:
    """Return the stored certificate document of ``key``, or None."""
    for folder in _folders():
        path = folder / f"{key}.json"
        if path.is_file():
            return json.loads(path.read_text())
    return None


def certificate_document(system: RateSystem, start: StartState, domain, barrier, multipliers, provenance) -> dict:
    """Assemble the ``relaxhover-barrier-1`` file (docs/certificate.md) from a candidate barrier.

    Parameters
    ----------
    system : RateSystem
        The rates subsystem: vehicle, failure, scaled states and the dynamics recorded in the file.
    start : StartState
        Its rates (rad/s, FRD body axes) and rotor speeds (rad/s) become the ``initial`` point.
    domain : analysis.certificate.system.Domain
        The invariant domain: polynomials in ``y``, bounding box in SI units, notes.
    barrier : Polynomial
        ``B(y)``.
    multipliers : tuple of Polynomial
        ``(sigma_min, sigma_max)``.
    provenance : dict
        Free-form description (what is certified, versions, search settings).

    Returns
    -------
    dict
        The file content without ``verification``.
    """
    center = system.target_center
    return {
        "format": FORMAT,
        "vehicle": system.vehicle.to_dict(),
        "gyro_sign": system.gyro_sign,
        "damping": [float(g) for g in system.vehicle.rotational_damping],
        "failure_mode": system.failure_mode,
        "failed": list(system.failed),
        "working": int(system.working),
        "states": list(system.states),
        "scale": [float(s) for s in system.scale],
        "dynamics": {"drift": [p.to_json() for p in system.drift], "input": [p.to_json() for p in system.input]},
        "barrier": barrier.to_json(),
        "multipliers": {"duty_min": multipliers[0].to_json(), "duty_max": multipliers[1].to_json()},
        "domain": {
            "polynomials": [g.to_json() for g in domain.polynomials],
            "bounding_box": [[float(a), float(b)] for a, b in domain.box],
            "notes": domain.notes,
        },
        "initial": {"point": [float(v) for v in start.x]},
        "target": {
            "center": [float(v) for v in center],
            "radius_scaled": float(system.target_radius),
            "states": [system.states[i] for i in system.target_states],
        },
        "duty_min": float(system.duty_min),
        "duty_max": float(system.duty_max),
        "provenance": provenance,
    }


def _case(system: RateSystem, start: StartState) -> dict:
    return {
        "vehicle": system.vehicle.name,
        "failed": list(system.failed),
        "working": int(system.working),
        "gyro_sign": system.gyro_sign,
        "damping": [float(g) for g in system.vehicle.rotational_damping],
        "failure_mode": system.failure_mode,
        "start": [float(v) for v in start.x],
        "start_origin": start.origin,
        "target_radius_scaled": float(system.target_radius),
    }


def certify(
    vehicle="minnie",
    failed=(2, 3, 4),
    gyro_sign: str = "physical",
    damping=None,
    failure_mode: str = "brake",
    delay=None,
    x0=None,
    from_failed=None,
    degree: int = 4,
    max_boxes: int | None = None,
    iterations: int | None = None,
    use_stored: bool = True,
    search: bool = True,
    progress=None,
) -> CertifyResult:
    """Certify that no duty signal of the working rotor brings the rates near the relaxed hover.

    Parameters
    ----------
    vehicle : Vehicle or str
        Vehicle or bundled name.
    failed : tuple of int
        1-based failed motors (all but one).
    gyro_sign : {"physical", "paper"}
        Sign of the gyroscopic moment of the rotors (docs/model.md §M4).
    damping : float or 3 floats, optional
        Gamma about the FRD body axes, N m s/rad (default the vehicle's).
    failure_mode : {"brake", "coast", "prop-loss"}
        What the failed rotors do (docs/model.md §M11).
    delay : float, optional
        The start state (:func:`analysis.certificate.system.start_state`; give at most one of ``delay``,
        ``x0`` and ``from_failed``, default the hover): the third motor fails this many seconds after the
        double failure.
    x0 : array_like, optional
        A given start state: ``3 + n`` rates (rad/s, FRD body axes) and rotor speeds (rad/s), or a
        ``13 + n`` plant state (docs/model.md §M2).
    from_failed : tuple of int, optional
        Start in the relaxed hover with these 1-based motors failed.
    degree : int
        Degree of the barrier polynomial (even, 2 to 8).
    max_boxes : int, optional
        Cap of the rigorous branch and bound per condition (default of :func:`verify_certificate`).
    iterations : int, optional
        Cap of the sum-of-squares iterations of the search (default of
        :class:`analysis.certificate.sos.SearchSettings`).
    use_stored : bool
        Check a stored certificate of the same problem first (it is verified like a new one).
    search : bool
        Search a barrier when no certificate is stored (False: answer "not certified" at once, e.g. in the
        report, which checks the stored certificates only).
    progress : callable, optional
        One-line progress messages.

    Returns
    -------
    CertifyResult
        The verdict, its reason, the case, the certificate document (if any) and the reports of the stages.
    """
    from .verify import verify_certificate

    if isinstance(degree, bool) or not isinstance(degree, int) or degree < 2 or degree > 8 or degree % 2:
        raise InputError(f"--degree must be an even number from 2 to 8, got {degree!r}")
    say = progress or (lambda msg: None)
    t0 = time.perf_counter()
    system = rate_system(vehicle, failed=failed, gyro_sign=gyro_sign, damping=damping, failure_mode=failure_mode)
    start = start_state(system, delay=delay, x0=x0, from_failed=from_failed)
    domain = invariant_domain(system, start)
    case = _case(system, start)
    key = problem_key(system, start)
    timing = {"setup_s": time.perf_counter() - t0}
    doc = find_stored(key) if use_stored else None
    if doc is not None:
        say(f"[stored] certificate {key} found; checking it")
        search = {"stored": key}
        degree = max(sum(m["exponents"]) for m in doc["barrier"])
    elif not search:
        timing["total_s"] = time.perf_counter() - t0
        msg = f"no certificate stored for this state (key {key}); relaxhover certify searches one"
        return CertifyResult(False, "not certified", msg, case, degree, None, {"stored": None}, None, timing)
    else:
        from .sos import search_barrier

        say(f"[search] sum-of-squares barrier of degree {degree}")
        t1 = time.perf_counter()
        found = search_barrier(system, start, domain, degree, progress=say, iterations=iterations)
        timing["search_s"] = time.perf_counter() - t1
        search = found.summary()
        if not found.ok:
            timing["total_s"] = time.perf_counter() - t0
            return CertifyResult(False, "not certified", found.message, case, degree, None, search, None, timing)
        from relaxhover.io import versions

        provenance = {
            "claim": "no measurable duty signal in [duty_min, duty_max] of the working rotor brings the state from "
            "the initial point into the target ball, at any time (docs/certificate.md)",
            "start_origin": start.origin,
            "search": search,
            "versions": versions(),
        }
        used = found.domain if found.domain is not None else domain
        doc = certificate_document(system, start, used, found.barrier, found.multipliers, provenance)
    say("[verify] rigorous branch and bound over the domain")
    t2 = time.perf_counter()
    kw = {} if max_boxes is None else {"max_boxes": int(max_boxes)}
    shown = {"boxes": 0}

    def tick(name, done, pending):
        if done - shown["boxes"] >= 200_000:
            shown["boxes"] = done
            say(f"[verify] {name}: {done} boxes checked, {pending} pending")

    report = verify_certificate(doc, progress=tick if progress else None, **kw)
    timing["verify_s"] = time.perf_counter() - t2
    timing["total_s"] = time.perf_counter() - t0
    rep = report.to_dict()
    doc = dict(doc, verification=rep)
    if report.ok:
        margins = ", ".join(f"{c['name']} {c['margin']:.3g}" for c in rep["conditions"] if c.get("margin") is not None)
        reason = f"every condition proven ({rep['boxes']} boxes); margins: {margins}"
        return CertifyResult(True, "certified: no recovery exists", reason, case, degree, doc, search, rep, timing)
    where = rep.get("failed_at") or {}
    reason = f"the rigorous check failed: {where.get('condition', '?')}" + (
        " (a counterexample: the candidate is wrong)"
        if where.get("counterexample")
        else f" (not resolved within {rep['boxes']} boxes)"
    )
    if where.get("box"):
        names = ("p", "q", "r", *(f"w{i + 1}" for i in range(system.n - 3)))
        box = ", ".join(f"{n} [{lo:.4g}, {hi:.4g}]" for n, (lo, hi) in zip(names, where["box"], strict=True))
        reason += f" at the box {box} (SI)"
    return CertifyResult(False, "not certified", reason, case, degree, doc, search, rep, timing)
