"""A training run: the driver (``driver``), what it prepares before any actor starts (``prepare``), the run's
actors and shared state (``run``), the driver loops (``loops``), the worker pool (``pool``), the worker and
learner actors (``actors``) on Ray or in-process (``backend``), a config turned into objects (``factory``),
transfer, evaluation, background jobs and the speed readings (``perf``)."""
