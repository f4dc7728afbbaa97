"""The reports of exocompat: HTML (Jinja2) and PDF (WeasyPrint, from the same HTML) with figures.

``builder`` is the one report builder (sections of blocks, figures, HTML + PDF) that every
report uses: the study report (``build.study_report`` / ``build.build_report``), the arm-swing
report (``pipeline.kinds.armswing.report``) and the device kinematics report
(``pipeline.robot.report``). Modules: ``methods`` (Methods text from the protocol),
``figure_registry`` (which figures the study report has), ``paper_figures`` and ``figures``
(Figs. 8-10 of Pan et al., IEEE TNSRE 2023), ``figure_output`` (each figure drawn once to SVG,
PDF, PNG and its files; the worker pool that draws them during a run), ``pdf_figures`` (the PDF
laid out, then the figures stamped in as vectors), ``representative`` (which subject the
single-subject figures show), ``results`` and ``qc`` (table views), ``table_layout`` (column
widths and splits for print), ``provenance_view``, ``views`` (formats), ``templates/`` (the
template and stylesheet, package data).
"""
