"""The study runner: plans of per-trial tasks (``plan``) and the executors that run them."""
