"""Ray driver, configs and command line of climb-rl (the ``climb`` command lives in :mod:`cluster.cli`)."""

__version__ = "0.2.0"
"""The package version: pyproject.toml reads it from here (``dynamic = ["version"]``), ``climb --version``
prints it."""
