"""Feasibility of every preset: does a passive Ant (zero torque) stay put, slide or tumble?

For each preset and each of its non-flat segments, the Ant is spawned (pitched into the slope, on
its feet) 25% of the way along the segment, no termination, for ``--seconds`` of simulated time and
several reset-noise seeds, under two controllers:

* ``passive``: zero torque (can the Ant stand at all);
* ``crouch``: a fixed-posture PD controller (hips 0, ankles 0.6 rad: torso lowered), no learning.
  It tells terrain that gives no grip (the Ant slides whatever it does) from terrain where a
  passive Ant merely tips over backwards because its centre of mass is too high.

A design check then repeats both on 45 degree slopes with deeper/wider grooves.

The outcome is classified from the last 25% of the run (after the body has settled):

* ``tumbles``: the torso's up axis ends tilted > 60 deg from the surface normal (flipped over);
* ``touches``: otherwise, if the torso touched the terrain after landing (it sagged onto its belly:
  an episode of the env would end there);
* ``slides``: otherwise, if the torso moves faster than ``--slide-speed`` m/s along x;
* ``creeps``: otherwise, if it moves faster than ``--still-speed`` m/s. MuJoCo's soft contacts let
  a loaded foot creep at mm-cm/s even well inside the friction cone; this is that, not slipping;
* ``stays``: otherwise.

Writes ``benchmarks/results/feasibility.md`` (itself, with the command, machine and date).

    OMP_NUM_THREADS=1 python -m benchmarks.feasibility --seconds 10 --seeds 3
"""

from __future__ import annotations

import math

import numpy as np

from benchmarks.machine import machine
from benchmarks.report import header, parser, write_report
from climb.courses import PRESETS, Course, Flat, GroovedSlope
from climb.env import ClimbAntEnv

#: qpos index of the joint driven by each actuator (ant.xml actuator order: hip_4, ankle_4, hip_1, ...).
_ACT_QPOS = np.array([13, 14, 7, 8, 9, 10, 11, 12])
#: Crouch posture per actuator: hips 0, ankles at 0.6 rad (near their lower limit: lower leg flatter,
#: torso lower), with the signs of ant.xml.
_CROUCH = np.array([0.0, 0.6, 0.0, 0.6, 0.0, -0.6, 0.0, -0.6])


OUTCOMES = ["stays", "creeps", "slides", "touches", "tumbles"]


def crouch_action(env: ClimbAntEnv, kp: float = 3.0, kd: float = 0.2) -> np.ndarray:
    """PD action (8,) holding the crouch posture; gains in action units per rad and rad/s."""
    q = env.data.qpos[_ACT_QPOS]
    qd = env.data.qvel[_ACT_QPOS - 1]
    return np.clip(kp * (_CROUCH - q) - kd * qd, -1.0, 1.0)


def probe(course, index: int, seconds: float, seed: int, still_speed: float, slide_speed: float,
          controller: str = "passive") -> dict:
    """Run one Ant on segment ``index`` of ``course``; returns outcome and measurements."""
    x0, x1 = course.segment_bounds(index)
    env = ClimbAntEnv(course=course, terminate_when_unhealthy=False, terminate_on_torso_contact=False,
                      start_x=x0 + 0.25 * (x1 - x0))
    env.reset(seed=seed)
    steps = int(round(seconds / env.dt))
    t_settle = int(0.75 * steps)
    torso_contact = False
    x_settle = None
    seg = course.segments[index]
    a = math.radians(seg.angle_deg) if seg.kind in ("slope", "grooved-slope", "potholes") else 0.0
    normal = np.array([-math.sin(a), 0.0, math.cos(a)])
    info = {}
    for k in range(steps):
        if k == t_settle:
            x_settle = float(env.data.qpos[0])
        action = np.zeros(8) if controller == "passive" else crouch_action(env)
        _, _, _, _, info = env.step(action)
        torso_contact |= info["torso_contact"] and k >= 2
    up = env.data.xmat[env._compiled.torso_body].reshape(3, 3)[:, 2]
    tilt = math.degrees(math.acos(float(np.clip(up @ normal, -1.0, 1.0))))
    speed = abs(float(env.data.qpos[0]) - x_settle) / ((steps - t_settle) * env.dt)
    env.close()
    if tilt > 60.0:
        outcome = "tumbles"
    elif torso_contact:
        outcome = "touches"
    elif speed > slide_speed:
        outcome = "slides"
    elif speed > still_speed:
        outcome = "creeps"
    else:
        outcome = "stays"
    return {"outcome": outcome, "speed": speed, "tilt": tilt, "unstable": info.get("unstable", False)}


