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

from cluster.commands import cli  # noqa: E402
from cluster.commands.submit import (  # noqa: E402
    DEFAULT_EXCLUDES,
    build_runtime_env,
    cluster_head,
    head_is_local,
    job_excludes,
    local_addresses,
    repo_root,
    same_machine,
    submit_entrypoint,
    submit_train,
    train_entrypoint,
    wait_for_job,
)
from cluster.config.loader import ConfigError  # noqa: E402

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
    assert shlex.split(cmd) == ["/opt/py/bin/python", "-m", "cluster.commands.cli", "train",
                                "configs/a b.yaml",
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
    outside.write_text(TINY.read_text() + "\nbogus_section: 1\n")
    with pytest.raises(ConfigError, match="bogus_section"):
        submit_train(outside, unreachable)
    with pytest.raises(ConfigError, match="train.total_steps: 0 is outside"):
        submit_train(TINY, unreachable, overrides=["train.total_steps=0"])
    # a relative transfer source would be looked for in the upload, which never holds runs/ or *.pt
    with pytest.raises(ConfigError, match="transfer.checkpoint: 'runs/src' is a relative path"):
        submit_train(TINY, unreachable, overrides=["transfer.checkpoint=runs/src"])


def test_whether_the_head_is_on_this_machine_comes_from_what_the_cluster_reports(tmp_path):
    here, ips = "laptop", {"127.0.0.1", "::1", "192.168.1.20"}
    session = tmp_path / "session_2026-01-01_00-00-00_000001_42"
    session.mkdir()
    # a head on this machine: its session folder is here and its IP (or name) is this machine's
    assert same_machine({"hostname": here, "node_ip": "192.168.1.20", "session_dir": str(session)}, here, ips)
    assert same_machine({"hostname": "other", "node_ip": "127.0.0.1", "session_dir": str(session)}, here, ips)
    # a port-forward to a pod or a published container port: 127.0.0.1 in the address, but the head
    # reports its own IP, name and session folder
    pod = {"hostname": "climb-head-x7k2p", "node_ip": "10.244.1.7", "session_dir": str(tmp_path / "gone")}
    assert not same_machine(pod, here, ips)
    # a container on the host's network with the host's name: the session folder is not on this disk
    twin = {"hostname": here, "node_ip": "192.168.1.20", "session_dir": "/nope/session_x"}
    assert not same_machine(twin, here, ips)
    # a Ray that reports no session folder: IP and (where reported) hostname must both match
    assert same_machine({"hostname": None, "node_ip": "192.168.1.20", "session_dir": None}, here, ips)
    assert not same_machine({"hostname": "other", "node_ip": "192.168.1.20", "session_dir": None}, here, ips)
    assert not same_machine({"hostname": None, "node_ip": "10.0.0.9", "session_dir": None}, here, ips)
    assert {"127.0.0.1", "::1"} <= local_addresses()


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


def _pins() -> dict[str, str]:
    pins = {}
    for line in (REPO / "constraints.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if "==" in line:
            name, version = line.split("==", 1)
            pins[name.strip().lower().replace("_", "-")] = version.strip()
    return pins


def test_docker_manifests_are_consistent_and_their_entrypoint_is_valid():
    """What can be checked without building the image (docker/smoke.sh builds and runs it)."""
    import ray
    import yaml

    from cluster.config.loader import load_config

    dockerfile = (REPO / "docker" / "Dockerfile").read_text()
    pins = _pins()
    assert pins["ray"] == ray.__version__ and "torch" in pins  # the image runs the Ray the tests run
    # one constraints file for `make install` and the image; torch from a build arg; a numeric user
    assert "-c $(CONSTRAINTS)" in (REPO / "Makefile").read_text()
    assert "source=constraints.txt" in dockerfile and dockerfile.count("-c /opt/climb-constraints.txt") >= 3
    assert "ARG BASE_IMAGE=python:3.11-slim-bookworm" in dockerfile and "FROM ${BASE_IMAGE}" in dockerfile
    assert "ARG TORCH_INDEX=" in dockerfile and "ARG TORCH_FIND_LINKS=" in dockerfile
    users = [line.split()[1] for line in dockerfile.splitlines() if line.startswith("USER ")]
    assert users and all(part.isdigit() for part in users[-1].split(":")), users
    assert "COPY . " not in dockerfile and "/app" not in dockerfile  # no second copy of the sources
    ignore = (REPO / "docker" / "Dockerfile.dockerignore").read_text().split()
    assert {".venv", ".git", "runs"} <= set(ignore)

    def docs(name):
        return [d for d in yaml.safe_load_all((REPO / "docker" / name).read_text()) if d]

    cluster_docs, job_docs = docs("kuberay-raycluster.yaml"), docs("kuberay-rayjob.yaml")
    raycluster = next(d for d in cluster_docs if d["kind"] == "RayCluster")
    job = next(d for d in job_docs if d["kind"] == "RayJob")
    # the RayJob file holds what it needs: the PVC (and TensorBoard), the same objects as the cluster file
    for kind in ("PersistentVolumeClaim", "Deployment", "Service"):
        same = [d for d in job_docs if d["kind"] == kind] == [d for d in cluster_docs if d["kind"] == kind]
        assert same, kind
    claims = {d["metadata"]["name"] for d in job_docs if d["kind"] == "PersistentVolumeClaim"}
    header = (REPO / "docker" / "kuberay-raycluster.yaml").read_text().split("apiVersion:")[0]
    assert "KubeRay operator >= v1.5.1" in header and "RAY_AUTH_TOKEN" in header
    for spec in (raycluster["spec"], job["spec"]["rayClusterSpec"]):
        assert spec["rayVersion"] == ray.__version__
        assert spec["authOptions"] == {"mode": "token"}
        assert spec["headGroupSpec"]["rayStartParams"]["num-cpus"] == "0"
        for group in [spec["headGroupSpec"], *spec["workerGroupSpecs"]]:
            pod = group["template"]["spec"]
            assert pod["securityContext"]["runAsNonRoot"] is True
            assert pod["securityContext"]["runAsUser"] == 1000 and pod["securityContext"]["fsGroup"] == 1000
            mounts = {m["mountPath"]: m["name"] for m in pod["containers"][0]["volumeMounts"]}
            volumes = {v["name"]: v for v in pod["volumes"]}
            assert volumes[mounts["/runs"]]["persistentVolumeClaim"]["claimName"] in claims  # workers too
    gpu = next(g for g in raycluster["spec"]["workerGroupSpecs"] if g["groupName"] == "gpu")
    assert gpu["template"]["spec"]["tolerations"] and gpu["template"]["spec"]["nodeSelector"]
    assert gpu["template"]["spec"]["containers"][0]["resources"]["limits"]["nvidia.com/gpu"] == "1"
    assert 0 < job["spec"]["ttlSecondsAfterFinished"] <= 120 and job["spec"]["shutdownAfterJobFinishes"]
    tensorboard = next(d for d in cluster_docs if d["kind"] == "Deployment")["spec"]["template"]["spec"]
    command = tensorboard["containers"][0]["command"]
    assert command[0] == "tensorboard" and "--logdir=/runs" in command and "--port=6006" in command
    service = next(d for d in cluster_docs if d["kind"] == "Service")
    assert service["spec"]["ports"][0]["targetPort"] == 6006
    # the RayJob's entrypoint is a valid `climb train` command line with a config the image ships
    argv = shlex.split(job["spec"]["entrypoint"])
    assert argv[:2] == ["climb", "train"]
    args = cli.build_parser().parse_args(argv[1:])
    assert not Path(args.config).suffix  # a shipped name: the image has no configs/ folder
    cfg = load_config(args.config, args.set)
    cpus = sum(int(g["template"]["spec"]["containers"][0]["resources"]["limits"]["cpu"]) * g["replicas"]
               for g in job["spec"]["rayClusterSpec"]["workerGroupSpecs"])
    assert cfg.workers.num_workers * cfg.workers.cpus_per_worker + 1 <= cpus


def test_compose_file_wires_head_workers_tensorboard_and_the_token():
    import yaml

    compose = yaml.safe_load((REPO / "docker" / "compose.yaml").read_text())
    services = compose["services"]
    assert set(services) == {"ray-head", "ray-worker", "tensorboard"}
    head, worker, board = services["ray-head"], services["ray-worker"], services["tensorboard"]
    assert head["ports"] == ["127.0.0.1:${CLIMB_DASHBOARD_PORT:-8265}:8265"]
    assert board["ports"] == ["127.0.0.1:${CLIMB_TENSORBOARD_PORT:-6006}:6006"]
    assert head["command"][:3] == ["ray", "start", "--head"] and "--num-cpus=0" in head["command"]
    assert "--address=ray-head:6379" in worker["command"]
    for node in (head, worker):
        assert node["environment"]["RAY_AUTH_TOKEN"] == "${RAY_AUTH_TOKEN:-}"
        assert {"${CLIMB_RUNS:-runs}:/runs", "ray-auth:/home/ray/.ray"} <= set(node["volumes"])
    assert board["volumes"] == ["${CLIMB_RUNS:-runs}:/runs:ro"] and "--logdir=/runs" in board["command"]
    assert head["build"]["dockerfile"] == "docker/Dockerfile"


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
        self.gcs_address = f"127.0.0.1:{ports[0]}"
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
    "import os, pathlib; from cluster.config.loader import load_config; "
    "names = set(os.listdir('.')); "
    "assert '.venv' not in names and '.git' not in names and 'runs' not in names, names; "
    "assert not list(pathlib.Path('.').rglob('*.pt')); "
    "cfg = load_config('configs/default.yaml'); "
    "print('UPLOAD-OK', cfg.name, os.environ.get('RAY_ADDRESS'))"
)


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_the_upload_of_the_sources_is_not_narrated(head):
    """Ray's packaging loggers say "Creating a file package ...", "Pushing file package ...", "Successfully
    pushed ..." at INFO for every submission: not what a user of `climb submit` asks about (a process of its
    own: Ray's log handler writes to the stderr of its import)."""
    script = (f"from cluster.commands.submit import submit_entrypoint; "
              f"print('JOB', submit_entrypoint({head.address!r}, 'true'))")
    proc = subprocess.run([sys.executable, "-c", script], cwd=REPO, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0 and "JOB raysubmit_" in proc.stdout, proc.stdout + proc.stderr
    assert "package" not in proc.stderr and "ignored by default" not in proc.stderr, proc.stderr


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_job_runs_in_the_uploaded_working_dir_and_succeeds(head):
    job_id = submit_entrypoint(head.address, shlex.join([sys.executable, "-c", CHECK_UPLOAD]))
    result = wait_for_job(head.address, job_id, timeout=120)
    assert result["status"] == "SUCCEEDED", result["logs"]
    assert "UPLOAD-OK default_climb_ppo" in result["logs"]
    # inside a job RAY_ADDRESS points at the cluster, which is how `climb train` joins it
    assert "UPLOAD-OK default_climb_ppo None" not in result["logs"]


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_a_wrong_token_is_named_as_such_not_as_an_unreachable_server(head, tmp_path):
    """In a process of its own: Ray's client keeps the first token it loads for the whole process."""
    env = {**{k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"},
           "RAY_AUTH_TOKEN": "not-the-clusters-token-0123456789"}
    done = subprocess.run([sys.executable, "-m", "cluster.commands.cli", "submit", str(TINY), "--address",
                           head.address, "--logdir", str(tmp_path), "--python", sys.executable],
                          cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 1, done.stdout + done.stderr
    assert "refused this client's token: set RAY_AUTH_TOKEN" in done.stderr and "Traceback" not in done.stderr


def test_the_cluster_reports_its_head_on_this_machine(head):
    reported = cluster_head(head.address)
    assert reported is not None and reported["hostname"] == socket.gethostname()
    assert Path(reported["session_dir"]).parent == head.temp_dir  # the session folder of this very head
    assert reported["node_ip"] in local_addresses()
    assert head_is_local(head.address) is True


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_a_local_address_of_a_remote_head_gets_the_clusters_climb_and_a_logdir_warning(head, monkeypatch,
                                                                                      capsys):
    """`--address http://127.0.0.1:PORT` through a port-forward: the cluster, not the address, says remote."""
    from ray.job_submission import JobSubmissionClient

    import cluster.commands.submit as submit_mod

    pod = {"hostname": "climb-head-x7k2p", "node_ip": "10.244.1.7",
           "session_dir": "/tmp/ray/session_2026-01-01_00-00-00_000001_7"}
    monkeypatch.setattr(submit_mod, "cluster_head", lambda address, timeout=20.0: pod)
    assert head.address.startswith("http://127.0.0.1:")
    code = cli.main(["submit", str(TINY), "--address", head.address, "--no-wait"])
    captured = capsys.readouterr()
    assert code == 0, captured.err[-3000:]
    job_line = next(line for line in captured.out.splitlines() if line.startswith("climb: submitted job "))
    job_id = job_line.split()[-1]
    client = JobSubmissionClient(head.address)
    try:
        entrypoint = client.get_job_info(job_id).entrypoint
    finally:
        client.stop_job(job_id)
        wait_for_job(head.address, job_id, timeout=60)
    assert shlex.split(entrypoint) == ["climb", "train", TINY.relative_to(REPO).as_posix()]
    assert "runs on another machine or in a container: the job runs its `climb`" in captured.err
    assert "warning: no --logdir: the job writes its run folder under runs/ of its temporary" in captured.err


@pytest.mark.slow
@pytest.mark.timeout(300)
@pytest.mark.filterwarnings("ignore:ssl=None is deprecated:DeprecationWarning")
def test_climb_submit_trains_on_the_cluster_into_runs_of_the_submitting_folder(head, tmp_path, monkeypatch,
                                                                               capsys):
    from cluster.outputs.checkpoint import latest_checkpoint, load_checkpoint
    from cluster.outputs.tb import read_scalars

    monkeypatch.chdir(tmp_path)  # no --logdir: logging.logdir (runs) resolved here, not in Ray's session
    code = cli.main(["submit", str(TINY), "--address", head.address,
                     "--set", "logging.run_name=submitted", "--set", "train.total_steps=128"])
    captured = capsys.readouterr()
    out = captured.out
    assert code == 0, out[-3000:]
    job_line = next(line for line in out.splitlines() if line.startswith("climb: submitted job "))
    job_id = job_line.split()[-1]
    assert f"ray job logs --follow {job_id} --address {head.address}" in out
    assert f"climb: job {job_id} finished: SUCCEEDED" in out
    assert f"the job runs {sys.executable} -m cluster.commands.cli" in captured.err
    assert f"run folder parent: {tmp_path / 'runs'}" in captured.err
    run = tmp_path / "runs" / "submitted"
    assert load_checkpoint(latest_checkpoint(run))["counters"]["total_steps"] == 128
    assert [s for s, _ in read_scalars(run)["charts/episodic_return"]] == [128]


def _sent(monkeypatch) -> dict:
    import cluster.commands.submit as submit_mod

    sent: dict = {}
    monkeypatch.setattr(submit_mod, "cluster_head", lambda *a, **k: None)
    monkeypatch.setattr(submit_mod.JobSubmissionClient, "__init__", lambda self, address: None)
    monkeypatch.setattr(submit_mod.JobSubmissionClient, "submit_job",
                        lambda self, **kwargs: sent.update(kwargs) or "job-2")
    return sent


def test_a_config_outside_the_repository_travels_resolved_in_the_jobs_environment(tmp_path, monkeypatch):
    from cluster.config.loader import config_to_dict, load_config

    mine = tmp_path / "my_experiment.yaml"
    mine.write_text(TINY.read_text())
    sent = _sent(monkeypatch)
    assert submit_train(mine, "http://127.0.0.1:9", ["train.total_steps=512"], logdir="/runs") == "job-2"
    argv = shlex.split(sent["entrypoint"])
    assert argv[:3] == ["climb", "train", "env:CLIMB_JOB_CONFIG"] and "--set" not in argv
    shipped_yaml = sent["runtime_env"]["env_vars"]["CLIMB_JOB_CONFIG"]
    assert sent["runtime_env"]["working_dir"] == str(REPO)  # the code still goes with it
    monkeypatch.setenv("CLIMB_JOB_CONFIG", shipped_yaml)
    job_cfg = load_config("env:CLIMB_JOB_CONFIG")  # what the job's climb train reads
    assert config_to_dict(job_cfg) == config_to_dict(load_config(mine, ["train.total_steps=512"]))
    assert job_cfg.train.total_steps == 512


def test_a_climb_without_its_sources_uploads_nothing_and_ships_the_config(monkeypatch):
    import cluster.commands.submit as submit_mod

    sent = _sent(monkeypatch)
    monkeypatch.setattr(submit_mod, "repo_root", lambda: None)  # as a pip-installed package finds itself
    submit_train(TINY, "http://127.0.0.1:9", logdir="/runs")
    assert "working_dir" not in sent["runtime_env"]
    assert shlex.split(sent["entrypoint"])[2] == "env:CLIMB_JOB_CONFIG"
    submit_train("default", "http://127.0.0.1:9", logdir="/runs")  # a shipped name goes as it is
    assert shlex.split(sent["entrypoint"])[2] == "default"


def test_an_env_config_that_is_missing_is_one_clear_error(monkeypatch):
    from cluster.config.loader import load_config
    from cluster.errors import ConfigError

    monkeypatch.delenv("CLIMB_NO_SUCH_VAR", raising=False)
    with pytest.raises(ConfigError, match="the environment variable CLIMB_NO_SUCH_VAR is not set"):
        load_config("env:CLIMB_NO_SUCH_VAR")


def test_an_explicit_logdir_and_python_skip_asking_the_cluster(monkeypatch):
    import cluster.commands.submit as submit_mod

    def no_probe(*args, **kwargs):
        raise AssertionError("the cluster was asked although --python and --logdir were given")

    sent = {}
    monkeypatch.setattr(submit_mod, "cluster_head", no_probe)
    monkeypatch.setattr(submit_mod, "submit_entrypoint", lambda address, entrypoint, *a, **k: sent.update(
        entrypoint=entrypoint) or "job-1")
    assert submit_train(TINY, "http://127.0.0.1:9", logdir="/runs", python="/opt/climb/bin/python") == "job-1"
    assert shlex.split(sent["entrypoint"])[-2:] == ["--logdir", "/runs"]


@pytest.mark.slow
@pytest.mark.timeout(300)
@pytest.mark.filterwarnings("ignore:ssl=None is deprecated:DeprecationWarning")
def test_a_config_file_of_your_own_submits_from_anywhere_and_trains(head, tmp_path, monkeypatch, capsys):
    """``climb configs show``-style file outside the repository: the job trains from the shipped YAML."""
    from cluster.outputs.checkpoint import latest_checkpoint, load_checkpoint

    mine = tmp_path / "elsewhere" / "my_run.yaml"
    mine.parent.mkdir()
    mine.write_text(TINY.read_text())
    monkeypatch.chdir(tmp_path)
    code = cli.main(["submit", str(mine), "--address", head.address,
                     "--set", "logging.run_name=mine", "--set", "train.total_steps=128"])
    captured = capsys.readouterr()
    assert code == 0, captured.out[-3000:] + captured.err[-2000:]
    assert "finished: SUCCEEDED" in captured.out
    assert "the job gets the resolved config (overrides applied) in $CLIMB_JOB_CONFIG" in captured.err
    run = tmp_path / "runs" / "mine"
    assert load_checkpoint(latest_checkpoint(run))["counters"]["total_steps"] == 128
