"""The results tables' contract: names, columns, row order, the data dictionary and the Parquet and wide forms."""