def measure(args, label: str, course, i: int) -> list[str]:
    """The table cells of segment ``i`` of ``course``: per controller the worst outcome over the seeds, every
    seed's, the highest speed and tilt."""
    cells = []
    for controller in ("passive", "crouch"):
        res = [probe(course, i, args.seconds, s, args.still_speed, args.slide_speed, controller)
               for s in range(args.seeds)]
        outcomes = [r["outcome"] for r in res]
        worst = max(outcomes, key=OUTCOMES.index)
        cells += [f"**{worst}**", "/".join(outcomes), f"{max(r['speed'] for r in res):.4f}",
                  f"{max(r['tilt'] for r in res):.0f}"]
    print(f"{label:28s} seg {i}: passive {cells[0]} ({cells[1]}), crouch {cells[4]} ({cells[5]})", flush=True)
    return cells


def report(args, rows: list[list[str]], design: list[list[str]], before: dict, argv) -> list[str]:
    lines = header("Feasibility: passive Ant (zero torque) on every preset", __file__, argv,
                   env=("OMP_NUM_THREADS",), packages=("mujoco",), before=before, after=machine())
    lines += [
        f"Ant spawned on its feet 25% into each non-flat segment, for {args.seconds:g} s, "
        f"{args.seeds} reset-noise seeds. Outcome from the last 25% of the run: `tumbles` = torso ends "
        "tilted > 60 deg from the surface normal; `touches` = the torso touched the terrain after landing "
        "(an env episode would end there); `slides` = torso moves faster than "
        f"{args.slide_speed:g} m/s along x; `creeps` = faster than {args.still_speed:g} m/s (MuJoCo's soft "
        "contacts let loaded feet creep slowly even inside the friction cone); else `stays`. Worst outcome "
        "over seeds; speed/tilt are the maxima over seeds.",
        "",
        "`crouch` is a fixed-posture PD controller (hips 0, ankles 0.6 rad, kp=3, kd=0.2 in action units), "
        "not a learned policy: it shows whether the terrain gives enough grip for an Ant that keeps its "
        "body low.",
        "",
    ]
    head = ["| preset | segment | passive | per seed | speed (m/s) | tilt (deg) | crouch | per seed | "
            "speed (m/s) | tilt (deg) |", "|---|---|---|---|---|---|---|---|---|---|"]
    lines += head + ["| " + " | ".join(r) + " |" for r in rows]
    lines += ["", "## Design check: groove depth on the steepest slopes", ""] + head
    lines += ["| " + " | ".join(r) + " |" for r in design]
    return lines


def main(argv: list[str] | None = None) -> int:
    p = parser(__doc__, out="feasibility.md")
    p.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per probe")
    p.add_argument("--seeds", type=int, default=3, help="reset-noise seeds per probe")
    p.add_argument("--still-speed", type=float, default=0.005, help="m/s below which the Ant 'stays'")
    p.add_argument("--slide-speed", type=float, default=0.03, help="m/s above which the Ant 'slides'")
    p.add_argument("--presets", nargs="*", default=list(PRESETS), help="preset names")
    args = p.parse_args(argv)
    before = machine()
    rows = []
    for name in args.presets:
        course = PRESETS[name]
        for i, seg in enumerate(course.segments):
            if seg.kind == "flat" and name != "flat":
                continue
            rows.append([name, f"{i}: {seg.describe()}"] + measure(args, name, course, i))
    design = []
    for angle in (36.0, 45.0):
        for depth, width in ((0.1, 0.2), (0.2, 0.3), (0.3, 0.2), (0.3, 0.3)):
            c = Course((Flat(3.0), GroovedSlope(angle, 8.0, 0.5, depth, width), Flat(2.0)), name="check")
            design.append([f"{angle:g} deg, grooves {depth:g} m deep x {width:g} m wide every 0.5 m", "1"]
                          + measure(args, f"{angle:g} deg grooves {depth}x{width}", c, 1))
    write_report(args.out, report(args, rows, design, before, argv), echo=False)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
