"""The cross-robot benchmark: the sweep, its cache, its executors (local processes, Dask)."""

from ofsmc.bench.executors import EXECUTORS, RowCache, run_rows
from ofsmc.bench.sweep import (
    DEFAULT_CONTROLLERS,
    DEFAULT_ROBOTS,
    BenchRow,
    format_table,
    make_rows,
    parse_controller,
    result_row,
    run_row,
)

__all__ = ["DEFAULT_CONTROLLERS", "DEFAULT_ROBOTS", "EXECUTORS", "BenchRow", "RowCache",
           "format_table", "make_rows", "parse_controller", "result_row", "run_row", "run_rows"]
