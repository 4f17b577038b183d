"""Standalone C export of the passive INDI + WLS controller step (see ``docs/export.md``)."""

from .codegen import ExportFunction, export_function, generate_core_source, remaining_double_literals, validate_prefix
from .cost import (
    COUNT_KINDS,
    M4F_DOUBLE,
    M4F_SINGLE,
    cortex_m4f_estimate,
    has_conditionals,
    op_counts,
    step_op_counts,
    wls_conditions,
    wls_cost_cases,
    wls_share,
)
from .harness import STRICT_FLAGS, CHarness, build_harness, plant_step_function, text_size, undefined_symbols
from .package import FLOAT_TOLERANCE, ExportResult, export_controller
from .vectors import TestVectors, closed_loop_vectors, plant_states, read_vectors_csv, write_vectors_csv

__all__ = [
    "ExportFunction",
    "export_function",
    "generate_core_source",
    "remaining_double_literals",
    "validate_prefix",
    "COUNT_KINDS",
    "M4F_DOUBLE",
    "M4F_SINGLE",
    "cortex_m4f_estimate",
    "has_conditionals",
    "op_counts",
    "step_op_counts",
    "wls_conditions",
    "wls_cost_cases",
    "wls_share",
    "STRICT_FLAGS",
    "CHarness",
    "build_harness",
    "plant_step_function",
    "text_size",
    "undefined_symbols",
    "FLOAT_TOLERANCE",
    "ExportResult",
    "export_controller",
    "TestVectors",
    "closed_loop_vectors",
    "plant_states",
    "read_vectors_csv",
    "write_vectors_csv",
]
