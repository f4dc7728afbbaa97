"""exocompat: kinematic-compatibility study pipeline (import package ``pipeline``).

The public Python API (docs/api.md) is imported lazily, so ``import pipeline`` stays cheap:

- ``load_recording(path)``: one trial's MCAP file as a ``Recording`` of ``Stream`` arrays.
- ``analyse_trial(recording, protocol, ...)``: one trial's analysis, its rows as DataFrames.
- ``run_study(study_root, out_dir, ...)``: a whole study's tables (and report).
- ``Cycles``: time-normalised cycles of a signal with their boundaries.
- ``load_protocol(name_or_path)``: a validated protocol.

Diagnostics go to the ``logging.getLogger("exocompat")`` logger (debug level; silent by default).
"""

import logging
from importlib import import_module

from pipeline._version import __version__

logging.getLogger("exocompat").addHandler(logging.NullHandler())

# public name -> module defining it, imported on first use
_LAZY = {
    "load_recording": "pipeline.recording.reader",
    "analyse_trial": "pipeline.kinds.shoulder.one_trial",
    "TrialResult": "pipeline.kinds.shoulder.one_trial",
    "run_study": "pipeline.runner.study",
    "Cycles": "pipeline.stages.cycles",
    "load_protocol": "pipeline.kinds",
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str):
    if name not in _LAZY:
        raise AttributeError(f"module 'pipeline' has no attribute {name!r}")
    return getattr(import_module(_LAZY[name]), name)


def __dir__() -> list[str]:
    return sorted(__all__)
