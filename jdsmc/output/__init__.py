"""Outputs: atomic files and the output directory's manifest, the C export and its golden vectors, its FMU,
python-control interop. The figures are :mod:`jdsmc.output.plots` (imported on demand: matplotlib)."""

from __future__ import annotations

from jdsmc.output._c_names import PREFIX, c_files, check_prefix, prefixed
from jdsmc.output._c_step import pid_step_c, power_c, smc_step_c, switch_c
from jdsmc.output._export import (
    EXPORTABLE,
    GOLDEN,
    GOLDEN32,
    HEADER,
    SOURCE,
    CExport,
    alpha_tables,
    export_c,
    export_c_texts,
    flat_coef,
)
from jdsmc.output._export_schedule import PID_COEF, SMC_COEF, alpha_table_c, c_literal, coef_fields, schedule_c
from jdsmc.output._fmu import FMU_DOUBLE, FMU_FLOAT, FmuExport, export_fmu, fmi_headers
from jdsmc.output._golden import COLUMNS, HARNESS_C, golden_q, golden_runs, write_golden
from jdsmc.output._interop import LoopStateSpace, to_statespace
from jdsmc.output._io import (
    LOCK,
    MANIFEST,
    OutputError,
    atomic_path,
    check_ownership,
    claim_out_dir,
    output_dir,
    read_manifest,
    release_out_dirs,
    remove_at_commit,
    to_jsonable,
    write_csv,
    write_json,
    write_text,
)
from jdsmc.output._manifest import stamp, unchanged

__all__ = ["atomic_path", "remove_at_commit", "write_json", "write_csv", "to_jsonable", "write_text", "output_dir", "claim_out_dir", "release_out_dirs", "OutputError", "read_manifest", "check_ownership", "MANIFEST", "LOCK", "stamp", "unchanged", "PREFIX", "c_files", "check_prefix", "prefixed", "switch_c", "power_c", "smc_step_c", "pid_step_c", "schedule_c", "alpha_table_c", "c_literal", "coef_fields", "SMC_COEF", "PID_COEF", "export_c", "export_c_texts", "export_fmu", "FmuExport", "FMU_FLOAT", "FMU_DOUBLE", "fmi_headers", "alpha_tables", "flat_coef", "CExport", "EXPORTABLE", "HEADER", "SOURCE", "GOLDEN", "GOLDEN32", "golden_runs", "golden_q", "COLUMNS", "HARNESS_C", "write_golden", "LoopStateSpace", "to_statespace"]
