"""Fleet-scale batch scoring on Dask distributed (`sentinel batch`).

Dask is imported only when a batch actually runs (the `fleet` extra).
"""

from .cluster import check_workers, default_workers, open_client
from .discover import BagRef, discover_bags
from .jobs import BagJob, JobResult, config_hash, fingerprint, job_state, run_job
from .run import BatchRun, plan_jobs, run_batch
from .stats import bag_stats, bag_stats_from_csv
from .summary import collect, summarize, write_summary

__all__ = [
    "BagJob",
    "BagRef",
    "BatchRun",
    "JobResult",
    "bag_stats",
    "bag_stats_from_csv",
    "check_workers",
    "collect",
    "config_hash",
    "default_workers",
    "discover_bags",
    "fingerprint",
    "job_state",
    "open_client",
    "plan_jobs",
    "run_batch",
    "run_job",
    "summarize",
    "write_summary",
]
