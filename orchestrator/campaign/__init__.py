"""Scenario campaigns: a spec of factors expanded into cases, run on a local pool or a Dask
cluster, tabled and reported (see :mod:`.campaign`)."""
from .campaign import EXIT_PENDING, CampaignResult, run_campaign
from .spec import MAX_CASES, Spec, load_spec
from .synthesis import FAULT_FACTORS, GUST_FACTORS, Case
from .table import read_table, write_table
from .worker import SUMMARY_COLUMNS, TIMING_COLUMNS, run_case, summary_row
from .progress_log import read_progress
from .runners import MAX_ATTEMPTS

__all__ = ["run_campaign", "CampaignResult", "EXIT_PENDING", "load_spec", "Spec", "MAX_CASES",
           "Case", "FAULT_FACTORS", "GUST_FACTORS", "SUMMARY_COLUMNS", "TIMING_COLUMNS",
           "MAX_ATTEMPTS", "run_case", "summary_row", "read_progress", "read_table",
           "write_table"]
