"""Escaped HTML tables for the Jupyter summaries (``_repr_html_``) of recordings and runs.

Every value is escaped: labels and metadata come from files and may hold markup.
"""

from __future__ import annotations

from html import escape


def table_html(headers: list[str], rows: list[list[object]]) -> str:
    """A ``<table>`` with one header row and one row per entry of ``rows``, all cells escaped."""
    head = "".join(f"<th>{escape(h)}</th>" for h in headers)
    body = "".join(
        "<tr>" + "".join(f"<td>{escape(str(v))}</td>" for v in row) + "</tr>" for row in rows
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"
