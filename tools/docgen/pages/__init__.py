"""One module per documented page (or group of pages), each with its ``SOURCES`` and ``FRAGMENTS``.

Modules are found by name, so a new page is one new module here.
"""

from __future__ import annotations

import importlib
import pkgutil

__all__ = ["registry"]


def registry() -> tuple[dict, dict]:
    """``(fragments, sources)``: every registered fragment and source by name (duplicates are an error)."""
    fragments, sources = {}, {}
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        mod = importlib.import_module(f"{__name__}.{info.name}")
        for s in getattr(mod, "SOURCES", []):
            if s.name in sources:
                raise ValueError(f"source {s.name!r} registered twice ({info.name})")
            sources[s.name] = s
        for f in getattr(mod, "FRAGMENTS", []):
            if f.name in fragments:
                raise ValueError(f"fragment {f.name!r} registered twice ({info.name})")
            fragments[f.name] = f
    for f in fragments.values():
        missing = [s for s in f.sources if s not in sources]
        if missing:
            raise ValueError(f"fragment {f.name!r} uses unregistered sources {missing}")
    return fragments, sources
