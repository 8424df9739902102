"""Sweeps: several runs of one experiment (seeds, a grid of overrides) as Ray Tune trials.

``climb sweep CONFIG --seeds 0 1 2 [--grid KEY=V1,V2 ...]`` plans one trial per combination
(:func:`plan_trials`), validates every trial's config before Ray starts, and hands the trials to Ray Tune
(:func:`run_sweep`). Each trial is a whole ``climb train`` run (:func:`train_trial`): its learner and
workers live in the placement group Tune reserved for it (:func:`trial_bundles`: one bundle for the
learner, one per worker; ``workers.placement`` becomes the group's strategy), so Tune runs as many trials at
once as the cluster holds and queues the rest. The sweep folder::

    SWEEP/sweep.json            the plan: command, base config, every trial's overrides
    SWEEP/<trial>/              a run folder, exactly what ``climb train`` writes (config.yaml, events,
                                checkpoints/), named after what differs: ``seed=1``, ``clip_range=0.1,seed=0``
    SWEEP/tune-state/           Ray Tune's experiment state (what ``--resume`` restores)

``climb report SWEEP`` reads the run folders (curves, IQM over the trials); ``tensorboard --logdir SWEEP``
shows them side by side (Tune's own loggers are off, so only the runs' event files are there).

Interrupted (Ctrl-C, a lost driver): ``climb sweep --resume SWEEP`` restores Tune's state; a trial that had
not finished starts again and continues its run folder from its newest checkpoint (work since then is
lost: ``checkpoint.every`` sets how much), one that had finished is not run again. A trial that fails
(a lost node) is retried the same way up to ``max_failures`` times.

Schedulers: ``asha`` (Tune's ``ASHAScheduler`` on ``env_steps``) stops the trials whose ``metric`` trails the
others' at the same step, after ``grace_steps``; without one every trial runs to its ``train.total_steps``.
``pbt`` (Tune's ``PopulationBasedTraining`` on ``env_steps``): every ``perturb_steps`` env steps the trials
in the bottom quarter by ``metric`` copy the whole state of one in the top quarter (its newest checkpoint:
weights, optimizer, normalizer, curriculum levels) and go on with its settings, mutated: each ``--mutate KEY``
resampled from its values or moved to a neighbouring one. A trial hands Tune its newest checkpoint with
every report (``checkpoint.every`` sets how fresh a copied state is); a trial that copies another continues in
its own run folder from the copied checkpoint (its newer checkpoints are set aside, the copy is kept as
``pbt/from-<trial>-<file>``, and its ``config.yaml`` gets the mutated settings; TensorBoard draws its curve
on from the copied step). What each trial reports after every iteration:
:meth:`cluster.runtime.run.Run.progress_metrics`.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import ray
from ray import tune
from ray.tune.logger import CSVLoggerCallback, JsonLoggerCallback
from ray.tune.schedulers import ASHAScheduler, PopulationBasedTraining

from cluster.config.loader import apply_overrides, config_from_dict, config_to_dict, load_config
from cluster.config.sections import ExperimentConfig
from cluster.outputs.checkpoint import latest_checkpoint
from cluster.outputs.run_folder import write_run_config
from cluster.runtime.backend import PlacementGroupBackend
from cluster.runtime.driver import check_num_cpus, cpus_needed, init_ray, train

__all__ = ["PBT_DIR", "SCHEDULERS", "TUNE_STATE", "Trial", "parse_grid", "plan_trials", "run_sweep",
           "sweep_configs", "train_trial", "trial_bundles"]

#: the sub-folder of a sweep that holds Ray Tune's experiment state
TUNE_STATE = "tune-state"
SCHEDULERS = ("none", "asha", "pbt")
#: where a trial keeps the checkpoints PBT handed it from other trials
PBT_DIR = "pbt"
#: what every trial reports (``Run.progress_metrics``); ``metric`` names one of them
METRICS = ("level_mean", "episode_return", "eval_return", "eval_max_level_climbed")


@dataclasses.dataclass(frozen=True)
class Trial:
    """One run of a sweep: its folder name and the ``--set`` overrides that make it."""
    name: str
    overrides: tuple[str, ...]


# -- the plan ----------------------------------------------------------------------------------------


def parse_grid(items: Iterable[str], flag: str = "--grid") -> dict[str, list[str]]:
    """``["algo.clip_range=0.1,0.2"]`` -> ``{"algo.clip_range": ["0.1", "0.2"]}``; values stay YAML text
    (as with ``--set``), split at commas outside brackets (``KEY=[64,64],[256,256]`` is two values).
    ``flag`` is the option the errors name (``--grid``, ``--mutate``)."""
    grid: dict[str, list[str]] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        key = key.strip()
        values = _split_values(raw)
        if not sep or not key or not values or any(not v for v in values):
            raise ValueError(f"{flag} {item!r}: expected KEY=V1,V2,..., e.g. {flag} algo.clip_range=0.1,0.2")
        if key in grid:
            raise ValueError(f"{flag} {key}: given twice; list all its values in one {flag}")
        if key == "train.seed":
            raise ValueError(f"{flag} train.seed: use --seeds for the seeds")
        grid[key] = values
    return grid


def _split_values(raw: str) -> list[str]:
    values, depth, current = [], 0, []
    for ch in raw:
        depth += ch in "[{"
        depth -= ch in "]}"
        if ch == "," and depth == 0:
            values.append("".join(current).strip())
            current = []
        else:
            current.append(ch)
    values.append("".join(current).strip())
    return values


def plan_trials(seeds: Sequence[int], grid: Mapping[str, Sequence[str]] | None = None) -> list[Trial]:
    """One trial per combination of the grid's values and the seeds, named after them (the last part of a
    dotted key when that is unambiguous): ``clip_range=0.1,seed=0``."""
    grid = dict(grid or {})
    if not seeds:
        raise ValueError("--seeds: give at least one seed")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds {list(seeds)}: a seed is repeated")
    short = {key: key.rsplit(".", 1)[-1] for key in grid}
    if len(set(short.values())) != len(short) or "seed" in short.values():
        short = {key: key for key in grid}
    trials = []
    for values in itertools.product(*grid.values()):
        for seed in seeds:
            parts = [f"{short[k]}={_plain(v)}" for k, v in zip(grid, values, strict=True)] + [f"seed={seed}"]
            overrides = tuple(f"{k}={v}" for k, v in zip(grid, values, strict=True)) + (f"train.seed={seed}",)
            trials.append(Trial(",".join(parts), overrides))
    return trials


def _plain(value: str) -> str:
    """A grid value as a folder-name part: ``[64, 64]`` -> ``64x64``; no path separators or spaces."""
    text = value.replace(" ", "").strip("[]{}").replace(",", "x")
    return "".join(ch if ch.isalnum() or ch in "._-+" else "_" for ch in text) or "_"


def sweep_configs(config: str, overrides: Sequence[str], trials: Sequence[Trial],
                  sweep_dir: Path) -> list[ExperimentConfig]:
    """Every trial's validated config: ``config`` + ``overrides`` + the trial's own, writing into
    ``sweep_dir / trial.name`` (a ``ConfigError`` names the field of the trial that is wrong)."""
    out = []
    for trial in trials:
        extra = (f"logging.logdir={sweep_dir}", f"logging.run_name={trial.name}")
        out.append(load_config(config, [*overrides, *trial.overrides, *extra]))
    return out


def trial_bundles(cfg: ExperimentConfig) -> tuple[list[dict[str, float]], str]:
    """The placement group a trial of ``cfg`` asks Tune for: the learner's bundle (one CPU, and a GPU with
    ``train.device: cuda``), then one per worker (``workers.cpus_per_worker`` and ``workers.resources``);
    and its strategy (``SPREAD`` or ``PACK``, from ``workers.placement``). The trial's own process (the
    driver of its run, which mostly waits) asks for nothing."""
    w = cfg.workers
    learner = {"CPU": 1.0, **({"GPU": 1.0} if cfg.train.device == "cuda" else {})}
    worker = {"CPU": float(w.cpus_per_worker), **{k: float(v) for k, v in w.resources.items()}}
    return [learner] + [dict(worker) for _ in range(w.num_workers)], \
        "SPREAD" if w.placement == "spread" else "PACK"


# -- one trial (in a Ray Tune trial actor) -------------------------------------------------------------


def train_trial(config: dict[str, Any], specs: dict[str, dict[str, Any]]) -> None:
    """Ray Tune's function trainable: one run of the sweep, reporting ``Run.progress_metrics`` after every
    iteration. The trial is the one Tune names (``config["trial"]`` at its start; PBT hands a trial another's
    config), ``specs[name]`` its resolved config (a dict) and run folder; the other keys of ``config`` are
    ``--set`` overrides on it (PBT's mutations). The run continues from the checkpoint Tune hands over (PBT:
    another trial's) or else from its folder's newest (a restored sweep, a retried trial)."""
    trial = specs[_current_trial(config)]
    overrides = [f"{k}={v}" for k, v in config.items() if k != "trial"]
    cfg = config_from_dict(apply_overrides(trial["config"], overrides))
    run_dir = Path(trial["run_dir"])
    resume = _handed_checkpoint(run_dir) or (latest_checkpoint(run_dir) if run_dir.is_dir() else None)
    write_run_config(run_dir, cfg, f"sweep trial {trial['name']}")
    bundles, _ = trial_bundles(cfg)
    backend = PlacementGroupBackend(ray.util.get_current_placement_group(), bundles)
    with_checkpoints = trial.get("scheduler") == "pbt"
    train(cfg, run_dir, resume=resume, progress=False, backend=backend,
          on_iteration=lambda run: _report(run, with_checkpoints))


def _current_trial(config: dict[str, Any]) -> str:
    context = tune.get_context()
    name = context.get_trial_name() if context is not None else None
    return name or config["trial"]


def _handed_checkpoint(run_dir: Path) -> Path | None:
    """The checkpoint file Tune hands this trial (PBT: another trial's newest), copied into ``run_dir/pbt/``
    unless it is this run folder's own; None when Tune hands none."""
    handed = tune.get_checkpoint()
    if handed is None:
        return None
    with handed.as_directory() as folder:
        file = latest_checkpoint(folder)
        if file is None:
            return None
        origin = Path(json.loads((Path(folder) / "origin.json").read_text())["run_dir"])
        own = run_dir / "checkpoints" / file.name
        if origin == run_dir and own.is_file():
            return own
        kept = run_dir / PBT_DIR / f"from-{origin.name}-{file.name}"
        kept.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(file, kept)
        return kept


def _report(run, with_checkpoint: bool) -> None:
    """``Run.progress_metrics`` to Tune; for PBT with the run's newest checkpoint, at every report.

    PBT takes a leading trial's state from the result of the report at which it perturbs (Tune's
    function trainables "save" by handing back their last report), so a report without a checkpoint
    there is a skipped exploit ("no checkpoint for trial ..."): each report carries the newest one,
    up to ``checkpoint.every`` iterations old."""
    metrics = run.progress_metrics()
    written = run.last_checkpoint
    if not with_checkpoint or written is None:
        tune.report(metrics)
        return
    with tempfile.TemporaryDirectory() as folder:
        shutil.copy2(written, Path(folder) / Path(written).name)
        (Path(folder) / "origin.json").write_text(json.dumps({"run_dir": str(run.run_dir)}))
        tune.report(metrics, checkpoint=tune.Checkpoint.from_directory(folder))


def _trial_name(trial) -> str:
    return trial.config["trial"]


def _trainable(specs: list[dict[str, Any]]):
    """``train_trial`` with every trial's spec (in Ray's object store, not in Tune's trial table) and the
    resources of each (:func:`trial_bundles`)."""
    by_name = {spec["name"]: spec for spec in specs}
    placement = {}
    for name, spec in by_name.items():
        bundles, strategy = trial_bundles(config_from_dict(spec["config"]))
        placement[name] = tune.PlacementGroupFactory([{}] + bundles, strategy=strategy)
    return tune.with_resources(tune.with_parameters(train_trial, specs=by_name),
                               lambda config: placement[config["trial"]])


# -- the sweep (in the driver) -------------------------------------------------------------------------


def run_sweep(sweep_dir: Path, configs: Sequence[ExperimentConfig] = (), trials: Sequence[Trial] = (),
              address: str | None = None, resume: bool = False, max_concurrent: int = 0,
              scheduler: str = "none", metric: str = "level_mean", grace_steps: int = 0,
              max_failures: int = 2, verbose: int = 1, mutations: Mapping[str, Sequence[str]] | None = None,
              perturb_steps: int = 0, num_cpus: int | None = None) -> list[dict[str, Any]]:
    """Run (or, ``resume``, restore and finish) the sweep's trials on Ray Tune; one result per trial.

    Args:
        sweep_dir: the sweep folder (module docstring); a new sweep writes ``sweep.json`` there first.
        configs, trials: from :func:`sweep_configs` and :func:`plan_trials` (a restored sweep reads them
            from Tune's state).
        address: Ray cluster to join; None uses ``$RAY_ADDRESS`` or starts an embedded Ray sized to the
            machine and to the largest trial.
        max_concurrent: at most this many trials at once (0: as many as the cluster holds).
        scheduler, metric, grace_steps: see the module docstring (``metric`` is maximised).
        mutations, perturb_steps: ``pbt`` only: the config fields PBT mutates and their values (YAML text,
            as for ``--set``), and how many env steps apart it perturbs (0: a tenth of the total).
        max_failures: retries of a failed trial (each continues from its run folder's checkpoint).
        num_cpus: the embedded Ray's logical CPUs (None: the machine's, at least the largest trial's); more
            than the cores runs more trials at once, each slower (their learners wait while workers collect).

    Returns:
        ``[{"name", "run_dir", "status", "error", **last metrics}]`` in the plan's order (``status``: see
        :func:`_result_row`)
    """
    os.environ.setdefault("TUNE_DISABLE_AUTO_CALLBACK_LOGGERS", "1")  # see _new_tuner's callbacks
    sweep_dir = Path(sweep_dir).resolve()
    state = sweep_dir / TUNE_STATE
    if resume:
        if not tune.Tuner.can_restore(str(state)):
            raise ValueError(f"--resume {sweep_dir}: no Ray Tune state ({TUNE_STATE}/) to restore here")
        specs = json.loads((sweep_dir / "sweep.json").read_text())["trials"]
        largest = max((config_from_dict(s["config"]) for s in specs), key=cpus_needed)
    else:
        largest = max(configs, key=cpus_needed)
    check_num_cpus(largest, address or os.environ.get("RAY_ADDRESS") or None, num_cpus)
    if not resume:
        specs = _write_plan(sweep_dir, configs, trials, scheduler, metric, mutations or {})
    started_ray = init_ray(largest, address, num_cpus)
    try:
        if resume:
            tuner = tune.Tuner.restore(str(state), trainable=_trainable(specs), resume_unfinished=True,
                                       resume_errored=True)
        else:
            tuner = _new_tuner(sweep_dir, specs, configs, max_concurrent, scheduler, metric, grace_steps,
                               max_failures, verbose, dict(mutations or {}), perturb_steps)
        grid = tuner.fit()
    finally:
        if started_ray:
            ray.shutdown()
    results = {Path(r.path).name: r for r in grid if r.path}
    return [_result_row(results.get(spec["name"]), spec) for spec in specs]


def _write_plan(sweep_dir: Path, configs, trials, scheduler: str, metric: str,
                mutations: Mapping[str, Sequence[str]]) -> list[dict[str, Any]]:
    """Check the settings and write ``sweep.json`` (atomically); the trials' specs."""
    if scheduler not in SCHEDULERS:
        raise ValueError(f"--scheduler: {scheduler!r} is not one of {', '.join(SCHEDULERS)}")
    if metric not in METRICS:
        raise ValueError(f"--metric: {metric!r} is not one of {', '.join(METRICS)}")
    if not trials or len(trials) != len(configs):
        raise ValueError("a sweep needs one config per trial, and at least one trial")
    if (scheduler == "pbt") != bool(mutations):
        raise ValueError("--mutate goes with --scheduler pbt, and pbt needs at least one --mutate KEY=V1,V2")
    if scheduler == "pbt" and len(trials) < 2:
        raise ValueError("--scheduler pbt: a population needs at least 2 trials (--seeds, --grid)")
    for key, values in mutations.items():  # every value must make a valid config of every trial
        for config in configs:
            for value in values:
                config_from_dict(config_to_dict(config), [f"{key}={value}"])
    specs = [{"name": t.name, "overrides": list(t.overrides), "run_dir": str(sweep_dir / t.name),
              "config": config_to_dict(c), "scheduler": scheduler}
             for t, c in zip(trials, configs, strict=True)]
    sweep_dir.mkdir(parents=True, exist_ok=True)
    tmp = sweep_dir / ".sweep.json.tmp"
    tmp.write_text(json.dumps({"trials": specs, "scheduler": scheduler, "metric": metric,
                               "mutations": {k: list(v) for k, v in mutations.items()}}, indent=1))
    os.replace(tmp, sweep_dir / "sweep.json")
    return specs


def _new_tuner(sweep_dir: Path, specs, configs, max_concurrent, scheduler, metric, grace_steps,
               max_failures, verbose, mutations: dict[str, Sequence[str]], perturb_steps: int):
    sched = None
    max_t = min(c.train.total_steps for c in configs)
    if scheduler == "asha":
        sched = ASHAScheduler(time_attr="env_steps", metric=metric, mode="max", max_t=max_t,
                              grace_period=grace_steps or max(1, max_t // 10), reduction_factor=2)
    elif scheduler == "pbt":
        sched = PopulationBasedTraining(time_attr="env_steps", metric=metric, mode="max",
                                        perturbation_interval=perturb_steps or max(1, max_t // 10),
                                        burn_in_period=grace_steps,
                                        hyperparam_mutations={k: list(v) for k, v in mutations.items()})
    initial = {spec["name"]: {k: _yaml_text(_field(spec["config"], k)) for k in mutations} for spec in specs}
    space: dict[str, Any] = {"trial": tune.grid_search([spec["name"] for spec in specs])}
    for key in mutations:  # each trial starts from its own config's value (PBT needs the key there)
        space[key] = tune.sample_from(lambda s, key=key: initial[s.config["trial"]][key])
    return tune.Tuner(
        _trainable(specs),
        param_space=space,
        tune_config=tune.TuneConfig(scheduler=sched, max_concurrent_trials=max_concurrent or None,
                                    trial_name_creator=_trial_name, trial_dirname_creator=_trial_name,
                                    reuse_actors=False),
        # Tune's result files beside its state, and no TensorBoard files of its own: the runs write theirs
        run_config=tune.RunConfig(name=TUNE_STATE, storage_path=str(sweep_dir), verbose=verbose,
                                  callbacks=[JsonLoggerCallback(), CSVLoggerCallback()],
                                  # PBT copies from the newest; a few more for trials that lag behind
                                  checkpoint_config=tune.CheckpointConfig(num_to_keep=4),
                                  failure_config=tune.FailureConfig(max_failures=max_failures)),
    )


def _field(data: Mapping[str, Any], key: str) -> Any:
    for part in key.split("."):
        data = data[part]
    return data


def _yaml_text(value: Any) -> str:
    """A config value as ``--set`` text (what PBT's mutation values are)."""
    return json.dumps(value) if isinstance(value, (list, dict, str)) else str(value)


def _result_row(result, trial: dict[str, Any]) -> dict[str, Any]:
    """A trial's row: ``status`` is ``finished`` (its total reached), ``error``, ``unfinished`` (stopped by
    ASHA, or by an interruption: ``--resume`` runs those on) or ``not started``."""
    reported = (result.metrics or {}) if result is not None else {}
    metrics = {k: float(reported.get(k, math.nan)) for k in ("env_steps", *METRICS)}
    total = trial["config"]["train"]["total_steps"]
    error = None
    if result is not None and result.error is not None:
        status, error = "error", " ".join(str(result.error).split())[:300]
    elif metrics["env_steps"] >= total:
        status = "finished"
    elif math.isnan(metrics["env_steps"]):
        status = "not started"
    else:
        status = "unfinished"
    return {"name": trial["name"], "run_dir": trial["run_dir"], "status": status, "error": error, **metrics}
