"""The public names of the study runner (``pipeline.runner.study``), kept here for callers.

``run_study(study_root, out_dir, ...)`` runs any kind of study (``pipeline.kinds``) and returns
a ``RunResult``; ``write_report`` writes the shoulder-compatibility study's report.
"""

from pipeline.kinds.shoulder import write_report
from pipeline.runner.study import RunResult, run_study

__all__ = ["RunResult", "run_study", "write_report"]
