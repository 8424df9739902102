"""Ray and the user's surface of climb-rl, in rooms by job:

* ``config/``: YAML + overrides -> one checked, frozen run description. ``loader`` (load_config, --set),
  ``sections`` (the config dataclasses), ``typed`` (a dataclass built from plain data), ``registry`` (the
  algorithms by name), ``shipped`` (the YAML experiments in ``configs/``), ``reference`` (docs/config.md).
* ``runtime/``: a run. ``driver`` (train), ``prepare`` (resume, spaces, specs before any actor), ``run`` (the
  actors and shared state), ``loops`` (sync / async), ``pool`` (the workers), ``actors`` (worker and learner
  and their Ray shells), ``backend`` (Ray or in-process), ``factory`` (a config into envs, spaces, algorithm,
  worker policy), ``transfer``, ``evaluate``, ``background``, ``perf``.
* ``outputs/``: what a run leaves. ``checkpoint``, ``tb`` (TensorBoard), ``tags`` (every metric name),
  ``video``, ``report`` (climb report).
* ``commands/``: the ``climb`` command (``cli``) and Ray job submission (``submit``).
* ``errors``: the exceptions every room raises.

Arrows point down: commands -> runtime -> outputs -> config (and everything -> errors); nothing imports
commands.
"""

__version__ = "0.2.0"
"""The package version: pyproject.toml reads it from here (``dynamic = ["version"]``), ``climb --version``
prints it."""
