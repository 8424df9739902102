"""Submit training runs to a running Ray cluster through Ray's job API.

``climb submit CONFIG --address http://HOST:8265`` uploads the repository as the job's runtime-env
``working_dir`` (run folders, virtual environments, git data and checkpoints excluded) and starts
``climb train CONFIG ...`` as the job's entrypoint on the head node; inside the job ``RAY_ADDRESS``
points at the cluster, so ``climb train`` joins it instead of starting an embedded Ray.

Which program runs the entrypoint: on a real cluster the image must have this package installed
(docker/Dockerfile does ``pip install .``), so the entrypoint is the ``climb`` console script. For a
cluster on this very machine (address host 127.0.0.1 or localhost) the job runs
``<this python> -m cluster.cli train ...`` instead, because the Ray processes started from a virtual
environment do not necessarily have its ``bin/`` on their PATH. ``python=`` overrides either choice.

The plain Ray CLI does the same without this module::

    ray job submit --address http://HOST:8265 --working-dir . -- climb train configs/default.yaml
"""

from __future__ import annotations

import asyncio
import shlex
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

from ray.job_submission import JobSubmissionClient

from cluster.build import check_env
from cluster.config import load_config
from cluster.errors import ConfigError

__all__ = [
    "DEFAULT_EXCLUDES",
    "TERMINAL_STATES",
    "JobResult",
    "build_runtime_env",
    "job_excludes",
    "repo_root",
    "submit_entrypoint",
    "submit_train",
    "train_entrypoint",
    "wait_for_job",
]

_EXCLUDED_DIRS = (".venv", "venv", ".git", "runs", "__pycache__", ".pytest_cache", ".ruff_cache")
DEFAULT_EXCLUDES: tuple[str, ...] = (
    # the bare name makes Ray skip the whole folder; "name/" alone matches only the files inside it,
    # which Ray then checks one by one (slow for a virtual environment)
    *_EXCLUDED_DIRS,
    *(f"{d}/" for d in _EXCLUDED_DIRS),
    "*.pt",
    "*.egg-info/",
    "*.mp4",
)
"""gitignore-style patterns left out of the uploaded working dir (Ray also honours .gitignore)."""

TERMINAL_STATES = ("SUCCEEDED", "FAILED", "STOPPED")


def repo_root() -> Path:
    """The folder holding this project's pyproject.toml (the default working dir of a job).

    Falls back to the current folder when the package is installed without its sources.
    """
    root = Path(__file__).resolve().parents[1]
    return root if (root / "pyproject.toml").is_file() else Path.cwd()


def build_runtime_env(working_dir: str | Path, excludes: Iterable[str] = DEFAULT_EXCLUDES,
                      env_vars: dict[str, str] | None = None) -> dict[str, Any]:
    """Ray runtime env: ``{"working_dir": ..., "excludes": [...], "env_vars": {...}}``."""
    working_dir = Path(working_dir).resolve()
    if not working_dir.is_dir():
        raise ValueError(f"working_dir: {str(working_dir)!r} is not a folder")
    # Unbuffered output so `ray job logs --follow` shows the progress lines as they happen.
    variables = {"PYTHONUNBUFFERED": "1", **(env_vars or {})}
    return {"working_dir": str(working_dir), "excludes": list(excludes), "env_vars": variables}


def _is_local(address: str) -> bool:
    host = urlparse(address if "://" in address else f"http://{address}").hostname
    return host in ("127.0.0.1", "localhost", "::1")


def train_entrypoint(config: str, overrides: Sequence[str] = (), logdir: str | None = None,
                     python: str | None = None) -> str:
    """Shell command of the job: ``climb train CONFIG --set ...`` (or ``PYTHON -m cluster.cli train ...``)."""
    program = ["climb"] if python is None else [python, "-m", "cluster.cli"]
    args = [*program, "train", config]
    for item in overrides:
        args += ["--set", item]
    if logdir is not None:
        args += ["--logdir", logdir]
    return shlex.join(args)


def _client(address: str):
    try:
        return JobSubmissionClient(address)
    except Exception as err:  # ConnectionError, RuntimeError, ... depending on what is (not) listening
        raise ConnectionError(f"--address {address}: cannot reach the Ray job server ({err})") from None


def submit_entrypoint(address: str, entrypoint: str, working_dir: str | Path | None = None,
                      excludes: Iterable[str] = DEFAULT_EXCLUDES, env_vars: dict[str, str] | None = None,
                      metadata: dict[str, str] | None = None, submission_id: str | None = None) -> str:
    """Submit any shell ``entrypoint`` with the repository as working dir; returns the job id."""
    runtime_env = build_runtime_env(working_dir or repo_root(), excludes, env_vars)
    return _client(address).submit_job(
        entrypoint=entrypoint, runtime_env=runtime_env, metadata=metadata, submission_id=submission_id
    )


