"""Build-time check of the climb-rl image (docker/Dockerfile runs it as the image's user, from /tmp).

    python image_check.py CONSTRAINTS

Fails (exit 1) unless:
  * climb, algos, curricula and cluster import from the venv's site-packages (not from a source folder)
    and no source tree was left in the image;
  * every installed distribution that constraints.txt pins has the pinned version (local labels such
    as +cpu aside; the venv's own pip/setuptools/wheel are tools, not dependencies, and not compared);
  * the `climb` console script runs and the shipped experiments resolve by name;
  * MuJoCo renders one non-blank frame headless through EGL (MUJOCO_GL=egl).
"""

from __future__ import annotations

import importlib
import importlib.metadata as md
import os
import re
import subprocess
import sys
import sysconfig
from pathlib import Path


def _fail(msg: str) -> None:
    print(f"image_check: FAILED: {msg}", file=sys.stderr)
    sys.exit(1)


def check_install() -> None:
    site = Path(sysconfig.get_paths()["purelib"]).resolve()
    for name in ("climb", "algos", "curricula", "cluster"):
        where = Path(importlib.import_module(name).__file__).resolve()
        if site not in where.parents:
            _fail(f"{name} imports from {where}, not from {site}")
    for stale in ("/app", "/src", "/opt/build"):
        if Path(stale).exists():
            _fail(f"{stale} exists in the image (a second copy of the sources or of the build venv)")
    print(f"image_check: packages import from {site}")


def check_versions(constraints: Path) -> None:
    pins = {}
    for line in constraints.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if "==" in line:
            name, version = line.split("==", 1)
            pins[re.sub(r"[-_.]+", "-", name).lower()] = version.strip()
    checked, wrong = 0, []
    for dist in md.distributions():
        name = re.sub(r"[-_.]+", "-", dist.metadata["Name"]).lower()
        if name in pins and name not in ("pip", "setuptools", "wheel"):
            checked += 1
            if dist.version.split("+")[0] != pins[name]:
                wrong.append(f"{name} {dist.version} (constraints.txt: {pins[name]})")
    if wrong:
        _fail("versions differ from constraints.txt: " + ", ".join(wrong))
    import ray
    import torch

    print(f"image_check: {checked} distributions at the versions of constraints.txt "
          f"(ray {ray.__version__}, torch {torch.__version__}, python {sys.version.split()[0]})")


def check_cli() -> None:
    version = subprocess.run(["climb", "--version"], check=True, capture_output=True, text=True).stdout
    listing = subprocess.run(["climb", "configs"], check=True, capture_output=True, text=True).stdout
    if not any(line.split()[:1] == ["default"] for line in listing.splitlines()):
        _fail(f"`climb configs` does not list the shipped experiment 'default':\n{listing}")
    from cluster.config.loader import load_config

    load_config("default")
    print(f"image_check: {version.strip()}; shipped experiments resolve by name")


def check_egl() -> None:
    if os.environ.get("MUJOCO_GL") != "egl":
        _fail(f"MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}, expected 'egl'")
    import mujoco

    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><light pos='0 0 3'/><geom type='plane' size='2 2 .1' rgba='.2 .6 .2 1'/>"
        "<geom type='sphere' pos='0 0 .3' size='.3' rgba='.9 .2 .2 1'/></worldbody></mujoco>"
    )
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with mujoco.Renderer(model, height=48, width=64) as renderer:
        renderer.update_scene(data)
        frame = renderer.render()
    if frame.shape != (48, 64, 3) or int(frame.max()) == 0:
        _fail(f"EGL render gave a blank or misshapen frame: shape {frame.shape}, max {frame.max()}")
    print(f"image_check: EGL rendered a {frame.shape[1]}x{frame.shape[0]} frame (mean {frame.mean():.1f})")


def main() -> None:
    constraints = Path(sys.argv[1] if len(sys.argv) > 1 else "/opt/climb-constraints.txt")
    if Path.cwd() != Path("/tmp"):
        os.chdir("/tmp")  # never import from a source folder by accident
    check_install()
    check_versions(constraints)
    check_cli()
    check_egl()
    print("image_check: OK")


if __name__ == "__main__":
    main()
