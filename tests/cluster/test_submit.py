"""Ray job submission: entrypoint and runtime env (fast), then a real `ray start --head` on 127.0.0.1 in a
temporary folder that accepts jobs, including `climb submit` of a tiny training run (slow)."""

from __future__ import annotations

import os
import shlex
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

os.environ.setdefault("OMP_NUM_THREADS", "1")

from cluster import cli  # noqa: E402
from cluster.config import ConfigError  # noqa: E402
from cluster.submit import (  # noqa: E402
    DEFAULT_EXCLUDES,
    build_runtime_env,
    job_excludes,
    repo_root,
    submit_entrypoint,
    submit_train,
    train_entrypoint,
    wait_for_job,
)

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
TINY = HERE / "configs" / "tiny_hopper_trpo.yaml"


# ------------------------------------------------------------------------------------------------
# fast: no cluster
# ------------------------------------------------------------------------------------------------


def test_repo_root_is_the_project_folder():
    assert repo_root() == REPO and (REPO / "pyproject.toml").is_file()


def test_train_entrypoint_quotes_every_argument():
    assert train_entrypoint("configs/default.yaml") == "climb train configs/default.yaml"
    cmd = train_entrypoint("configs/a b.yaml", ["env.kwargs.course=multi-slope", "name=my run"], "/data/runs",
                           python="/opt/py/bin/python")
    assert shlex.split(cmd) == ["/opt/py/bin/python", "-m", "cluster.cli", "train", "configs/a b.yaml",
                                "--set", "env.kwargs.course=multi-slope", "--set", "name=my run",
                                "--logdir", "/data/runs"]


def test_runtime_env_uploads_the_repo_without_venv_runs_git_or_checkpoints(tmp_path):
    env = build_runtime_env(REPO)
    assert env["working_dir"] == str(REPO)
    for pattern in (".venv/", "runs/", ".git/", "*.pt"):
        assert pattern in env["excludes"] and pattern in DEFAULT_EXCLUDES
    assert env["env_vars"]["PYTHONUNBUFFERED"] == "1"
    with pytest.raises(ValueError, match="working_dir: .* is not a folder"):
        build_runtime_env(tmp_path / "missing")


def test_submit_train_checks_the_config_before_any_upload(tmp_path):
    unreachable = "http://127.0.0.1:9"  # never contacted: the checks come first
    outside = tmp_path / "outside.yaml"
    outside.write_text(TINY.read_text())
    with pytest.raises(ConfigError, match="is outside the uploaded working dir"):
        submit_train(outside, unreachable)
    with pytest.raises(ConfigError, match="train.total_steps: 0 is outside"):
        submit_train(TINY, unreachable, overrides=["train.total_steps=0"])
    # a relative transfer source would be looked for in the upload, which never holds runs/ or *.pt
    with pytest.raises(ConfigError, match="transfer.checkpoint: 'runs/src' is a relative path"):
        submit_train(TINY, unreachable, overrides=["transfer.checkpoint=runs/src"])


def test_uploads_leave_out_whole_folders_and_other_run_folders(tmp_path):
    from ray._private.runtime_env.packaging import _get_excludes  # the matcher Ray applies to the upload

    for p in ("runs/a/events.out", ".venv/bin/python", "results/r1/events.out", "cluster/results/keep.py",
              "cluster/x.py"):
        (tmp_path / p).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / p).write_text("x")
    excluded = _get_excludes(tmp_path, job_excludes(tmp_path, "results", "/elsewhere/runs", None))
    for p in ("runs", ".venv", "runs/a/events.out", ".venv/bin/python", "results", "results/r1/events.out"):
        assert excluded(tmp_path / p), p  # the folder itself, so Ray does not walk it
    for p in ("cluster/results/keep.py", "cluster/x.py"):
        assert not excluded(tmp_path / p), p


def test_docker_manifests_are_consistent_and_their_entrypoint_is_valid():
    """The image cannot be built here (no Docker daemon); check what can be checked without one."""
    import yaml

    dockerfile = (REPO / "docker" / "Dockerfile").read_text()
    ray_version = dockerfile.split("ARG RAY_VERSION=")[1].split()[0]
    import ray

    assert ray_version == ray.__version__  # the image runs the Ray the tests run
    assert "torch==2.13.0" in dockerfile
    ignore = (REPO / "docker" / "Dockerfile.dockerignore").read_text().split()
    assert {".venv", ".git", "runs"} <= set(ignore)

    cluster_docs = list(yaml.safe_load_all((REPO / "docker" / "kuberay-raycluster.yaml").read_text()))
    job = yaml.safe_load((REPO / "docker" / "kuberay-rayjob.yaml").read_text())
    raycluster = next(d for d in cluster_docs if d["kind"] == "RayCluster")
    for spec in (raycluster["spec"], job["spec"]["rayClusterSpec"]):
        assert spec["rayVersion"] == ray_version
        assert spec["headGroupSpec"]["rayStartParams"]["num-cpus"] == "0"
    # the RayJob's entrypoint is a valid `climb train` command line with a valid config
    argv = shlex.split(job["spec"]["entrypoint"])
    assert argv[:2] == ["climb", "train"]
    args = cli.build_parser().parse_args(argv[1:])
    from cluster.config import load_config

    cfg = load_config(REPO / args.config, args.set)
    cpus = sum(int(g["template"]["spec"]["containers"][0]["resources"]["limits"]["cpu"]) * g["replicas"]
               for g in job["spec"]["rayClusterSpec"]["workerGroupSpecs"])
    assert cfg.workers.num_workers * cfg.workers.cpus_per_worker + 1 <= cpus


