"""Export a study for sharing: a BIDS motion/EMG dataset, OpenSim .trc/.mot files, C3D files.

Every exporter reads the recordings through ``pipeline.recording.reader`` (read-only) and writes
each output file atomically; see docs/export.md.
"""
