"""Statistics of a sweep: survival probability with its Wilson score interval, altitude-loss quantiles.

Wilson score interval (Wilson 1927) for ``k`` successes in ``n`` Bernoulli trials, ``p_hat = k / n`` and the
two-sided normal quantile ``z`` (1.959964 for 95 %)::

    centre    = (p_hat + z^2 / (2 n)) / (1 + z^2 / n)
    half      = z / (1 + z^2 / n) * sqrt(p_hat (1 - p_hat) / n + z^2 / (4 n^2))
    interval  = [centre - half, centre + half]

It is the set of ``p`` that the score test ``|p_hat - p| <= z sqrt(p (1 - p) / n)`` does not reject; unlike
the normal (Wald) interval it stays inside [0, 1] and is not empty for ``k = 0`` or ``k = n``.

Altitude-loss quantiles are empirical (``numpy.quantile(..., method="inverted_cdf")``: the smallest sample
value whose empirical CDF reaches ``q``, always an observed value). A run whose state became non-finite
counts as an infinite altitude loss (it is certainly beyond every finite run); a quantile that falls on such
a run is infinite (``null`` in JSON).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["Z95", "wilson_interval", "loss_quantiles", "QUANTILES", "lost_kind", "cell_statistics"]

#: Two-sided 95 % standard-normal quantile, Phi^-1(0.975).
Z95 = 1.959963984540054
#: Altitude-loss quantiles reported per grid cell.
QUANTILES = (0.05, 0.5, 0.95)


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion ``k / n`` (see the module docstring).

    Parameters
    ----------
    k : int
        Successes, ``0 <= k <= n``.
    n : int
        Trials, ``n >= 1``.
    z : float
        Normal quantile (default 95 % two-sided).

    Returns
    -------
    (lower, upper) : tuple of float
        Bounds of the interval, within [0, 1].
    """
    k, n = int(k), int(n)
    if n < 1 or not 0 <= k <= n:
        raise ValueError(f"wilson_interval: need 0 <= k <= n and n >= 1, got k={k}, n={n}")
    p = k / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    lo, hi = centre - half, centre + half
    # exact at the ends: k = 0 gives lower 0, k = n upper 1 (rounding may leave 1e-17)
    return (0.0 if k == 0 else max(0.0, lo), 1.0 if k == n else min(1.0, hi))


def loss_quantiles(loss, quantiles=QUANTILES) -> dict:
    """Empirical quantiles of altitude losses (m; NaN = non-finite run = +inf) -> ``{"q05": ...}``.

    Parameters
    ----------
    loss : array_like of float
        Altitude losses, m; NaN marks a non-finite run.
    quantiles : sequence of float
        Probabilities in [0, 1].

    Returns
    -------
    dict of str -> float or None
        ``"qNN"`` (NN = 100 q, two digits) -> the quantile in m (inf where it falls on a non-finite run); None
        for every quantile when ``loss`` is empty.
    """
    x = np.asarray(loss, dtype=float)
    x = np.where(np.isnan(x), np.inf, x)
    if x.size == 0:
        return {f"q{round(q * 100):02d}": None for q in quantiles}
    vals = np.quantile(x, quantiles, method="inverted_cdf")
    return {f"q{round(q * 100):02d}": float(v) for q, v in zip(quantiles, vals, strict=True)}


def lost_kind(reason: str) -> str:
    """Short category of a lost reason of :func:`relaxhover.metrics.summarize` (``""`` if not lost)."""
    if not reason:
        return ""
    for prefix, kind in (
        ("non-finite", "non-finite"),
        ("altitude loss", "altitude-loss"),
        ("thrust axis", "inverted"),
        ("still sinking", "sinking"),
    ):
        if reason.startswith(prefix):
            return kind
    return "other"


def cell_statistics(lost, loss, kinds) -> dict:
    """Survival statistics of the runs of one grid cell.

    Parameters
    ----------
    lost : (n,) bool
        Whether each run is lost.
    loss : (n,) float
        Max altitude loss, m (NaN for a non-finite run).
    kinds : (n,) str
        :func:`lost_kind` of each run.

    Returns
    -------
    dict
        ``runs``, ``survived``, ``survival_probability``, ``wilson95`` ([lower, upper]),
        ``altitude_loss_quantiles`` (m), ``lost_reasons`` (kind -> count).
    """
    lost = np.asarray(lost, dtype=bool)
    n = int(lost.size)
    k = int(n - lost.sum())
    reasons: dict = {}
    for kd in np.asarray(kinds)[lost]:
        reasons[str(kd)] = reasons.get(str(kd), 0) + 1
    return {
        "runs": n,
        "survived": k,
        "survival_probability": k / n if n else None,
        "wilson95": list(wilson_interval(k, n)) if n else [None, None],
        "altitude_loss_quantiles": loss_quantiles(loss),
        "lost_reasons": dict(sorted(reasons.items())),
    }
