"""The ``climb`` command (``cli``; console script ``climb = cluster.commands.cli:main``) and Ray job
submission (``submit``)."""
