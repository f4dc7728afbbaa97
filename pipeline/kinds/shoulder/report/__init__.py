"""The shoulder study's report: its sections, figures and Methods text, built with the reporting toolkit (pipeline.reporting)."""
