"""The ``climb`` command (console script ``climb = cluster.commands.cli:main``; also ``python -m
cluster.commands.cli``).

Subcommands::

    climb train CONFIG [--set KEY=VALUE ...] [--address ADDR] [--logdir DIR] [--resume RUN [--copy-to DIR]]
                [--no-progress]
    climb eval RUN_OR_CHECKPOINT [--episodes N] [--course PRESET|variant-ANGLE-SEED] [--level KEY=VALUE ...]
               [--video out.mp4] [--video-frames N] [--seed S]
    climb submit CONFIG --address http://HOST:8265 [--set KEY=VALUE ...] [--logdir DIR] [--no-wait]
    climb report RUN_OR_SWEEP [--out DIR] [--episodes N] [--slopes ...] [--variants SEEDS] [--no-policy]
    climb sweep CONFIG [--seeds S ...] [--grid KEY=V1,V2 ...] [--set KEY=VALUE ...] [--name NAME]
                [--address ADDR | --num-cpus N] [--max-concurrent N] [--scheduler none|asha|pbt] [--metric M]
                [--mutate KEY=V1,V2 ...] [--perturb-steps N] [--resume SWEEP]
    climb configs [show NAME]           list the shipped experiments, or print one (to copy and edit)
    climb envs | climb preview ...      (from climb.cli: list the environments, render a course)
    climb --version

CONFIG is a YAML file or the name of a shipped experiment (``climb train default``; see
:mod:`cluster.config.shipped`).

``train`` runs in local single-node mode by default (an embedded Ray sized to the machine);
``--address auto`` (or the RAY_ADDRESS variable) joins a running cluster instead.

Invalid configs, overrides or checkpoints print one line ``climb: error: ...`` and exit with code 2
(no traceback), before any Ray actor starts; so does any other ValueError (bad input found later, e.g.
more workers than the cluster has CPUs). ``CLIMB_DEBUG=1`` shows the traceback instead.

Each subcommand imports the modules it needs when it runs (the one place in the project that imports
inside functions): ``climb --help`` and ``climb envs`` then start without loading torch and Ray,
which take seconds.

Long file: one handler and one parser per subcommand; they stay here because only this module may import
inside functions (a handler in a module of its own would load torch, Ray or Ray Tune at ``climb --help``).
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as _dt
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from climb.cli import check_output_file
from climb.cli import register as register_env_commands
from cluster import __version__
from cluster.config import shipped
from cluster.errors import (
    CheckpointError,
    ConfigError,
    LearnerDiedError,
    LevelRejectedError,
    WorkersLostError,
)

__all__ = ["build_parser", "continue_line", "main", "resolve_run_dir"]

EXIT_USAGE = 2


class _UsageError(Exception):
    """Raised by subcommands for a one-line error with exit code 2."""


# ------------------------------------------------------------------------------------------------
# train
# ------------------------------------------------------------------------------------------------


def resolve_run_dir(cfg: Any, resume: str | None) -> tuple[Path, Path | None]:
    """Run folder and checkpoint to resume from.

    A new run goes to ``logging.logdir / (logging.run_name or "<name>-<UTC timestamp>")``. A resumed run
    continues in the folder of the checkpoint it resumes (so its TensorBoard curves continue); RUN may
    be a run folder (its newest checkpoint is used), its checkpoints/ folder, or a checkpoint file.
    """
    from cluster.outputs.checkpoint import CHECKPOINT_DIR, latest_checkpoint

    if resume is not None:
        path = Path(resume)
        if path.is_dir():
            ckpt = latest_checkpoint(path)
            if ckpt is None:
                raise _UsageError(f"--resume {resume}: no checkpoint (ckpt_*.pt) in this folder")
        elif path.is_file():
            ckpt = path
        else:
            raise _UsageError(f"--resume {resume}: no such run folder or checkpoint file")
        run_dir = ckpt.parent.parent if ckpt.parent.name == CHECKPOINT_DIR else ckpt.parent
        return run_dir, ckpt
    name = cfg.logging.run_name or f"{cfg.name}-{_dt.datetime.now(_dt.UTC).strftime('%Y%m%d-%H%M%S')}"
    run_dir = Path(cfg.logging.logdir) / name
    suffix = 1
    while run_dir.exists():  # two runs started within the same second
        suffix += 1
        run_dir = Path(cfg.logging.logdir) / f"{name}-{suffix}"
    return run_dir, None


def check_copy_to(run_dir: Path, dest: Path) -> None:
    """``--copy-to DEST`` names a new folder outside the run folder (a usage error otherwise)."""
    if dest.exists():
        raise _UsageError(f"--copy-to {dest}: already exists; name a new folder")
    if dest.resolve().is_relative_to(run_dir.resolve()):
        raise _UsageError(f"--copy-to {dest}: inside the run folder {run_dir}; name a folder outside it")


def copy_run(run_dir: Path, resume: Path, dest: Path, step: int) -> tuple[Path, Path]:
    """Copy the run folder ``run_dir`` to the new folder ``dest`` and return (dest, the copy of ``resume``);
    ``step`` is the env step of ``resume`` (its counters, which the caller has already read).

    ``climb train --resume RUN --copy-to DEST`` continues a run in a copy, leaving RUN as it was (a results
    folder kept in git, a run to branch from twice): a resume writes events, config and checkpoints into its
    run folder and rotates the old checkpoints out (``checkpoint.keep``). Everything but RUN's event files is
    copied; DEST names RUN instead (:data:`cluster.outputs.tb.COPIED_FROM`), so TensorBoard draws RUN's
    steps once (RUN up to the resumed step, DEST from there) while ``climb report DEST`` reads the whole
    curve. The copy is made under a temporary name next to ``dest`` and renamed at the end, so an interrupted
    copy never looks like a run folder.
    """
    import shutil

    from cluster.outputs.tb import write_copied_from

    check_copy_to(run_dir, dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    partial = dest.with_name(f".{dest.name}.partial-{os.getpid()}")
    shutil.rmtree(partial, ignore_errors=True)
    shutil.copytree(run_dir, partial, symlinks=True, ignore=shutil.ignore_patterns("events.out.tfevents.*"))
    write_copied_from(partial, run_dir, step)
    partial.rename(dest)
    return dest, dest / resume.relative_to(run_dir)


def _cmd_train(args: argparse.Namespace) -> int:
    from cluster.config.loader import load_config

    cfg = load_config(args.config, args.set)  # before torch, MuJoCo and Ray load: a typo costs no seconds
    from cluster.outputs.run_folder import write_run_config
    from cluster.runtime.driver import train_prepared
    from cluster.runtime.prepare import prepare

    if args.logdir is not None:
        cfg = dataclasses.replace(cfg, logging=dataclasses.replace(cfg.logging, logdir=str(args.logdir)))
    run_dir, resume = resolve_run_dir(cfg, args.resume)
    if args.copy_to is not None and resume is None:
        raise _UsageError("--copy-to needs --resume RUN (the run to copy and continue)")
    if args.copy_to is not None:
        check_copy_to(run_dir, Path(args.copy_to))
    # The one validation pass (env kwargs, every level of the curriculum, the action space, the transfer
    # source of a fresh run or the checkpoint of a resumed one), before the run folder is written and before
    # Ray starts; the run trusts what it returns.
    setup = prepare(cfg, run_dir, resume)
    if resume is not None and args.logdir is not None:
        print(f"climb: note: --logdir is ignored with --resume (the run continues in {run_dir})",
              file=sys.stderr)
    address = args.address or os.environ.get("RAY_ADDRESS") or None
    if args.copy_to is not None:
        run_dir, resume = copy_run(run_dir, resume, Path(args.copy_to), int(setup.counters["total_steps"]))
        setup = setup.moved_to(run_dir)
    try:
        write_run_config(run_dir, cfg, "--copy-to" if args.copy_to else "--resume" if resume else
                         "--logdir / logging.logdir")
    except ValueError as err:
        raise _UsageError(str(err)) from None
    print(f"climb: run folder {run_dir}" + (f" (resuming {resume})" if resume else ""), flush=True)
    try:
        result = train_prepared(setup, address=address, progress=not args.no_progress)
    except (LearnerDiedError, WorkersLostError) as err:
        print(f"climb: error: {err}", file=sys.stderr)
        print(continue_line(run_dir, cfg.train.total_steps), file=sys.stderr)
        return 1
    except LevelRejectedError as err:  # a config error found by the workers' envs: exit 2
        print(f"climb: error: {err}", file=sys.stderr)
        print(continue_line(run_dir, cfg.train.total_steps), file=sys.stderr)
        return EXIT_USAGE
    _print_summary("train", result)
    # Ctrl-C / SIGTERM: the driver already wrote a checkpoint; 130 tells scripts the run is not finished
    if isinstance(result, dict) and result.get("interrupted"):
        print(continue_line(run_dir, cfg.train.total_steps), flush=True)
        return 130
    return 0


def continue_line(run_dir: Path, total_steps: int) -> str:
    """What a run that ended early saved, and the command that continues it: ``climb: saved ... (env step N
    of M); continue with: climb train RUN/config.yaml --resume RUN`` (or that nothing was saved)."""
    import json

    from cluster.outputs.checkpoint import latest_checkpoint

    ckpt = latest_checkpoint(run_dir)
    if ckpt is None:
        return (f"climb: no checkpoint was written in {run_dir} (checkpoint.every iterations, none reached); "
                "start again with the same command")
    try:
        steps = json.loads(ckpt.with_suffix(".json").read_text())["counters"]["total_steps"]
        at = f" (env step {steps} of {total_steps})"
    except (OSError, ValueError, KeyError, TypeError):
        at = ""
    config = run_dir / "config.yaml"
    return f"climb: saved {ckpt}{at}; continue with: climb train {config} --resume {run_dir}"


# ------------------------------------------------------------------------------------------------
# sweep
# ------------------------------------------------------------------------------------------------


def _cmd_sweep(args: argparse.Namespace) -> int:
    from cluster.runtime import sweep as sw

    if args.resume is not None:
        if args.config is not None:
            raise _UsageError("--resume SWEEP continues a sweep as it was planned; give no CONFIG with it")
        sweep_dir = Path(args.resume)
        if not (sweep_dir / "sweep.json").is_file():
            raise _UsageError(f"--resume {sweep_dir}: not a sweep folder (no sweep.json)")
        configs, trials = (), ()
    else:
        if args.config is None:
            raise _UsageError("give the CONFIG to sweep (or --resume SWEEP)")
        if args.max_concurrent < 0:
            raise _UsageError(f"--max-concurrent: {args.max_concurrent} is outside [0, inf)")
        from cluster.config.loader import load_config
        from cluster.runtime.factory import check_env

        try:
            trials = sw.plan_trials(args.seeds, sw.parse_grid(args.grid))
        except ValueError as err:
            raise _UsageError(str(err)) from None
        base = load_config(args.config, args.set)
        logdir = Path(args.logdir or base.logging.logdir)
        name = args.name or f"{base.name}-sweep-{_dt.datetime.now(_dt.UTC).strftime('%Y%m%d-%H%M%S')}"
        sweep_dir = logdir / name
        if sweep_dir.exists():
            raise _UsageError(f"{sweep_dir}: already exists; continue it with climb sweep --resume "
                              f"{sweep_dir}, or give another --name")
        configs = sw.sweep_configs(args.config, args.set, trials, sweep_dir)
        checked: list[Any] = []
        for cfg in configs:  # env kwargs and levels, once per distinct env and curriculum
            key = (cfg.env, cfg.curriculum)
            if key not in checked:
                check_env(cfg)
                checked.append(key)
        print(f"climb: sweep folder {sweep_dir}: {len(trials)} trials ({', '.join(t.name for t in trials)})",
              flush=True)
    address = args.address or os.environ.get("RAY_ADDRESS") or None
    try:
        mutations = sw.parse_grid(args.mutate, flag="--mutate")
    except ValueError as err:
        raise _UsageError(str(err)) from None
    rows = sw.run_sweep(sweep_dir, configs, trials, address=address, resume=args.resume is not None,
                        max_concurrent=args.max_concurrent, scheduler=args.scheduler, metric=args.metric,
                        grace_steps=args.grace_steps, max_failures=args.max_failures, mutations=mutations,
                        perturb_steps=args.perturb_steps, num_cpus=args.num_cpus)
    for row in rows:
        extra = f"  ({row['error']})" if row["error"] else ""
        print(f"sweep: {row['name']:<24} {row['status']:<8} env_steps={row['env_steps']:.0f} "
              f"level_mean={row['level_mean']:.3g} episode_return={row['episode_return']:.4g} "
              f"eval_max_level_climbed={row['eval_max_level_climbed']:.3g}{extra}")
    print(f"climb: report over the trials: climb report {sweep_dir}; curves: tensorboard --logdir "
          f"{sweep_dir}")
    if sweep_done(rows, args.scheduler):
        return 0
    print(f"climb: continue with: climb sweep --resume {sweep_dir}", file=sys.stderr)
    return 1


def sweep_done(rows: list[dict[str, Any]], scheduler: str) -> bool:
    """Whether a sweep's trials are done: each finished, or (ASHA) stopped by the scheduler. PBT stops
    none (it copies and mutates), so an unfinished trial there means the sweep was interrupted."""
    if all(row["status"] == "finished" for row in rows):
        return True
    return scheduler == "asha" and all(row["status"] in ("finished", "unfinished") for row in rows)


# ------------------------------------------------------------------------------------------------
# eval
# ------------------------------------------------------------------------------------------------

def _cmd_eval(args: argparse.Namespace) -> int:
    from cluster.runtime import evaluate as ev

    if args.episodes < 1:
        raise _UsageError(f"--episodes: {args.episodes} is outside [1, inf)")
    if args.video_frames < 1:
        raise _UsageError(f"--video-frames: {args.video_frames} is outside [1, inf)")
    try:
        if args.video is not None:
            check_output_file("--video", args.video)
        level = dict(_parse_level(item) for item in args.level)
        result = ev.evaluate(args.path, episodes=args.episodes, course=args.course, video=args.video,
                             level=level, video_frames=args.video_frames,
                             seed=args.seed)
    except ValueError as err:  # bad --course for this run, ... (ConfigError is a ValueError too)
        raise _UsageError(str(err)) from None
    print(ev.format_report(result))
    return 0


def _parse_level(text: str) -> tuple[str, Any]:
    """``"slope_deg=36"`` -> ``("slope_deg", 36)`` (the value is YAML, as with --set)."""
    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise _UsageError(f"--level {text!r}: expected KEY=VALUE, e.g. --level slope_deg=36")
    try:
        return key.strip(), yaml.safe_load(raw)
    except yaml.YAMLError:
        raise _UsageError(f"--level {text!r}: {raw!r} is not a YAML value") from None


def _print_summary(title: str, result: Any, first: Sequence[str] = ()) -> None:
    if not isinstance(result, dict):
        return
    keys = [k for k in first if k in result] + [k for k in result if k not in first]
    for key in keys:
        value = result[key]
        if isinstance(value, float):
            print(f"{title}: {key:>16} = {value:.4g}")
        elif isinstance(value, (int, str, bool, Path)) or value is None:
            print(f"{title}: {key:>16} = {value}")


# ------------------------------------------------------------------------------------------------
# submit
# ------------------------------------------------------------------------------------------------


def _cmd_submit(args: argparse.Namespace) -> int:
    from cluster.commands.submit import submit_train, wait_for_job

    job_id = submit_train(args.config, args.address, overrides=args.set, logdir=args.logdir,
                          python=args.python, echo=lambda note: print(f"climb: {note}", file=sys.stderr))
    print(f"climb: submitted job {job_id}")
    print(f"climb: follow it with: ray job logs --follow {job_id} --address {args.address}")
    print(f"climb: stop it with:   ray job stop {job_id} --address {args.address}")
    if args.no_wait:
        return 0
    result = wait_for_job(args.address, job_id, follow=lambda chunk: print(chunk, end="", flush=True))
    print(f"climb: job {job_id} finished: {result['status']}")
    return 0 if result["status"] == "SUCCEEDED" else 1


# ------------------------------------------------------------------------------------------------
# configs
# ------------------------------------------------------------------------------------------------


def _cmd_configs(args: argparse.Namespace) -> int:
    if args.action == "show":
        if not args.name:
            raise _UsageError("configs show: give the NAME of an experiment (`climb configs` lists them)")
        sys.stdout.write(shipped.path_of(args.name).read_text())
        return 0
    if args.name:
        raise _UsageError(f"configs: unexpected {args.name!r}; did you mean `climb configs show {args.name}`")
    width = max(len(n) for n in shipped.names())
    for name in shipped.names():
        print(f"{name:<{width}}  {shipped.describe(name)}")
    print(f"\n`climb train NAME` runs one; `climb configs show NAME > my.yaml` copies one to edit "
          f"(files in {shipped.CONFIG_DIR})")
    return 0


# ------------------------------------------------------------------------------------------------
# parser
# ------------------------------------------------------------------------------------------------


def _cmd_report(args: argparse.Namespace) -> int:
    from cluster.commands.report import DEFAULT_SLOPES, parse_seeds, report, runs_in

    if args.episodes < 1:
        raise _UsageError(f"--episodes: {args.episodes} is outside [1, inf)")
    try:
        runs_in(args.path)
        seeds = parse_seeds(args.variants) if args.variants else ()
        out = Path(args.out) if args.out else Path(args.path) / "report"
        command = "climb report " + " ".join(sys.argv[2:]) if sys.argv[1:2] == ["report"] else ""
        slopes = () if args.no_policy else (args.slopes or DEFAULT_SLOPES)
        md = report(args.path, out, slopes=slopes, episodes=args.episodes,
                    variant_seeds=seeds, angles=args.angles, command=command)
    except ValueError as err:  # not a run folder, bad --variants, ...
        raise _UsageError(str(err)) from None
    print(f"climb: wrote {md} and {md.parent / 'curves.png'}")
    return 0


def _add_report_parser(sub) -> None:
    p = sub.add_parser("report", help="curves, the final policy's level grid (and variant family) of a run, "
                                      "or of a folder of runs with the aggregate over them")
    p.add_argument("path", metavar="RUN_OR_SWEEP", help="a run folder, or a folder of run folders")
    p.add_argument("--out", default=None, help="folder for report.md and curves.png (default: PATH/report)")
    p.add_argument("--episodes", type=int, default=5, help="deterministic episodes per slope (default 5)")
    p.add_argument("--slopes", type=float, nargs="+", default=None,
                   help="the level grid's slopes in degrees (default: the headline ladder's, 0 10 20 25 30 "
                        "33 36 40 45)")
    p.add_argument("--variants", default=None, metavar="SEEDS",
                   help="also the variant family at --angles, e.g. 1000-1009 (seeds no training uses)")
    p.add_argument("--angles", type=float, nargs="+", default=[0.0, 10.0, 20.0, 30.0, 36.0],
                   help="steepest slopes of the variants (degrees)")
    p.add_argument("--no-policy", action="store_true", help="curves and event-file facts only (no episodes)")
    p.set_defaults(func=_cmd_report)


def _add_sweep_parser(sub) -> None:
    p = sub.add_parser("sweep", help="several runs of an experiment (seeds, a grid of overrides) as Ray Tune "
                                     "trials, on one machine or a cluster (needs the [tune] extra)")
    p.add_argument("config", nargs="?", default=None, help="experiment YAML or shipped name")
    p.add_argument("--seeds", type=int, nargs="+", default=[0], help="train.seed of the trials (default 0)")
    p.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2",
                   help="a config field and its values; the trials are every combination with the seeds "
                        "(repeatable)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config field of every trial (repeatable)")
    p.add_argument("--name", default=None, help="sweep folder name (default: <config name>-sweep-<UTC time>)")
    p.add_argument("--logdir", default=None, help="parent of the sweep folder (default: logging.logdir)")
    p.add_argument("--address", default=None,
                   help="Ray cluster to join ('auto' or HOST:PORT; default: RAY_ADDRESS, else embedded Ray)")
    p.add_argument("--max-concurrent", type=int, default=0,
                   help="at most this many trials at once (default 0: as many as the cluster holds)")
    p.add_argument("--num-cpus", type=int, default=None,
                   help="logical CPUs of the embedded Ray (default: the machine's); more than the cores runs "
                        "more trials at once, each slower (no --address)")
    p.add_argument("--scheduler", default="none", choices=["none", "asha", "pbt"],
                   help="asha: stop trials that trail the others at the same env step; pbt: population-based "
                        "training, the trailing trials copy a leading one's state and go on with its "
                        "settings mutated (--mutate) (default none)")
    p.add_argument("--metric", default="level_mean",
                   choices=["level_mean", "episode_return", "eval_return", "eval_max_level_climbed"],
                   help="what the scheduler maximises (default level_mean)")
    p.add_argument("--grace-steps", type=int, default=0,
                   help="asha: env steps every trial gets before it can be stopped (default: a tenth of "
                        "the total); pbt: before its first perturbation (default 0)")
    p.add_argument("--mutate", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="pbt: a config field and the values it may take (repeatable)")
    p.add_argument("--perturb-steps", type=int, default=0,
                   help="pbt: env steps between perturbations (default: a tenth of the total)")
    p.add_argument("--max-failures", type=int, default=2,
                   help="retries of a failed trial, each from its newest checkpoint (default 2)")
    p.add_argument("--resume", default=None, metavar="SWEEP",
                   help="continue an interrupted sweep (its unfinished trials from their checkpoints)")
    p.set_defaults(func=_cmd_sweep)


def _add_eval_parser(sub) -> None:
    p = sub.add_parser("eval", help="evaluate a trained policy, optionally writing a video")
    p.add_argument("path", metavar="RUN_OR_CHECKPOINT",
                   help="run folder (its newest checkpoint) or checkpoint file")
    p.add_argument("--episodes", type=int, default=10, help="evaluation episodes (default 10)")
    p.add_argument("--course", default=None,
                   help="course preset, or variant-ANGLE-SEED (a course of the variant family: random "
                        "grooves, friction and length, 1-3 slopes) to evaluate on (default: the trained env)")
    p.add_argument("--level", action="append", default=[], metavar="KEY=VALUE",
                   help="reset option laid over the run's level (the options all its levels set alike), "
                        "e.g. --level slope_deg=36 (repeatable)")
    p.add_argument("--video", default=None, metavar="OUT.mp4",
                   help="write an mp4 of the episodes, one after the other, up to --video-frames frames")
    p.add_argument("--video-frames", type=int, default=600,
                   help="video length in frames (default 600: 30 s of simulated time for the Ant)")
    p.add_argument("--seed", type=int, default=0, help="seed of the evaluation episodes")
    p.set_defaults(func=_cmd_eval)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="climb",
        description="Train simulated legged robots to climb with RL, on one machine or a Ray cluster.",
    )
    parser.add_argument("--version", action="version", version=f"climb-rl {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("train", help="train an experiment (local single-node Ray unless --address)")
    p.add_argument("config", help="experiment YAML or shipped name, e.g. configs/default.yaml or default")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config field, e.g. --set algo.max_kl=0.02 (repeatable)")
    p.add_argument("--address", default=None,
                   help="Ray cluster to join ('auto' or HOST:PORT; default: RAY_ADDRESS, else embedded Ray)")
    p.add_argument("--logdir", default=None, help="parent folder of run folders (overrides logging.logdir)")
    p.add_argument("--resume", default=None, metavar="RUN",
                   help="run folder or checkpoint to resume (continues in that run folder)")
    p.add_argument("--copy-to", default=None, metavar="DIR",
                   help="with --resume: copy the run folder to the new folder DIR and continue there, "
                        "leaving RUN as it was")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (log lines only)")
    p.set_defaults(func=_cmd_train)

    _add_eval_parser(sub)
    _add_report_parser(sub)
    _add_sweep_parser(sub)

    p = sub.add_parser("submit", help="submit `climb train CONFIG` as a Ray job to a running cluster")
    p.add_argument("config", help="experiment YAML (anywhere: one outside the uploaded sources travels "
                                  "resolved in the job's environment) or a shipped name")
    p.add_argument("--address", required=True, help="Ray job server, e.g. http://HOST:8265")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="config override (repeatable)")
    p.add_argument("--logdir", default=None,
                   help="run folder parent on the cluster, on storage it keeps (default: logging.logdir "
                        "resolved here when the head runs on this machine, else runs/ of the job's temporary "
                        "working dir, with a warning)")
    p.add_argument("--python", default=None,
                   help="interpreter of the job entrypoint (default: this python when the cluster's head "
                        "runs on this machine, else the cluster's climb)")
    p.add_argument("--no-wait", action="store_true", help="return after submitting instead of following logs")
    p.set_defaults(func=_cmd_submit)

    p = sub.add_parser("configs", help="list the shipped experiments, or print one with `show NAME`")
    p.add_argument("action", nargs="?", choices=["list", "show"], default="list")
    p.add_argument("name", nargs="?", default=None, help="experiment name (for show)")
    p.set_defaults(func=_cmd_configs)

    register_env_commands(sub)  # envs, preview
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code (0 ok, 1 failure, 2 usage/validation error, 130 interrupted)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ConfigError, CheckpointError, _UsageError) as err:
        print(f"climb: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except ValueError as err:
        # Bad input found later (a --course the run cannot use, more workers than the cluster has
        # CPUs, ...): the messages name the field, so one line is enough. CLIMB_DEBUG=1 shows the
        # traceback for when a ValueError is a bug rather than bad input.
        if os.environ.get("CLIMB_DEBUG"):
            raise
        print(f"climb: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except ConnectionError as err:
        print(f"climb: error: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("climb: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
