"""ClimbAntEnv on real MuJoCo: reward terms, termination rules, levels, determinism, check_env."""

import math

import gymnasium
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import climb
from climb.courses import PRESETS, Course, Flat, Slope
from climb.env import ClimbAntEnv, EnvConfig, reward_terms

SHORT = Course((Flat(3.0), Slope(18.0, 3.0), Flat(1.0)), name="short")


def _place(env: ClimbAntEnv, x: float, height_above: float, upside_down: bool = False,
           vel: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
    """Hand-set the torso at x, ``height_above`` the local terrain, joints at rest, given velocity."""
    d = env.data
    d.qpos[:] = env.model.qpos0
    d.qpos[0] = x
    d.qpos[1] = 0.0
    d.qpos[2] = float(env.course.height(x)) + height_above
    d.qpos[3:7] = (0.0, 1.0, 0.0, 0.0) if upside_down else (1.0, 0.0, 0.0, 0.0)
    d.qvel[:] = 0.0
    d.qvel[:3] = vel
    mujoco.mj_forward(env.model, d)


def test_reward_terms_pure_function_hand_computed():
    cfg = EnvConfig()
    a = np.array([0.5, -0.5, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    cfrc = np.zeros((14, 6))
    cfrc[1, :] = [2.0, -3.0, 0.5, 0.0, 0.0, 0.0]  # clipped to [1, -1, 0.5]
    t = reward_terms(cfg, dx=0.1, dz=0.05, dt=0.05, action=a, cfrc_ext=cfrc, healthy=True)
    assert t["reward_forward"] == pytest.approx(2.0)
    assert t["reward_up"] == pytest.approx(1.0)
    assert t["reward_ctrl"] == pytest.approx(-0.5 * 1.5)
    assert t["reward_contact"] == pytest.approx(-0.5e-5 * 2.25)
    assert t["reward_healthy"] == 1.0
    fwd = reward_terms(EnvConfig(reward_mode="forward"), 0.1, 0.05, 0.05, a, cfrc, False)
    assert fwd["reward_up"] == 0.0 and fwd["reward_healthy"] == 0.0
    w = reward_terms(EnvConfig(up_reward_weight=2.0, ctrl_cost_weight=0.0), 0.1, 0.05, 0.05, a, None, True)
    assert w["reward_up"] == pytest.approx(2.0) and w["reward_ctrl"] == 0.0 and w["reward_contact"] == 0.0


def test_env_reward_terms_for_a_hand_set_state():
    env = ClimbAntEnv(course=SHORT)
    env.reset(seed=0)
    x0 = 1.5
    _place(env, x0, 0.6, vel=(1.0, 0.0, 0.5))
    action = np.full(8, 0.3)
    _, reward, terminated, _, info = env.step(action)
    x1, z1 = env.data.qpos[0], env.data.qpos[2]
    dt = env.dt
    assert dt == pytest.approx(0.05)
    assert info["reward_forward"] == pytest.approx((x1 - x0) / dt)
    assert info["reward_up"] == pytest.approx((z1 - 0.6) / dt)
    assert info["reward_forward"] > 0.5  # the hand-set forward velocity shows up
    assert info["reward_ctrl"] == pytest.approx(-0.5 * 8 * 0.09)
    f = np.clip(env.data.cfrc_ext, -1.0, 1.0)
    assert info["reward_contact"] == pytest.approx(-0.5e-5 * float(np.sum(f * f)))
    assert info["reward_healthy"] == 1.0 and not terminated
    keys = ("reward_forward", "reward_up", "reward_ctrl", "reward_contact", "reward_healthy")
    total = sum(info[k] for k in keys)
    assert reward == pytest.approx(total)


def test_forward_mode_ignores_up_and_sparse_pays_milestones():
    env = ClimbAntEnv(course=SHORT, reward_mode="forward")
    env.reset(seed=0)
    _place(env, 1.5, 0.6, vel=(0.0, 0.0, 1.0))
    _, reward, _, _, info = env.step(np.zeros(8))
    assert info["reward_up"] == 0.0
    expected = info["reward_forward"] + info["reward_ctrl"] + info["reward_contact"] + 1.0
    assert reward == pytest.approx(expected)

    env = ClimbAntEnv(course=SHORT, reward_mode="sparse", milestone_spacing=1.0, milestone_reward=2.0)
    _, info0 = env.reset(seed=0)
    x_start = env.data.qpos[0]
    _, r, _, _, info = env.step(np.zeros(8))
    assert r == 0.0 and info["reward_sparse"] == 0.0 and "reward_forward" in info
    _place(env, x_start + 2.3, 0.6)  # hand-set 2.3 m of progress: two new milestones
    _, r, _, _, info = env.step(np.zeros(8))
    assert r == pytest.approx(4.0) and info["reward_sparse"] == pytest.approx(4.0)
    _, r, _, _, _ = env.step(np.zeros(8))
    assert r == 0.0  # milestones are paid once


def test_torso_contact_terminates():
    env = ClimbAntEnv(course=SHORT, terminate_when_unhealthy=False)
    env.reset(seed=0)
    _place(env, 1.5, 0.23, upside_down=True)  # sphere of radius 0.25 pressed into the ground
    _, _, terminated, truncated, info = env.step(np.zeros(8))
    assert terminated and not truncated
    assert info["torso_contact"] and not info["success"] and not info["unstable"]

    env = ClimbAntEnv(course=SHORT, terminate_when_unhealthy=False, terminate_on_torso_contact=False)
    env.reset(seed=0)
    _place(env, 1.5, 0.23, upside_down=True)
    _, _, terminated, _, info = env.step(np.zeros(8))
    assert info["torso_contact"] and not terminated


def test_healthy_range_is_relative_to_local_terrain():
    env = ClimbAntEnv(course=PRESETS["slope-45"])
    env.reset(seed=0)
    x = 3.0 + 3.0  # on the 45 degree slope: terrain 3 m high, far above Ant-v5's world-z limit of 1.0
    _place(env, x, 0.7)
    _, _, terminated, _, info = env.step(np.zeros(8))
    assert info["terrain_height"] > 2.7
    assert info["height"] > 3.0 and info["healthy"] and not terminated
    _place(env, 1.0, 1.6)  # flying: too high above the ground
    _, _, terminated, _, info = env.step(np.zeros(8))
    assert terminated and not info["healthy"] and not info["torso_contact"]


def test_success_at_end_of_course():
    env = ClimbAntEnv(course=SHORT)
    env.reset(seed=0)
    _place(env, SHORT.length + 0.05, 0.6)
    _, _, terminated, _, info = env.step(np.zeros(8))
    assert terminated and info["success"]
    assert info["segment_index"] == len(SHORT.segments) - 1

    env = ClimbAntEnv(course=SHORT, success_reward=10.0)
    env.reset(seed=0, options={"start_x": SHORT.length - 0.2})
    _place(env, SHORT.length - 0.05, 0.6, vel=(3.0, 0.0, 0.0))
    _, r, terminated, _, info = env.step(np.zeros(8))
    assert terminated and info["success"] and r > 10.0


def _land(env: ClimbAntEnv) -> int:
    """Step with zero actions until the first foot contact after the spawn drop; returns the steps taken."""
    for t in range(1, 30):
        env.step(np.zeros(8))
        if env._landed:
            return t
    raise AssertionError("the Ant never touched down")


def test_airborne_rule_thesis_4_5():
    env = ClimbAntEnv(course=SHORT, max_airborne_steps=2)
    env.reset(seed=0)
    _land(env)
    _place(env, 1.5, 0.95)  # healthy height, feet clear of the ground for a few steps
    ends = [env.step(np.zeros(8))[2] for _ in range(3)]
    assert ends == [False, False, True]
    env.reset(seed=0)
    for _ in range(30):  # standing on its feet: never airborne for long
        _, _, terminated, _, _ = env.step(np.zeros(8))
        assert not terminated


def test_stall_rule_ends_a_standing_ant_and_progress_restarts_the_count():
    env = ClimbAntEnv(course=SHORT, stall_steps=5, stall_distance=0.1)
    _, info = env.reset(seed=0)
    assert info["stalled"] is False
    ends = []
    for _ in range(5):  # zero actions: the Ant drops onto its feet and stands, no progress
        _, _, terminated, _, info = env.step(np.zeros(8))
        ends.append((terminated, info["stalled"]))
    assert ends == [(False, False)] * 4 + [(True, True)]
    env.reset(seed=0)
    for _ in range(4):
        env.step(np.zeros(8))
    x0 = env.data.qpos[0]
    _place(env, x0 + 0.5, 0.6)  # 0.5 m of new progress at the next step: the count starts again there
    for k in range(6):
        _, _, terminated, _, info = env.step(np.zeros(8))
        assert info["max_distance"] > 0.4
        assert terminated == (k == 5) and info["stalled"] == (k == 5)
    env = ClimbAntEnv(course=SHORT)  # off by default
    env.reset(seed=0)
    for _ in range(30):
        _, _, terminated, _, info = env.step(np.zeros(8))
        assert not terminated and not info["stalled"]


@pytest.mark.parametrize("seed", range(6))
def test_spawn_drop_is_not_airborne_and_not_max_height(seed):
    """The Ant spawns with its legs level with the torso and drops about 3 steps before a foot touches:
    neither the airborne rule nor max_height may count that drop."""
    env = ClimbAntEnv(course="slope-18", max_airborne_steps=1)
    _, info = env.reset(seed=seed)
    assert info["healthy"] and info["max_height"] == info["height"]  # the spawn height until touch-down
    heights = []
    for _ in range(30):
        _, _, terminated, _, info = env.step(np.zeros(8))
        heights.append(info["height"])
        if env._landed:
            break
    assert env._landed and not terminated and env._airborne == 0  # the drop did not count as airborne
    for _ in range(3):
        _, _, terminated, _, info = env.step(np.zeros(8))
        heights.append(info["height"])
    landed_at = len(heights) - 4
    assert info["max_height"] == max(heights[landed_at:])  # from touch-down on, the drop left out


def test_spawn_on_the_apron_of_a_course_that_starts_with_a_slope_is_level():
    """x < 0 is the level apron before the course: no pitched spawn there, health measured vertically."""
    course = Course((Slope(45.0, 4.0), Flat(2.0)), name="steep-start")
    env = ClimbAntEnv(course=course, start_x=-1.0, reset_noise_scale=0.0)
    env.reset(seed=0)
    np.testing.assert_allclose(env.data.qpos[3:7], [1.0, 0.0, 0.0, 0.0])  # upright, not pitched 45 degrees
    for _ in range(10):
        _, _, terminated, _, info = env.step(np.zeros(8))
        assert not terminated and info["healthy"]


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_action_ends_the_episode_as_unstable(bad):
    env = ClimbAntEnv(course=SHORT)
    env.reset(seed=0)
    action = np.zeros(8)
    action[3] = bad
    obs, reward, terminated, _, info = env.step(action)
    assert terminated and info["unstable"] and reward == 0.0 and np.isfinite(obs).all()


@pytest.mark.parametrize("how", ["nan_qpos", "huge_qvel"])
def test_non_finite_physics_terminates_flagged_without_crash(how):
    env = ClimbAntEnv(course=SHORT)
    env.reset(seed=0)
    if how == "nan_qpos":
        env.data.qpos[7] = np.nan
    else:
        env.data.qvel[:] = 1e200
    obs, reward, terminated, _, info = env.step(np.zeros(8))
    assert terminated and info["unstable"] and reward == 0.0
    assert np.isfinite(obs).all()
    obs, info = env.reset(seed=1)  # the env is usable again
    assert np.isfinite(obs).all()
    _, _, terminated, _, info = env.step(np.zeros(8))
    assert not info["unstable"] and not terminated


def test_observation_layout():
    env = ClimbAntEnv(course=PRESETS["steps-small"], n_terrain_samples=4, terrain_sample_spacing=0.5,
                      reset_noise_scale=0.0)
    obs, _ = env.reset(seed=0, options={"start_x": 2.2})
    assert obs.shape == env.observation_space.shape == (27 + 1 + 4,)
    q = env.data.qpos
    np.testing.assert_allclose(obs[:13], q[2:])
    np.testing.assert_allclose(obs[13:27], env.data.qvel)
    c = env.course
    h = c.height(q[0])
    assert obs[27] == pytest.approx(q[2] - h)
    ahead = c.height(q[0] + 0.5 * np.arange(1, 5)) - h
    np.testing.assert_allclose(obs[28:], ahead)
    assert obs[28:].max() > 0.0  # the first step is visible ahead
    # a scan from behind the torso: 0.1 m apart from 0.3 m behind it
    scan = ClimbAntEnv(course=PRESETS["steps-small"], n_terrain_samples=12, terrain_sample_spacing=0.1,
                       terrain_sample_start=-0.3, reset_noise_scale=0.0)
    obs, _ = scan.reset(seed=0, options={"start_x": 2.2})
    x = scan.data.qpos[0]
    assert obs.shape == (27 + 1 + 12,)
    np.testing.assert_allclose(obs[28:], c.height(x - 0.3 + 0.1 * np.arange(12)) - c.height(x))
    big = ClimbAntEnv(course="flat", include_cfrc_ext_in_observation=True, n_terrain_samples=0)
    assert big.reset(seed=0)[0].shape == (27 + 1 + 78,)


def test_level_change_through_reset_options():
    env = gymnasium.make("climb/AntSlope-v0", slope_deg=9.0)
    u = env.unwrapped
    env.reset(seed=0)
    assert u.course.segments[1].angle_deg == 9.0
    model_9, own = u.model, u.course.name.split("@")[0]
    _, info = env.reset(seed=0, options={"slope_deg": 27.0})
    assert u.course.segments[1].angle_deg == 27.0
    assert u.model is model_9  # the same structure: the terrain moved in place (test_level_change.py)
    x_slope = u.course.segment_bounds(1)[0] + 1.0
    assert u.course.height(x_slope) == pytest.approx(math.tan(math.radians(27.0)))
    env.reset(seed=0)  # the level stays until changed
    assert u.course.segments[1].angle_deg == 27.0
    env.reset(seed=0, options={"course": "steps-large"})
    assert u.course.segments[1].kind == "steps" and u.model is not model_9
    env.reset(seed=0, options={"course": "grooved-18", "slope_deg": None, "start_x": 5.0})
    assert u.course.name == "grooved-18"
    assert u.data.qpos[0] == pytest.approx(5.0 - 0.75 * math.sin(math.radians(18.0)), abs=0.11)
    o, _, _, _, info = env.step(env.action_space.sample())
    assert info["segment_index"] == 1 and info["segment_slope_deg"] == 18.0
    env.reset(seed=0, options={"course": None, "start_x": None})  # back to the env's own course
    assert u.course.name.split("@")[0] == own and u.course.segments[1].kind == "slope"
    for bad in ({"slope": 3}, {"slope_deg": 95.0}, {"course": "nope"}):
        with pytest.raises(ValueError):
            env.reset(options=bad)


def test_a_bad_start_x_is_refused_without_sticking():
    env = gymnasium.make("climb/AntSlope-v0", course="slope-18")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"start_x: 100.0 is outside \[-2, "):
        env.reset(options={"start_x": 100.0})
    env.reset(seed=0)  # the env kept its previous level
    env.reset(seed=0, options={"start_x": 11.5})
    with pytest.raises(ValueError, match="course 'steps-small'"):  # 11.5 m is past the end (11 m) of this one
        env.reset(options={"course": "steps-small"})
    assert env.unwrapped.course.name == "slope-18"


def test_a_start_x_range_spawns_somewhere_new_at_every_reset_and_a_seed_repeats_it():
    env = gymnasium.make("climb/AntGroovedSlope-v0", course="grooved-18", reset_noise_scale=0.0)
    starts = []
    for seed in range(8):
        env.reset(seed=seed, options={"start_x": [2.0, 10.0]})
        starts.append(float(env.unwrapped.data.qpos[0]))
        _, _, terminated, _, _ = env.step(np.zeros(8))
        assert not terminated  # a spawn on the slope stands
    assert len({round(x, 3) for x in starts}) == 8 and 1.5 < min(starts) and max(starts) < 10.5
    env.reset(seed=3, options={"start_x": [2.0, 10.0]})
    assert float(env.unwrapped.data.qpos[0]) == starts[3]
    env.reset(seed=3)  # the range stays the env's level until an option changes it
    assert float(env.unwrapped.data.qpos[0]) == starts[3]
    with pytest.raises(ValueError, match=r"start_x: 100.0 is outside \[-2, "):
        env.reset(options={"start_x": [2.0, 100.0]})
    with pytest.raises(ValueError, match="has low > high"):
        env.reset(options={"start_x": [5.0, 2.0]})
    with pytest.raises(ValueError, match="range"):
        env.reset(options={"start_x": [1.0, 2.0, 3.0]})


@pytest.mark.parametrize("course", ["slope-36", "slope-45", "grooved-45"])
def test_standing_on_a_steep_slope_is_healthy(course):
    """Torso height is checked along the surface normal: 0.75 m from a 45 degree slope is 1.06 m above it."""
    env = gymnasium.make("climb/AntSlope-v0", course=course)
    u = env.unwrapped
    x = u.course.segment_bounds(1)[0] + 2.0
    for seed in range(5):
        env.reset(seed=seed, options={"start_x": x})
        _, _, terminated, _, info = env.step(np.zeros(8))
        assert not terminated, (course, seed, info["height_above_terrain"])


def test_same_seed_same_trajectory():
    def rollout(seed):
        env = gymnasium.make("climb/AntGroovedSlope-v0")
        env.action_space.seed(seed)
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for _ in range(40):
            obs, r, te, tr, _ = env.step(env.action_space.sample())
            out.append(np.append(obs, r))
            if te or tr:
                out.append(env.reset()[0])
        return np.concatenate(out)

    a, b, c = rollout(3), rollout(3), rollout(4)
    np.testing.assert_array_equal(a, b)
    assert a.shape != c.shape or not np.array_equal(a, c)


@pytest.mark.parametrize("env_id", list(climb.ENV_IDS))
def test_check_env_every_id(env_id):
    env = gymnasium.make(env_id)
    # Rendering is checked on its own in test_render.py (EGL frame not blank).
    check_env(env.unwrapped, skip_render_check=True)
    assert env.spec.max_episode_steps == climb.ENV_IDS[env_id][1]
    env.close()


def test_info_keys_every_step():
    env = gymnasium.make("climb/AntMultiSlope-v0")
    _, info = env.reset(seed=0)
    keys = {"x_progress", "height", "max_height", "max_distance", "segment_index", "segment_slope_deg",
            "success", "unstable", "reward_forward", "reward_up", "reward_ctrl", "reward_contact",
            "reward_healthy"}
    assert keys <= set(info)
    for _ in range(5):
        _, _, _, _, info = env.step(env.action_space.sample())
        assert keys <= set(info)
        assert isinstance(info["success"], bool) and isinstance(info["unstable"], bool)
    assert info["max_height"] >= info["height"] - 1e-12


@pytest.mark.parametrize("kwargs, field", [
    ({"reward_mode": "dense"}, "reward_mode"),
    ({"n_terrain_samples": -1}, "n_terrain_samples"),
    ({"terrain_sample_start": -6.0}, "terrain_sample_start"),
    ({"healthy_height_range": (1.0, 0.2)}, "healthy_height_range"),
    ({"ctrl_cost_weight": -0.5}, "ctrl_cost_weight"),
    ({"frame_skip": 0}, "frame_skip"),
    ({"milestone_spacing": 0.0}, "milestone_spacing"),
    ({"stall_steps": -1}, "stall_steps"),
    ({"stall_steps": 1.5}, "stall_steps"),
    ({"stall_distance": 0.0}, "stall_distance"),
    ({"no_such_option": 1}, "no_such_option"),
    ({"course": "slope-100"}, "course"),
    ({"slope_deg": 91.0}, "slope_deg"),
])
def test_bad_env_kwargs(kwargs, field):
    with pytest.raises(ValueError, match=field):
        gymnasium.make("climb/AntClimb-v0", **kwargs)


def test_only_rgb_array_rendering():
    with pytest.raises(ValueError, match="render_mode"):
        ClimbAntEnv(render_mode="human")


def test_friction_kwarg_and_reset_option():
    env = gymnasium.make("climb/AntSlope-v0", friction=0.9)
    u = env.unwrapped
    env.reset(seed=0)
    lo, hi = u._compiled.terrain_geoms
    np.testing.assert_allclose(u.model.geom_friction[lo:hi, 0], 0.9)
    env.reset(seed=0, options={"friction": None, "slope_deg": 27.0})
    assert u.course.friction == 1.5 and u.course.segments[1].angle_deg == 27.0
    with pytest.raises(ValueError, match="friction"):
        env.reset(options={"friction": 0.0})


def test_walking_over_a_deep_groove_is_not_unhealthy():
    # 0.3 m wide grooves (the footholds before 2026-12-24): deep under the torso at 45 degrees
    env = ClimbAntEnv(course=PRESETS["grooved-45"].vary(groove_width=0.3), reset_noise_scale=0.0)
    env.reset(seed=0)
    c = env.course
    x0, _ = c.segment_bounds(1)
    g = c.segments[1]
    s_mid = g.cuts()[3][0] + 0.5 * g.groove_width
    x = x0 + s_mid * math.cos(math.radians(45.0))
    # 0.8 m above the slope's surface, 1.22 m above the groove floor below the torso.
    d = env.data
    d.qpos[:] = env.model.qpos0
    d.qpos[0], d.qpos[2] = x, float(c.surface_height(x)) + 0.8
    d.qvel[:] = 0.0
    mujoco.mj_forward(env.model, d)
    obs = env._obs()
    assert obs[27] == pytest.approx(0.8)
    x_ahead = d.qpos[0] + 0.5 * np.arange(1, 6)
    np.testing.assert_allclose(obs[28:], c.height(x_ahead) - c.surface_height(d.qpos[0]))
    _, _, terminated, _, info = env.step(np.zeros(8))
    assert info["healthy"] and not terminated
    assert info["terrain_height"] <= info["surface_height"]
    assert c.height(x) < c.surface_height(x) - 0.2  # the groove under the hand-set torso is deep
