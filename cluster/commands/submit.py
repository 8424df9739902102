"""Submit training runs to a running Ray cluster through Ray's job API.

``climb submit CONFIG --address http://HOST:8265`` uploads the repository as the job's runtime-env
``working_dir`` (run folders, virtual environments, git data and checkpoints excluded) and starts
``climb train CONFIG ...`` as the job's entrypoint on the head node; inside the job ``RAY_ADDRESS``
points at the cluster, so ``climb train`` joins it instead of starting an embedded Ray. A CONFIG outside
the repository (your own experiment file), or any CONFIG of a climb installed without its sources (which
uploads nothing), travels as the resolved config in the job's environment (``CLIMB_JOB_CONFIG``; the job
runs ``climb train env:CLIMB_JOB_CONFIG``).

Which program runs the entrypoint: on a real cluster the image must have this package installed
(docker/Dockerfile installs it), so the entrypoint is the ``climb`` console script. For a cluster whose
head runs on this very machine the job runs ``<this python> -m cluster.commands.cli train ...`` instead,
because the Ray processes started from a virtual environment do not necessarily have its ``bin/`` on their
PATH. "On this machine" is decided from what the cluster reports about its head node (its hostname, node IP
and session folder, see :func:`head_is_local`), not from the address: ``http://127.0.0.1:8265`` may be a
port-forward to a pod or a container. ``python=`` overrides either choice.

Where the run folder goes: ``--logdir`` when given. Without it, a job on a head on this machine writes
under ``logging.logdir`` resolved here (``./runs`` of the folder ``climb submit`` runs in); a job on a
remote head writes under ``runs/`` of its temporary copy of the working dir, which Ray deletes with the
session, so :func:`submit_train` warns and a real run should pass ``--logdir`` on shared storage.

The plain Ray CLI does the same without this module::

    ray job submit --address http://HOST:8265 --working-dir . -- climb train configs/default.yaml
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import shlex
import socket
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import yaml
from ray.exceptions import AuthenticationError
from ray.job_submission import JobSubmissionClient
from ray.util import get_node_ip_address
from ray.util.state import list_nodes

from cluster.config.loader import ENV_PREFIX, config_to_dict, load_config
from cluster.errors import ConfigError
from cluster.runtime.factory import check_env

__all__ = [
    "DEFAULT_EXCLUDES",
    "TERMINAL_STATES",
    "JobResult",
    "build_runtime_env",
    "cluster_head",
    "head_is_local",
    "job_excludes",
    "local_addresses",
    "repo_root",
    "same_machine",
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


def repo_root() -> Path | None:
    """The folder holding this project's pyproject.toml (the default working dir of a job), or None when
    the package is installed without its sources (then a job uploads nothing: the cluster's image has the
    package, and the config travels in the job's environment)."""
    root = Path(__file__).resolve().parents[2]
    return root if (root / "pyproject.toml").is_file() else None


def build_runtime_env(working_dir: str | Path, excludes: Iterable[str] = DEFAULT_EXCLUDES,
                      env_vars: dict[str, str] | None = None) -> dict[str, Any]:
    """Ray runtime env: ``{"working_dir": ..., "excludes": [...], "env_vars": {...}}``."""
    working_dir = Path(working_dir).resolve()
    if not working_dir.is_dir():
        raise ValueError(f"working_dir: {str(working_dir)!r} is not a folder")
    # Unbuffered output so `ray job logs --follow` shows the progress lines as they happen.
    variables = {"PYTHONUNBUFFERED": "1", **(env_vars or {})}
    return {"working_dir": str(working_dir), "excludes": list(excludes), "env_vars": variables}


log = logging.getLogger(__name__)


def cluster_head(address: str, timeout: float = 20.0, poll: float = 0.5) -> dict[str, str | None] | None:
    """What the cluster at ``address`` reports about its head node.

    Returns ``{"hostname", "node_ip", "session_dir"}`` (a value None where this Ray does not report it),
    or None when no head node is listed within ``timeout`` seconds (a head lists itself a few seconds
    after its job server answers). Asks the dashboard's node summary (hostname, IP and session folder of
    every node), else the state API (node IP only).

    Raises:
        ConnectionError: nothing answers at ``address``.
    """
    client = _client(address)
    deadline = time.monotonic() + timeout
    while True:
        head = _head_from_summary(client) or _head_from_state_api(address)
        if head is not None or time.monotonic() > deadline:
            return head
        time.sleep(poll)


def _head_from_summary(client) -> dict[str, str | None] | None:
    try:
        resp = client._do_request("GET", "/nodes?view=summary")
        nodes = resp.json()["data"]["summary"] if resp.status_code == 200 else []
    except Exception:  # another Ray's dashboard without this endpoint, or an answer of another shape
        return None
    for node in nodes:
        raylet = node.get("raylet") or {}
        if raylet.get("isHeadNode") and raylet.get("state", "ALIVE") == "ALIVE":
            return {"hostname": node.get("hostname") or raylet.get("nodeManagerHostname"),
                    "node_ip": node.get("ip") or raylet.get("nodeManagerAddress"),
                    "session_dir": raylet.get("sessionDir")}
    return None


def _head_from_state_api(address: str) -> dict[str, str | None] | None:
    try:
        nodes = list_nodes(address=address, filters=[("is_head_node", "=", True)],
                           raise_on_missing_output=False)
    except Exception:
        return None
    alive = [n for n in nodes if str(n.state) == "ALIVE"]
    return {"hostname": None, "node_ip": alive[0].node_ip, "session_dir": None} if alive else None


def local_addresses() -> set[str]:
    """This machine's IP addresses as a Ray node would report them: loopback, the address Ray picks for a
    node started here (``ray.util.get_node_ip_address``) and those the hostname resolves to."""
    found = {"127.0.0.1", "::1"}
    try:
        found.add(get_node_ip_address())
    except Exception:  # no route at all: loopback only
        pass
    try:
        found.update(str(info[4][0]) for info in socket.getaddrinfo(socket.gethostname(), None))
    except OSError:
        pass
    return found


def same_machine(head: dict[str, str | None], hostname: str | None = None,
                 addresses: set[str] | None = None) -> bool:
    """Whether the head node described by ``head`` (see :func:`cluster_head`) runs on this machine.

    Yes when its session folder (if reported) exists on this filesystem and its node IP is one of this
    machine's addresses or its hostname is this machine's. The session folder
    (``/tmp/ray/session_<time>_<pid>`` on the head) tells a container or pod apart even when it shares
    this machine's network and name; without it, both the IP and the hostname (where reported) must match.
    """
    hostname = socket.gethostname() if hostname is None else hostname
    addresses = local_addresses() if addresses is None else addresses
    ip_ok = head.get("node_ip") in addresses
    host_ok = head.get("hostname") == hostname
    if head.get("session_dir"):
        return Path(str(head["session_dir"])).is_dir() and (ip_ok or host_ok)
    return ip_ok and (host_ok or head.get("hostname") is None)


def head_is_local(address: str, timeout: float = 20.0) -> bool | None:
    """True/False: the head of the cluster at ``address`` runs (not) on this machine; None: unknown."""
    head = cluster_head(address, timeout=timeout)
    return None if head is None else same_machine(head)


def train_entrypoint(config: str, overrides: Sequence[str] = (), logdir: str | None = None,
                     python: str | None = None) -> str:
    """Shell command of the job: ``climb train CONFIG --set ...`` (or ``PYTHON -m cluster.commands.cli
    train ...``)."""
    program = ["climb"] if python is None else [python, "-m", "cluster.commands.cli"]
    args = [*program, "train", config]
    for item in overrides:
        args += ["--set", item]
    if logdir is not None:
        args += ["--logdir", logdir]
    return shlex.join(args)


def _client(address: str):
    try:
        return JobSubmissionClient(address)
    except AuthenticationError:  # a ConnectionError too: it must come first
        raise ConnectionError(
            f"--address {address}: the Ray job server refused this client's token: set RAY_AUTH_TOKEN to the "
            "cluster's (`ray get-auth-token` on the head prints it; docker/: `... exec ray-head ray "
            "get-auth-token`), or RAY_AUTH_MODE=disabled if the cluster runs without token authentication"
        ) from None
    except Exception as err:  # ConnectionError, RuntimeError, ... depending on what is (not) listening
        raise ConnectionError(f"--address {address}: cannot reach the Ray job server ({err})") from None


def submit_entrypoint(address: str, entrypoint: str, working_dir: str | Path | None = None,
                      excludes: Iterable[str] = DEFAULT_EXCLUDES, env_vars: dict[str, str] | None = None,
                      metadata: dict[str, str] | None = None, submission_id: str | None = None) -> str:
    """Submit any shell ``entrypoint`` with the repository as working dir (none when there are no sources);
    returns the job id."""
    root = working_dir or repo_root()
    if root is None:
        runtime_env = {"env_vars": {"PYTHONUNBUFFERED": "1", **(env_vars or {})}}
    else:
        runtime_env = build_runtime_env(root, excludes, env_vars)
    client = _client(address)
    with _quiet(PACKAGING_LOGGERS):
        return client.submit_job(
            entrypoint=entrypoint, runtime_env=runtime_env, metadata=metadata, submission_id=submission_id
        )


#: Ray's loggers that narrate the upload of the working dir, and the level below which they are quiet here:
#: "Creating a file package ...", "Uploading package gcs://...", "Ignoring upload ... .gitignore" (INFO), and
#: "Directory '.git' is now ignored by default ..." (a WARNING about a default the upload does not rely on:
#: ``job_excludes`` names what stays behind)
PACKAGING_LOGGERS = {"ray._private.runtime_env.packaging": logging.WARNING,
                     "ray._private.runtime_env.working_dir": logging.ERROR,
                     "ray.dashboard.modules.dashboard_sdk": logging.WARNING,
                     "ray.dashboard.modules.job.sdk": logging.WARNING}


@contextlib.contextmanager
def _quiet(levels: dict[str, int]):
    """Each named logger at least at its level while the block runs."""
    loggers = {logging.getLogger(name): level for name, level in levels.items()}
    before = {lg: lg.level for lg in loggers}
    for lg, level in loggers.items():
        lg.setLevel(max(lg.getEffectiveLevel(), level))
    try:
        yield
    finally:
        for lg, level in before.items():
            lg.setLevel(level)


def submit_train(config_path: str | Path, address: str, overrides: Sequence[str] = (),
                 logdir: str | None = None, working_dir: str | Path | None = None,
                 python: str | None = None, submission_id: str | None = None,
                 echo: Callable[[str], None] | None = None) -> str:
    """Validate the config locally, then submit ``climb train CONFIG`` as a Ray job.

    Args:
        config_path: YAML inside ``working_dir`` (the job reads the uploaded copy, by relative path), the
            name of a shipped experiment (passed on as it is), or any other YAML file: then the resolved
            config (overrides applied) travels in the job's environment (``CLIMB_JOB_CONFIG``, read by
            ``climb train env:CLIMB_JOB_CONFIG``), so a config of your own, and a pip-installed climb,
            submit from anywhere.
        address: job server, e.g. ``http://HOST:8265``.
        overrides: ``--set`` strings passed on to the job (checked here first).
        logdir: ``--logdir`` for the job. Without it: on a head on this machine, ``logging.logdir``
            resolved here (an absolute path); on a remote head the job's default, ``runs/`` of its
            temporary copy of the working dir, with a warning: give a path on storage the cluster keeps
            (a volume) for real runs.
        working_dir: folder to upload; default :func:`repo_root`.
        python: interpreter of the entrypoint; default this python when the cluster's head runs on this
            machine (:func:`head_is_local`), else ``climb``.
        echo: called with one-line notes (where the job runs, where its run folder goes, the warning);
            default: the module's logger.

    Returns:
        The job id (submission id).

    Raises:
        ConfigError: invalid config or overrides (before anything is uploaded).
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
    root = Path(working_dir) if working_dir is not None else repo_root()
    root = root.resolve() if root is not None else None
    env_vars: dict[str, str] = {}
    job_config = _uploaded_path(config_path, root)
    if job_config is None:  # outside the upload, or no sources to upload: ship the resolved config itself
        env_vars[CONFIG_ENV] = yaml.safe_dump(config_to_dict(cfg), sort_keys=False)
        job_config, overrides = ENV_PREFIX + CONFIG_ENV, ()
        (echo or log.warning)(f"{config_path} is not inside an uploaded source folder: the job gets the "
                              f"resolved config (overrides applied) in ${CONFIG_ENV}")
    python, logdir = _program_and_logdir(address, cfg.logging.logdir, python, logdir, echo or log.warning)
    entrypoint = train_entrypoint(job_config, overrides, logdir, python)
    excludes = job_excludes(root, cfg.logging.logdir, logdir) if root is not None else ()
    return submit_entrypoint(
        address, entrypoint, root, excludes=excludes, env_vars=env_vars,
        metadata={"config": str(config_path)}, submission_id=submission_id,
    )


#: The environment variable that carries a shipped config's YAML into the job (``climb train env:...``).
CONFIG_ENV = "CLIMB_JOB_CONFIG"


def _uploaded_path(config_path: str | Path, root: Path | None) -> str | None:
    """The config's path inside the uploaded ``root`` as the job sees it, a shipped name as it is, or None:
    a file outside ``root`` (or no ``root``: a pip-installed climb uploads no sources)."""
    if not Path(config_path).is_file():
        return str(config_path)  # a shipped experiment's name: the job's climb has the same shipped files
    if root is None:
        return None
    try:
        return Path(config_path).resolve().relative_to(root).as_posix()
    except ValueError:
        return None


def _program_and_logdir(address: str, configured_logdir: str, python: str | None, logdir: str | None,
                        echo: Callable[[str], None]) -> tuple[str | None, str | None]:
    """The entrypoint's interpreter and ``--logdir``, from where the cluster's head runs (asked only when
    one of them is not given)."""
    local = head_is_local(address) if python is None or logdir is None else None
    if python is None:
        if local:
            python = sys.executable
            echo(f"the cluster's head runs on this machine: the job runs {python} -m cluster.commands.cli")
        elif local is None:
            echo("could not tell whether the cluster's head runs on this machine (it lists no head node); "
                 "the job runs `climb` from the head's PATH (pass --python to choose)")
        else:
            echo("the cluster's head runs on another machine or in a container: the job runs its `climb`")
    if logdir is None:
        configured = Path(configured_logdir).expanduser()
        if local:
            logdir = str(configured.resolve())
            echo(f"run folder parent: {logdir} (logging.logdir on this machine; --logdir to change)")
        elif not configured.is_absolute():
            echo(f"warning: no --logdir: the job writes its run folder under {configured_logdir}/ of its "
                 "temporary copy of the working dir on the head, which Ray deletes with the session; pass "
                 "--logdir on storage the cluster keeps (e.g. --logdir /runs, the shared volume of docker/)")
    return python, logdir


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
