"""Local single-node mode starts its own Ray even when another Ray runs on this machine.

Without ``address="local"``, ``ray.init()`` joins the cluster named in ``<ray temp dir>/ray_current_cluster``
(the last ``ray start`` on the machine, e.g. a compose head or a colleague's cluster), and the run then
fails ("num_cpus must not be provided") or trains on somebody else's cluster.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from tests.cluster.test_submit import LocalHead

REPO = Path(__file__).resolve().parents[2]
PROBE = """
import sys, ray
from cluster.config.loader import load_config
from cluster.runtime.driver import init_ray
if sys.argv[1] == "plain":
    ray.init()
else:
    init_ray(load_config("default", ["workers.num_workers=1"]), None)
print("GCS", ray.get_runtime_context().gcs_address, flush=True)
ray.shutdown()
"""


def _gcs_of_a_new_driver(mode: str, system_tmp: Path) -> str:
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    env["RAY_TMPDIR"] = str(system_tmp)  # ray.init() looks for the current cluster in <this>/ray/
    proc = subprocess.run([sys.executable, "-c", PROBE, mode], cwd=REPO, env=env, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return next(line.split()[1] for line in proc.stdout.splitlines() if line.startswith("GCS "))


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_local_mode_does_not_join_a_ray_started_on_the_machine():
    head = LocalHead(num_cpus=1)  # its address file goes to its own --temp-dir, not to /tmp/ray
    try:
        head.wait_ready()
        address_file = head.temp_dir / "ray_current_cluster"
        deadline = time.monotonic() + 60
        while not address_file.is_file() and time.monotonic() < deadline:  # written after start-up
            time.sleep(0.5)
        current = address_file.read_text().strip()
        # what a user has after `ray start --head`: the address in the default place, <RAY_TMPDIR>/ray/,
        # here under a short folder of this test's own (Ray puts unix sockets under it)
        system_tmp = Path(tempfile.mkdtemp(prefix="rayt", dir="/tmp"))
        (system_tmp / "ray").mkdir()
        (system_tmp / "ray" / "ray_current_cluster").write_text(current)
        # a plain ray.init() joins the running head ...
        assert _gcs_of_a_new_driver("plain", system_tmp) == current
        # ... and climb's local mode does not
        assert _gcs_of_a_new_driver("climb", system_tmp) != current
    finally:
        head.stop()


EMBEDDED = "import ray, time; ray.init(address='local', num_cpus=1); print('UP', flush=True); time.sleep(300)"


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_address_auto_refuses_to_guess_between_two_ray_instances(tmp_path):
    head = LocalHead(num_cpus=1)
    other = None
    try:
        head.wait_ready()
        env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
        other = subprocess.Popen([sys.executable, "-c", EMBEDDED], cwd=REPO, env=env, stdout=subprocess.PIPE,
                                 stderr=subprocess.DEVNULL, text=True)
        assert other.stdout.readline().strip() == "UP"
        cfg = tmp_path / "tiny.yaml"
        cfg.write_text("env: {id: Pendulum-v1}\nalgo: {name: trpo}\n"
                       "train: {total_steps: 256, steps_per_iteration: 128}\n"
                       "workers: {num_workers: 1, envs_per_worker: 1}\n")
        cmd = [sys.executable, "-m", "cluster.commands.cli", "train", str(cfg), "--address", "auto",
               "--logdir", str(tmp_path / "runs"), "--no-progress"]
        done = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
        assert done.returncode == 2, done.stderr[-3000:]
        line = done.stderr.strip().splitlines()[-1]
        assert line.startswith("climb: error: --address auto: ")
        assert "Ray instances run on this machine" in line
        assert ":" + head.gcs_address.rsplit(":", 1)[1] in line and "--address HOST:PORT" in line
    finally:
        if other is not None:
            other.kill()
        head.stop()
