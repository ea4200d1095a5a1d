"""Benchmarking search agents: the resumable sweep runner, its store, reports and race view.

- :mod:`.runner`: :class:`Settings`, :func:`run_sweep` (local or Ray backend);
- :mod:`.store`: ``runs.jsonl`` with quarantine of broken lines;
- :mod:`.report`: ERT, runtime ECDFs, fight matrix and a CSV (:func:`write_report`);
- :mod:`.race`: one Rerun recording of the agents racing on one task.
"""

from .report import load_records, write_report
from .runner import Job, Settings, run_job, run_sweep
from .store import RunStore

__all__ = [
    "Job",
    "RunStore",
    "Settings",
    "load_records",
    "run_job",
    "run_sweep",
    "write_report",
]
