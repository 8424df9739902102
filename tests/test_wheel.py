"""The wheel works outside the repository: built, installed into a fresh venv, run from another folder.

The fresh venv gets only the wheel (``--no-deps``); the heavy dependencies (torch, Ray, MuJoCo) come
from the running environment through a ``.pth`` file that names its site-packages folders. A ``.pth``
line only adds a folder to ``sys.path``; the ``.pth`` files inside that folder are not read, so the
editable install of this repository that the running environment has stays switched off, and what
runs is the wheel's copy (checked: ``cluster.__file__`` lies in the new venv).
"""

from __future__ import annotations

import os
import shutil
import site
import subprocess
import sys
import sysconfig
import tomllib
from pathlib import Path

import pytest

import cluster
from cluster.config import shipped

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("climb", "algos", "curricula", "cluster")
TINY_TRAIN = [
    "--set", "train.total_steps=256", "--set", "train.steps_per_iteration=128",
    "--set", "workers.num_workers=1", "--set", "workers.envs_per_worker=1",
    "--set", "env.max_episode_steps=50", "--set", "logging.eval_every=0",
    "--set", "algo.policy_net.hidden_sizes=[8]", "--set", "algo.value_net.hidden_sizes=[8]",
    "--set", "algo.n_epochs=1", "--set", "algo.minibatch_size=64", "--no-progress",
]


def _copy_sources(dest: Path) -> None:
    """The files the wheel is built from, copied, so that the build leaves nothing in the repository."""
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy2(REPO / name, dest / name)
    for package in PACKAGES:
        shutil.copytree(REPO / package, dest / package, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))


def _run(argv: list[str], cwd: Path, env: dict[str, str], timeout: float = 300) -> str:
    proc = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    tail = f"{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    assert proc.returncode == 0, f"{argv} exited {proc.returncode}\n{tail}"
    return proc.stdout


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, str], Path]:
    """(venv bin folder, environment, an empty working folder) with the freshly built wheel installed."""
    root = tmp_path_factory.mktemp("wheel")
    src = root / "src"
    src.mkdir()
    _copy_sources(src)
    dist = root / "dist"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(dist),
          str(src)], cwd=root, env=env)
    wheels = list(dist.glob("climb_rl-*.whl"))
    assert len(wheels) == 1, wheels
    venv = root / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], cwd=root, env=env)
    purelib = Path(sysconfig.get_path("purelib", vars={"base": str(venv), "platbase": str(venv)}))
    deps = dict.fromkeys([*site.getsitepackages(), sysconfig.get_path("purelib"),
                          sysconfig.get_path("platlib")])
    (purelib / "_running_env.pth").write_text("".join(f"{d}\n" for d in deps))
    bin_dir = venv / "bin"
    # the new venv has no pip of its own: the running env's pip (visible through the .pth) installs into it
    _run([str(bin_dir / "python"), "-m", "pip", "install", "--no-deps", "--no-index", "-q", str(wheels[0])],
         cwd=root, env=env)
    work = root / "elsewhere"
    work.mkdir()
    env["PATH"] = f"{bin_dir}{os.pathsep}{env.get('PATH', '')}"
    return bin_dir, env, work


@pytest.mark.slow
def test_the_wheel_runs_its_own_copy(installed):
    bin_dir, env, work = installed
    code = "import cluster, climb; print(cluster.__file__, climb.__file__)"
    where = _run([str(bin_dir / "python"), "-c", code], cwd=work, env=env).split()
    venv = bin_dir.parent.resolve()
    assert all(Path(p).resolve().is_relative_to(venv) for p in where), where
    version = _run([str(bin_dir / "climb"), "--version"], cwd=work, env=env).strip()
    assert version == f"climb-rl {cluster.__version__}"


@pytest.mark.slow
def test_the_wheel_ships_the_experiments(installed):
    bin_dir, env, work = installed
    listed = _run([str(bin_dir / "climb"), "configs"], cwd=work, env=env)
    for name in shipped.names():
        assert any(line.split()[:1] == [name] for line in listed.splitlines()), (name, listed)
    shown = _run([str(bin_dir / "climb"), "configs", "show", "default"], cwd=work, env=env)
    assert shown == (REPO / "configs" / "default.yaml").read_text()
    assert "climb/AntSlope-v0" in _run([str(bin_dir / "climb"), "envs"], cwd=work, env=env)


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_the_wheel_trains_a_shipped_experiment_by_name(installed):
    bin_dir, env, work = installed
    out = _run([str(bin_dir / "climb"), "train", "default", "--logdir", str(work / "runs"), *TINY_TRAIN],
               cwd=work, env=env, timeout=500)
    assert "climb: run folder" in out
    runs = list((work / "runs").iterdir())
    assert len(runs) == 1 and (runs[0] / "config.yaml").is_file(), runs
    assert list(runs[0].glob("events.out.tfevents.*")), list(runs[0].iterdir())
    assert list((runs[0] / "checkpoints").glob("ckpt_*.pt"))


def test_one_version_and_no_exact_pins_in_the_metadata():
    meta = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    assert meta["dynamic"] == ["version"] and "version" not in meta
    assert "<" not in meta["requires-python"], meta["requires-python"]
    for requirement in meta["dependencies"]:
        assert "==" not in requirement, f"{requirement}: exact pins belong in constraints.txt"
    pinned = {line.split("==")[0].lower() for line in (REPO / "constraints.txt").read_text().splitlines()
              if "==" in line and not line.startswith("#")}
    for requirement in meta["dependencies"]:
        name = requirement.split("[")[0].split(">")[0].split("=")[0].split("<")[0].strip().lower()
        assert name in pinned, f"{name}: not in constraints.txt"


def _make(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["make", "-s", "-C", str(REPO), *args], cwd=cwd, capture_output=True, text=True,
                          timeout=60)


def test_the_makefile_takes_the_first_python_that_is_new_enough(tmp_path):
    old = tmp_path / "python3.10"  # a Python that answers, but is too old
    old.write_text(f"#!/bin/sh\nexec {sys.executable} -c 'import sys; sys.exit(1)'\n")
    old.chmod(0o755)
    venv = tmp_path / "venv"
    proc = _make(f"PY_CANDIDATES=no-such-python {old} {sys.executable}", f"VENV={venv}",
                 f"{venv}/bin/python", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (venv / "bin" / "python").exists()  # made by sys.executable: the old one would have failed


def test_the_makefile_says_so_when_no_python_is_new_enough(tmp_path):
    venv = tmp_path / "venv"
    proc = _make("PY_CANDIDATES=no-such-python python2.7-neither", f"VENV={venv}", f"{venv}/bin/python",
                 cwd=tmp_path)
    assert proc.returncode != 0
    assert "no Python 3.11 or newer found (tried: no-such-python python2.7-neither)" in proc.stderr
    assert not venv.exists()
