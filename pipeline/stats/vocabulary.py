"""The label values of a study's tables, in the order its outputs list them.

The statistics library knows no study's names: the study kind passes its ``Vocabulary`` (the
shoulder kind's comes from its protocol: tasks, conditions, muscles), output rows are sorted by
it (values outside it after, alphabetically) and a compared table's conditions must be among its
conditions.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Vocabulary:
    """Value orders of the label columns ``task``, ``condition``, ``muscle``, ``metric``, ``axis``."""

    task: tuple[str, ...] = ()
    condition: tuple[str, ...] = ()
    muscle: tuple[str, ...] = ()
    metric: tuple[str, ...] = ()
    axis: tuple[str, ...] = ("", "x", "y", "z")

    def order(self, column: str) -> tuple[str, ...] | None:
        """The order of ``column``'s values; None for a column that is not a label column."""
        return getattr(self, column) if column in _COLUMNS else None


_COLUMNS = ("task", "condition", "muscle", "metric", "axis")
