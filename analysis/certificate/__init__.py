"""No-recovery certificates: barrier functions found by sum-of-squares programming, checked rigorously.

Modules
-------
polynomial
    Sparse multivariate polynomials and their JSON encoding.
system
    The rates subsystem after a failure as a polynomial system, its start states and an invariant domain.
sos
    The sum-of-squares search for a barrier and its multipliers (cvxpy with Clarabel).
interval, verify
    The independent rigorous checker of a certificate file (exact rational dynamics, interval branch and
    bound); it imports nothing of the search.
pipeline
    The pipeline behind ``relaxhover certify``.

The file format and the theorem it certifies are in ``docs/certificate.md``.
"""

__all__ = ["CertifyResult", "certify", "interval", "polynomial", "pipeline", "sos", "system", "verify"]


def __getattr__(name):
    """Load :func:`certify` and :class:`CertifyResult` on first use (the checker imports nothing of them)."""
    if name in ("certify", "CertifyResult"):
        from . import pipeline

        return getattr(pipeline, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
