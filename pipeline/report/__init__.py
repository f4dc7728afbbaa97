"""The study report: HTML (Jinja2) and PDF (WeasyPrint, from the same HTML) with figures.

Entry point: ``pipeline.report.build.build_report``. Modules: ``methods`` (Methods text from the
protocol), ``figure_registry`` (which figures the report has), ``paper_figures`` and ``figures``
(Figs. 8-10 of Pan et al., IEEE TNSRE 2023), ``figure_output`` (each figure drawn once to SVG,
PDF, PNG and its files), ``pdf_figures`` (the PDF with the figures stamped in as vectors),
``representative`` (which subject the single-subject figures show), ``results`` and ``qc``
(table views), ``table_layout`` (column widths and splits for print), ``provenance_view``,
``views`` (formats), ``templates/`` (the template and stylesheet, package data).
"""
