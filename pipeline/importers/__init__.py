"""Importers of recordings labs already have: XDF, NDI Track CSV, C3D, generic CSV (docs/import.md)."""
