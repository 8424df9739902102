"""docker/entrypoint.sh outside a container: the run-folder check and the token handling of `ray start`.

A fake `ray` on PATH stands in for Ray (it prints what it was given), so these run in milliseconds; the
real thing runs in containers in docker/smoke.sh.
"""

from __future__ import annotations

import os
import stat
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
ENTRYPOINT = REPO / "docker" / "entrypoint.sh"

FAKE_RAY = """#!/bin/bash
echo "fake-ray $* token=${RAY_AUTH_TOKEN-unset} path=${RAY_AUTH_TOKEN_PATH-unset}"
"""


def _run(tmp_path: Path, *args: str, **env: str) -> subprocess.CompletedProcess:
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir(exist_ok=True)
    fake = bin_dir / "ray"
    fake.write_text(FAKE_RAY)
    fake.chmod(0o755)
    home = tmp_path / "home"
    home.mkdir(exist_ok=True)
    runs = tmp_path / "runs"
    runs.mkdir(exist_ok=True)
    base = {"PATH": f"{bin_dir}:{os.environ['PATH']}", "HOME": str(home), "CLIMB_RUNS_DIR": str(runs)}
    return subprocess.run(["bash", str(ENTRYPOINT), *args], env={**base, **env}, capture_output=True,
                          text=True, timeout=60)


def test_the_scripts_of_docker_parse():
    for name in ("entrypoint.sh", "smoke.sh", "make-base.sh"):
        subprocess.run(["bash", "-n", str(REPO / "docker" / name)], check=True)


def test_a_head_without_a_token_creates_one_that_only_its_user_reads(tmp_path):
    done = _run(tmp_path, "ray", "start", "--head", "--block", RAY_AUTH_TOKEN="")  # compose's empty value
    assert done.returncode == 0, done.stderr
    token = tmp_path / "home" / ".ray" / "auth_token"
    assert len(token.read_text()) == 64 and int(token.read_text(), 16) >= 0
    assert stat.S_IMODE(token.stat().st_mode) == 0o600
    assert done.stdout.strip() == "fake-ray start --head --block token=unset path=unset"
    assert "created a new token" in done.stderr and "ray get-auth-token" in done.stderr
    # a restarted head keeps its token (the workers and clients have it)
    first = token.read_text()
    again = _run(tmp_path, "ray", "start", "--head")
    assert "using the token in" in again.stderr and token.read_text() == first


def test_a_given_token_is_used_as_it_is_and_disabled_auth_makes_none(tmp_path):
    done = _run(tmp_path, "ray", "start", "--head", RAY_AUTH_TOKEN="s3cret-0123456789abcdef")
    assert "token=s3cret-0123456789abcdef" in done.stdout and not (tmp_path / "home" / ".ray").exists()
    done = _run(tmp_path, "ray", "start", "--head", RAY_AUTH_MODE="disabled")
    assert done.returncode == 0 and not (tmp_path / "home" / ".ray").exists()


def test_a_worker_needs_the_heads_token(tmp_path):
    done = _run(tmp_path, "ray", "start", "--address", "ray-head:6379", CLIMB_TOKEN_WAIT="1")
    assert done.returncode == 78 and "fake-ray" not in done.stdout
    assert "this worker has no token: set RAY_AUTH_TOKEN" in done.stderr
    (tmp_path / "home" / ".ray").mkdir()
    (tmp_path / "home" / ".ray" / "auth_token").write_text("a" * 64)  # the head's, through a shared volume
    done = _run(tmp_path, "ray", "start", "--address", "ray-head:6379", CLIMB_TOKEN_WAIT="1")
    assert done.returncode == 0 and "fake-ray start --address ray-head:6379" in done.stdout


def test_a_run_folder_it_cannot_write_stops_training_with_the_fix(tmp_path):
    # /proc takes no new files, not even from root: a stand-in for a root-owned bind mount
    done = _run(tmp_path, "climb", "train", "default", CLIMB_RUNS_DIR="/proc")
    assert done.returncode == 78
    assert "the run folder /proc is not writable by this container's user" in done.stderr
    assert "chown" in done.stderr and "fsGroup" in done.stderr and "--user" in done.stderr
    # commands that write no run folder are not stopped
    shown = _run(tmp_path, "ray", "--version", CLIMB_RUNS_DIR="/proc")
    assert shown.returncode == 0 and "fake-ray --version" in shown.stdout


def test_a_placeholder_short_or_unexpanded_token_refuses_to_start(tmp_path):
    """Fail closed: the token podman-compose 1.0.3 hands over unexpanded, a placeholder, a short one; on the
    head and on a worker (from its token file too); the token itself is never printed."""
    for token in ("${RAY_AUTH_TOKEN:-}", "changeme", "<your token>", "abc123"):
        done = _run(tmp_path, "ray", "start", "--head", RAY_AUTH_TOKEN=token)
        assert done.returncode == 78 and "fake-ray" not in done.stdout, token
        assert "Ray token authentication: the token in RAY_AUTH_TOKEN" in done.stderr
        assert token not in done.stderr
    (tmp_path / "home" / ".ray").mkdir(exist_ok=True)
    (tmp_path / "home" / ".ray" / "auth_token").write_text("${RAY_AUTH_TOKEN}")
    done = _run(tmp_path, "ray", "start", "--address", "ray-head:6379", CLIMB_TOKEN_WAIT="1")
    assert done.returncode == 78 and "placeholder or an unexpanded variable" in done.stderr
