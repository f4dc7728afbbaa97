"""The shoulder study's comparisons (Pan et al. 2023, III-F) and the paper replication, built on the statistics library (pipeline.stats)."""
