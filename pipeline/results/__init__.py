"""The results tables' machinery: table specs, ``make_table``, the shared qc.csv, the data-dictionary renderer and the Parquet and wide forms; each kind declares its own tables."""