# ------------------------------------------------------------------------------------------------
# slow: a real Ray head node on 127.0.0.1
# ------------------------------------------------------------------------------------------------


def _free_ports(n: int) -> list[int]:
    socks = [socket.socket() for _ in range(n)]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


class LocalHead:
    """``ray start --head --block`` in a temporary folder, every port chosen free.

    ``--block`` keeps the launching process in the foreground: terminating it (this test's own child,
    by pid) shuts down exactly the Ray processes it started. ``ray stop`` is not used because it stops
    every Ray instance of the machine, including other test sessions'. ``--temp-dir`` keeps this
    cluster's address file out of /tmp/ray, so no other ``ray.init()`` on the machine joins it.
    """

    def __init__(self, num_cpus: int = 1):
        # short path: Ray puts unix sockets under it (107-byte limit)
        self.temp_dir = Path(tempfile.mkdtemp(prefix="rayh", dir="/tmp"))
        ports = _free_ports(9)
        self.address = f"http://127.0.0.1:{ports[1]}"
        ray_bin = Path(sys.executable).with_name("ray")
        cmd = [
            str(ray_bin), "start", "--head", "--block", "--node-ip-address", "127.0.0.1",
            "--port", str(ports[0]), "--include-dashboard=true",
            "--dashboard-host", "127.0.0.1", "--dashboard-port", str(ports[1]),
            "--ray-client-server-port", str(ports[2]), "--node-manager-port", str(ports[3]),
            "--object-manager-port", str(ports[4]), "--dashboard-agent-listen-port", str(ports[5]),
            "--dashboard-agent-grpc-port", str(ports[6]), "--runtime-env-agent-port", str(ports[7]),
            "--metrics-export-port", str(ports[8]),
            "--temp-dir", str(self.temp_dir), "--num-cpus", str(num_cpus), "--disable-usage-stats",
        ]
        env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
        self.log = open(self.temp_dir / "ray_start.log", "w")  # noqa: SIM115 (closed in stop())
        self.proc = subprocess.Popen(cmd, stdout=self.log, stderr=subprocess.STDOUT, env=env)

    def wait_ready(self, timeout: float = 90.0) -> None:
        from ray.job_submission import JobSubmissionClient

        deadline = time.monotonic() + timeout
        while True:
            if self.proc.poll() is not None:
                log = (self.temp_dir / "ray_start.log").read_text()
                raise RuntimeError(f"ray start exited: {log[-2000:]}")
            try:
                JobSubmissionClient(self.address).list_jobs()
                return
            except Exception:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)

    def stop(self) -> None:
        import psutil

        try:
            children = psutil.Process(self.proc.pid).children(recursive=True)
        except psutil.NoSuchProcess:
            children = []
        self.proc.terminate()
        try:
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=10)
        _, alive = psutil.wait_procs(children, timeout=20)
        for p in alive:  # descendants of our own `ray start` that ignored the shutdown
            p.kill()
        self.log.close()


@pytest.fixture(scope="module")
def head():
    node = LocalHead(num_cpus=1)
    try:
        node.wait_ready()
        yield node
    finally:
        node.stop()


CHECK_UPLOAD = (
    "import os, pathlib; from cluster.config import load_config; "
    "names = set(os.listdir('.')); "
    "assert '.venv' not in names and '.git' not in names and 'runs' not in names, names; "
    "assert not list(pathlib.Path('.').rglob('*.pt')); "
    "cfg = load_config('configs/default.yaml'); "
    "print('UPLOAD-OK', cfg.name, os.environ.get('RAY_ADDRESS'))"
)


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_job_runs_in_the_uploaded_working_dir_and_succeeds(head):
    job_id = submit_entrypoint(head.address, shlex.join([sys.executable, "-c", CHECK_UPLOAD]))
    result = wait_for_job(head.address, job_id, timeout=120)
    assert result["status"] == "SUCCEEDED", result["logs"]
    assert "UPLOAD-OK default_climb_trpo" in result["logs"]
    # inside a job RAY_ADDRESS points at the cluster, which is how `climb train` joins it
    assert "UPLOAD-OK default_climb_trpo None" not in result["logs"]


@pytest.mark.slow
@pytest.mark.timeout(300)
@pytest.mark.filterwarnings("ignore:ssl=None is deprecated:DeprecationWarning")
def test_climb_submit_trains_on_the_cluster(head, tmp_path, capsys):
    from cluster.checkpoint import latest_checkpoint, load_checkpoint
    from cluster.tb import read_scalars

    logdir = tmp_path / "runs"
    code = cli.main(["submit", str(TINY), "--address", head.address, "--logdir", str(logdir),
                     "--set", "logging.run_name=submitted", "--set", "train.total_steps=128"])
    out = capsys.readouterr().out
    assert code == 0, out[-3000:]
    job_line = next(line for line in out.splitlines() if line.startswith("climb: submitted job "))
    job_id = job_line.split()[-1]
    assert f"ray job logs --follow {job_id} --address {head.address}" in out
    assert f"climb: job {job_id} finished: SUCCEEDED" in out
    run = logdir / "submitted"
    assert load_checkpoint(latest_checkpoint(run))["counters"]["total_steps"] == 128
    assert [s for s, _ in read_scalars(run)["charts/episodic_return"]] == [128]
