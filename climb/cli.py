"""``climb envs`` and ``climb preview``: see the environments and courses.

    climb envs [--json]                     list env ids (defaults, time limits) and every preset's dimensions
    climb preview COURSE --out FILE.png     render one frame of the Ant standing on COURSE
    climb preview COURSE --out FILE.mp4     render a short clip with random actions

``python -m climb ...`` does the same without the rest of the toolkit. Rendering is headless:
``MUJOCO_GL`` defaults to ``egl`` here.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is first imported; headless by default

from climb import ENV_IDS  # noqa: E402
from climb.courses import PRESETS, get_course  # noqa: E402


def _cmd_envs(args: argparse.Namespace) -> int:
    if args.json:
        print(json.dumps({
            "envs": {k: {"kwargs": kw, "max_episode_steps": steps} for k, (kw, steps) in ENV_IDS.items()},
            "presets": {k: c.describe() for k, c in PRESETS.items()},
        }, indent=2))
        return 0
    print("Environment ids (any climb.env.EnvConfig field is a gymnasium.make kwarg):")
    for env_id, (kw, steps) in ENV_IDS.items():
        print(f"  {env_id:26s} course={kw['course']!r:24s} max_episode_steps={steps}")
    print("\nCourse presets (x along the course, rise = height gained; reaching length_x is success):")
    for name, c in PRESETS.items():
        d = c.describe()
        print(f"  {name:22s} length_x={d['length_x_m']:7.2f} m  rise={d['rise_m']:6.2f} m  "
              f"width={d['width_m']:g} m  friction={d['friction']:g}")
        for s in d["segments"]:
            print(f"      - {s}")
    return 0


def check_output_file(flag: str, path: str | os.PathLike) -> None:
    """Raise ``ValueError("--out x/y.png: ...")`` unless ``path`` can be written: its folder exists and is
    writable, and it is not a folder itself. Checked before the work that produces it (rendering)."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise ValueError(f"{flag} {path}: is a folder; name a file")
    if not os.path.isdir(folder):
        raise ValueError(f"{flag} {path}: the folder {folder} does not exist")
    if not os.access(folder, os.W_OK) or (os.path.exists(path) and not os.access(path, os.W_OK)):
        raise ValueError(f"{flag} {path}: not writable here (permission denied or a read-only file system)")


def _cmd_preview(args: argparse.Namespace) -> int:
    import numpy as np

    from climb.env import ClimbAntEnv

    out = args.out
    ext = os.path.splitext(out)[1].lower()
    if ext not in (".png", ".mp4"):
        raise ValueError(f"--out={out!r} must end in .png or .mp4")
    check_output_file("--out", out)
    course = get_course(args.course)
    env = ClimbAntEnv(course=course, slope_deg=args.slope_deg, render_mode="rgb_array", width=args.width,
                      height=args.height, camera_distance=args.distance, start_x=args.start_x)
    import imageio.v2 as imageio

    env.reset(seed=args.seed)
    rng = np.random.default_rng(args.seed)
    if ext == ".png":
        for _ in range(10):  # let the Ant settle on its feet
            env.step(np.zeros(8))
        imageio.imwrite(out, env.render())
    else:
        frames = [env.render()]
        for _ in range(args.steps):
            _, _, terminated, _, _ = env.step(rng.uniform(-1.0, 1.0, size=8))
            frames.append(env.render())
            if terminated:
                env.reset()
        imageio.mimwrite(out, frames, fps=env.metadata["render_fps"], macro_block_size=1)
    env.close()
    print(f"wrote {out}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``envs`` and ``preview`` subcommands (each sets ``func(args) -> int``)."""
    p = subparsers.add_parser("envs", help="list the climbing env ids and course presets")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=_cmd_envs)

    p = subparsers.add_parser("preview", help="render a course to .png (one frame) or .mp4 (random actions)")
    p.add_argument("course", help=f"preset name, one of: {', '.join(PRESETS)}")
    p.add_argument("--out", required=True, help="output file, .png or .mp4")
    p.add_argument("--steps", type=int, default=100, help="mp4: env steps of random actions (default 100)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--slope-deg", type=float, default=None, help="set every slope segment to this angle")
    p.add_argument("--start-x", type=float, default=None, help="spawn x (default: the course's spawn_x)")
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.add_argument("--distance", type=float, default=6.0, help="camera distance from the torso (m)")
    p.set_defaults(func=_cmd_preview)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m climb", description="Ant climbing environments.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    register(sub)
    args = parser.parse_args(argv)
    if args.command is None:
        args = parser.parse_args(["envs"])
    try:
        return args.func(args)
    except ValueError as err:
        print(f"climb: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
