"""Study kinds: what a kind of study records, how its trials are analysed and reported."""
