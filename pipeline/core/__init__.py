"""Core: errors, atomic writes, progress, rotations, clock mapping, trial-label characters, TOML writing, units (imports nothing of the pipeline above it)."""
