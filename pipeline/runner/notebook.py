"""HTML summary of a study run for Jupyter (``RunResult._repr_html_``, ``pipeline.runner.study``).

Recordings and streams carry their own summaries (``pipeline.recording.types``). Every value is
escaped: labels come from files and may hold markup.
"""

from __future__ import annotations

from html import escape

from pipeline.core.html_table import table_html


def run_html(result) -> str:
    """One study run: study, protocol, excluded count, cache use and each table's row count.

    result: a ``pipeline.runner.study.RunResult`` (not imported: the runner imports this module).
    """
    rows = [[name, len(table)] for name, table in result.tables.items()]
    return (
        f"<p><b>{escape(str(result.study.root))}</b>: protocol {escape(result.protocol.name)}, "
        f"{len(result.study.subjects)} subject(s), {result.n_errors} qc error row(s), "
        f"{len(result.input_sha256)} input file(s), cache {result.cache_hits} hit(s) / "
        f"{result.cache_misses} miss(es)</p>" + table_html(["table", "rows"], rows)
    )