def submit_train(config_path: str | Path, address: str, overrides: Sequence[str] = (),
                 logdir: str | None = None, working_dir: str | Path | None = None,
                 python: str | None = None, submission_id: str | None = None) -> str:
    """Validate the config locally, then submit ``climb train CONFIG`` as a Ray job.

    Args:
        config_path: YAML inside ``working_dir`` (the job sees the uploaded copy, by relative path), or
            the name of a shipped experiment (passed on as it is).
        address: job server, e.g. ``http://HOST:8265``.
        overrides: ``--set`` strings passed on to the job (checked here first).
        logdir: ``--logdir`` for the job. Without it runs land in ``runs/`` of the job's temporary copy
            of the working dir: give a path on storage the cluster keeps (a volume) for real runs.
        working_dir: folder to upload; default :func:`repo_root`.
        python: interpreter of the entrypoint; default this python for a local address, else ``climb``.

    Returns:
        The job id (submission id).

    Raises:
        ConfigError: invalid config or overrides (before anything is uploaded).
        ConfigError: also when the config file is not inside the working dir.
        ConnectionError: nothing answers at ``address``.
    """
    cfg = load_config(config_path, overrides)
    check_env(cfg)  # fail here, not after the upload
    checkpoint = cfg.transfer.checkpoint
    if checkpoint is not None and not Path(checkpoint).is_absolute():
        # the job resolves it inside the uploaded copy, which never holds runs/ or *.pt files
        raise ConfigError(
            f"transfer.checkpoint: {checkpoint!r} is a relative path, which the job would look for in its "
            "uploaded copy of the working dir (run folders and *.pt files are not uploaded); give an "
            "absolute path on storage the cluster's nodes see, e.g. --set transfer.checkpoint=/runs/<run>"
        )
    root = Path(working_dir or repo_root()).resolve()
    if Path(config_path).is_file():
        try:
            job_config = Path(config_path).resolve().relative_to(root).as_posix()
        except ValueError:
            raise ConfigError(
                f"config: {str(config_path)!r} is outside the uploaded working dir {str(root)!r}; put it "
                "inside"
            ) from None
    else:  # a shipped experiment's name: the job's climb has the same shipped files
        job_config = str(config_path)
    if python is None and _is_local(address):
        python = sys.executable
    entrypoint = train_entrypoint(job_config, overrides, logdir, python)
    return submit_entrypoint(
        address, entrypoint, root, excludes=job_excludes(root, cfg.logging.logdir, logdir),
        metadata={"config": job_config}, submission_id=submission_id,
    )


def job_excludes(root: str | Path, *logdirs: str | None) -> list[str]:
    """:data:`DEFAULT_EXCLUDES` plus every given run folder root that lies inside ``root``.

    Run folders under another name than ``runs/`` (``logging.logdir``, ``--logdir``) hold event files,
    videos and configs that must not be uploaded with the code either.
    """
    root = Path(root).resolve()
    excludes = list(DEFAULT_EXCLUDES)
    for folder in dict.fromkeys(d for d in logdirs if d):
        try:
            inside = (root / folder).resolve().relative_to(root).as_posix()
        except ValueError:
            continue  # outside the working dir: not uploaded anyway
        if inside not in (".", "") and inside not in _EXCLUDED_DIRS:
            excludes += [f"/{inside}", f"/{inside}/"]
    return excludes


class JobResult(dict):
    """``{"job_id", "status", "logs"}`` of a finished (or timed-out) job."""


def wait_for_job(address: str, job_id: str, timeout: float | None = None, poll: float = 1.0,
                 follow: Callable[[str], None] | None = None) -> JobResult:
    """Wait until the job reaches SUCCEEDED, FAILED or STOPPED (or ``timeout`` seconds pass).

    Args:
        follow: called with each new chunk of the job's log while waiting (e.g. ``print``); None to
            only poll the status.

    Returns:
        JobResult with the final status string (``"TIMEOUT"`` after ``timeout``) and the full log.
    """
    client = _client(address)
    deadline = None if timeout is None else time.monotonic() + timeout
    if follow is not None:
        async def _tail() -> None:
            async for chunk in client.tail_job_logs(job_id):
                follow(chunk)

        try:
            remaining = None if deadline is None else max(0.0, deadline - time.monotonic())
            asyncio.run(asyncio.wait_for(_tail(), remaining))
        except TimeoutError:
            pass
    status = str(client.get_job_status(job_id))
    while status.split(".")[-1] not in TERMINAL_STATES:
        if deadline is not None and time.monotonic() > deadline:
            status = "TIMEOUT"
            break
        time.sleep(poll)
        status = str(client.get_job_status(job_id))
    return JobResult(job_id=job_id, status=status.split(".")[-1], logs=client.get_job_logs(job_id))
