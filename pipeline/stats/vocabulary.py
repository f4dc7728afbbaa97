"""The label values of a study's tables, in the order its outputs list them.

The statistics library knows no study's names: the study kind passes its ``Vocabulary`` (the
shoulder kind's comes from its protocol: tasks, conditions, muscles), output rows are sorted by
it (values outside it after, alphabetically) and a compared table's conditions must be among its
conditions. Its ``pairs`` and ``curves`` say what the waveform statistics (``pipeline.stats.spm``)
compare and on which curves.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Vocabulary:
    """Value orders of the label columns ``task``, ``condition``, ``muscle``, ``metric``, ``axis``.

    ``pairs``: the (first, second) conditions compared pairwise, in table order (comparison
    ``first-second``, tested as second minus first). ``curves``: the (quantity, axis, skip)
    curve families of a trajectories table, in table order, ``skip`` leading cycle points not
    tested (a curve that is an offset from its first point is zero there for everyone).
    """

    task: tuple[str, ...] = ()
    condition: tuple[str, ...] = ()
    muscle: tuple[str, ...] = ()
    metric: tuple[str, ...] = ()
    axis: tuple[str, ...] = ("", "x", "y", "z")
    pairs: tuple[tuple[str, str], ...] = ()
    curves: tuple[tuple[str, str, int], ...] = ()

    def order(self, column: str) -> tuple[str, ...] | None:
        """The order of ``column``'s values; None for a column that is not a label column."""
        return getattr(self, column) if column in _COLUMNS else None


_COLUMNS = ("task", "condition", "muscle", "metric", "axis")
