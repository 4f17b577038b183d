"""Generated documentation fragments: every number the toolkit computes, rendered from a stored result.

``python -m tools.docgen check`` (also run by the test suite) fails when a document is stale against its
stored results; ``write`` rewrites the fragments; ``make NAME`` re-runs the commands of sources; ``list``
shows every source with its command. See :mod:`tools.docgen.core` for the marker syntax.
"""

from .core import ROOT, Fragment, Source, block_begin, block_end, find_fragments, make_source, render, stale, write_all
from .pages import registry

__all__ = [
    "ROOT",
    "Fragment",
    "Source",
    "block_begin",
    "block_end",
    "find_fragments",
    "make_source",
    "registry",
    "render",
    "stale",
    "write_all",
]
