"""Level changes at reset: the continuous options, info["progress"], and in-place terrain edits that
must give exactly the physics of a fresh compile (climb.terrain.edit_terrain, climb.bvh)."""

import copy
import math

import mujoco
import numpy as np
import pytest

from climb.bvh import refit_world_bvh, world_tree
from climb.courses import PRESETS, Course, Flat, GroovedSlope, Potholes
from climb.env import ClimbAntEnv
from climb.terrain import compile_course, edit_terrain, ray_height, terrain_signature


def _numeric_fields(m: mujoco.MjModel) -> dict[str, np.ndarray]:
    """Every numeric array of a model and its statistics; names are left out (the model name is the
    course's, which an edit keeps)."""
    out = {}
    for k in dir(m):
        if k.startswith(("_", "name")) or k in ("paths", "text_data"):
            continue
        v = getattr(m, k, None)
        if isinstance(v, np.ndarray):
            out[k] = v
    for k in ("center", "extent", "meaninertia", "meanmass", "meansize"):
        out[f"stat.{k}"] = np.asarray(getattr(m.stat, k))
    return out


def _assert_same_model(edited: mujoco.MjModel, compiled: mujoco.MjModel) -> None:
    """Every numeric field equal, but the world body's collision tree, which only has to be valid."""
    a, b = _numeric_fields(edited), _numeric_fields(compiled)
    assert a.keys() == b.keys() and len(a) > 300
    differ = [k for k in b if not k.startswith("bvh_") and
              (a[k].shape != b[k].shape or not np.array_equal(a[k], b[k]))]
    assert not differ, differ
    n_world = compiled.body_bvhnum[0]
    for k in ("bvh_aabb", "bvh_child", "bvh_nodeid", "bvh_depth"):  # the Ant's own trees
        np.testing.assert_array_equal(a[k][n_world:], b[k][n_world:])
    _assert_tree_holds_its_geoms(edited, compiled)


def _assert_tree_holds_its_geoms(edited: mujoco.MjModel, compiled: mujoco.MjModel) -> None:
    """Each node of the edited world tree holds the exact boxes of its geoms (the compiled model's
    leaves), to 1e-12, and is no more than 2 nm larger."""
    exact = {}
    for node in range(compiled.body_bvhnum[0]):
        g = compiled.bvh_nodeid[node]
        if g >= 0:
            c, h = compiled.bvh_aabb[node, :3], compiled.bvh_aabb[node, 3:]
            exact[int(g)] = (c - h, c + h)
    tree = world_tree(edited)
    g0 = edited.body_geomadr[0]
    for node, (lo, hi) in enumerate(tree.bounds.reshape(-1, 2)):
        geoms = tree.order[lo:hi] + g0
        want_lo = np.min([exact[int(g)][0] for g in geoms], axis=0)
        want_hi = np.max([exact[int(g)][1] for g in geoms], axis=0)
        c, h = edited.bvh_aabb[node, :3], edited.bvh_aabb[node, 3:]
        assert np.all(c - h <= want_lo + 1e-12) and np.all(c + h >= want_hi - 1e-12), node
        assert np.all(want_lo - (c - h) < 2e-9) and np.all((c + h) - want_hi < 2e-9), node


# (course, level before, level after): the same terrain structure on both sides
IN_PLACE = [
    ("slope-18", {}, {"slope_deg": 33.0, "friction": 0.7}),
    ("slope-18", {"slope_deg": 27.0}, {"slope_deg": 0.0}),  # level boxes: geom_sameframe changes
    ("slope-18", {}, {"slope_deg": -15.0}),
    ("grooved-18", {}, {"slope_deg": 40.0}),  # the foothold rule: wider, deeper grooves
    ("grooved-18", {"slope_deg": 9.0}, {"slope_deg": 22.5, "groove_depth": 0.2, "friction": 0.5}),
    ("grooved-18", {"slope_deg": 30.0}, {"slope_deg": 33.0, "groove_depth": 0.2, "groove_width": 0.25}),
    ("multi-slope-potholes", {}, {"slope_deg": 12.0, "pothole_depth": 0.35}),
]


@pytest.mark.parametrize("name, before, after", IN_PLACE)
def test_an_in_place_level_change_matches_a_fresh_compile(name, before, after):
    env = ClimbAntEnv(course=name)
    env.reset(seed=0, options=before or None)
    model = env.model
    env.reset(seed=0, options=after)
    assert env.model is model  # edited, not compiled
    _assert_same_model(env.model, compile_course(env.course).model)


@pytest.mark.parametrize("name, before, after", IN_PLACE)
def test_trajectories_after_an_in_place_switch_equal_those_of_a_compiled_env(name, before, after):
    kw = {"terminate_when_unhealthy": False, "terminate_on_torso_contact": False}
    switched = ClimbAntEnv(course=name, **kw)
    switched.reset(seed=1, options=before or None)
    for a in np.random.default_rng(2).uniform(-1, 1, size=(20, 8)):  # dirty the data first
        switched.step(a)
    model = switched.model
    obs_a, _ = switched.reset(seed=3, options=after)
    assert switched.model is model
    direct = ClimbAntEnv(course=switched.course, **kw)  # the level compiled directly
    obs_b, _ = direct.reset(seed=3)
    np.testing.assert_array_equal(obs_a, obs_b)
    x_a, x_b = [], []
    for a in np.random.default_rng(4).uniform(-1, 1, size=(150, 8)):
        oa, ra, *_, ia = switched.step(a)
        ob, rb, *_, ib = direct.step(a)
        x_a.append(np.append(oa, [ra, switched.data.ncon]))
        x_b.append(np.append(ob, [rb, direct.data.ncon]))
    np.testing.assert_allclose(np.array(x_a), np.array(x_b), rtol=1e-12, atol=1e-12)
    assert ia["progress"] == ib["progress"]


def test_edit_terrain_for_every_preset_and_the_ray_casts_see_the_new_terrain():
    for course in PRESETS.values():
        target = course.vary(slope_deg=29.0, friction=0.9)
        assert terrain_signature(target) == terrain_signature(course)
        cc = compile_course(course).copy()
        edit_terrain(cc, target)
        _assert_same_model(cc.model, compile_course(target).model)
    cc = compile_course(PRESETS["grooved-18"]).copy()
    target = PRESETS["grooved-18"].vary(slope_deg=41.0, groove_depth=0.25)
    edit_terrain(cc, target)
    data = mujoco.MjData(cc.model)
    mujoco.mj_forward(cc.model, data)
    xs = np.linspace(-1.9, target.length + 2.9, 400)
    xs = xs[np.min(np.abs(xs[:, None] - target.profile.xp[None, :]), axis=1) > 1e-4]  # not on a wall
    ray = np.array([ray_height(cc.model, data, x) for x in xs])
    np.testing.assert_allclose(ray, target.height(xs), atol=1e-9)


def test_edit_terrain_refuses_another_structure():
    cc = compile_course(PRESETS["slope-18"]).copy()
    with pytest.raises(ValueError, match="structure"):
        edit_terrain(cc, PRESETS["grooved-18"])


def test_the_world_tree_is_refitted_and_keeps_its_shape():
    name = "multi-slope"
    for a, b in ((None, 30.0), (0.0, 45.0), (45.0, -20.0)):
        src = PRESETS[name] if a is None else PRESETS[name].with_slope(a)
        dst = PRESETS[name].with_slope(b)
        cc = compile_course(src).copy()
        shape = [cc.model.bvh_child.copy(), cc.model.bvh_nodeid.copy()]
        edit_terrain(cc, dst)
        _assert_same_model(cc.model, compile_course(dst).model)
        np.testing.assert_array_equal(cc.model.bvh_child, shape[0])
        np.testing.assert_array_equal(cc.model.bvh_nodeid, shape[1])
    # refitting the compiler's own boxes gives them back (to the 1 nm of slack)
    cc = compile_course(PRESETS["grooved-27"])
    m = copy.copy(cc.model)
    n = m.body_geomnum[0]
    leaf = np.empty((n, 6))
    for node in range(m.body_bvhnum[0]):
        g = m.bvh_nodeid[node]
        if g >= 0:
            leaf[g, :3] = m.bvh_aabb[node, :3] - m.bvh_aabb[node, 3:]
            leaf[g, 3:] = m.bvh_aabb[node, :3] + m.bvh_aabb[node, 3:]
    m.bvh_aabb[: m.body_bvhnum[0]] = 0.0
    refit_world_bvh(m, cc.tree, leaf)
    np.testing.assert_allclose(m.bvh_aabb, cc.model.bvh_aabb, rtol=0, atol=1e-12)


def test_a_structure_change_compiles_and_a_kept_structure_is_reused():
    env = ClimbAntEnv(course="grooved-18")
    env.reset(seed=0)
    m18 = env.model
    env.reset(seed=0, options={"groove_spacing": 0.7})  # fewer grooves: another structure
    assert env.model is not m18 and env.course.segments[1].groove_spacing == 0.7
    m07 = env.model
    env.reset(seed=0, options={"groove_spacing": None, "slope_deg": 30.0})
    assert env.model is m18  # the kept model of that structure, moved to the new level
    _assert_same_model(env.model, compile_course(env.course).model)
    env.reset(seed=0, options={"groove_spacing": 0.7, "slope_deg": None})
    assert env.model is m07
    _, _, _, _, info = env.step(np.zeros(8))
    assert not info["unstable"]


def test_in_place_edits_can_be_switched_off():
    class Compiling(ClimbAntEnv):
        in_place_edits = False

    env = Compiling(course="slope-18")
    env.reset(seed=0)
    m = env.model
    env.reset(seed=0, options={"slope_deg": 20.0})
    assert env.model is not m and env.model is compile_course(env.course).model


# ------------------------------------------------------------------------------ the new options
def test_groove_and_pothole_options_change_the_course_and_none_restores_it():
    env = ClimbAntEnv(course="multi-slope-potholes")
    env.reset(seed=0, options={"groove_depth": 0.15, "pothole_depth": 0.42})
    holes = [s for s in env.course.segments if s.kind == "potholes"]
    assert all(s.depth == 0.42 for s in holes)
    assert all(s.groove_depth == 0.15 for s in holes if s.groove_spacing > 0)
    assert all(s.groove_spacing == 0.0 for s in holes if s.angle_deg == 0.0)  # flat ones keep no grooves
    env.reset(seed=0, options={"groove_depth": None, "pothole_depth": None})
    assert env.course.segments == PRESETS["multi-slope-potholes"].segments

    env = ClimbAntEnv(course="grooved-18")
    env.reset(seed=0, options={"slope_deg": 40.0, "groove_depth": 0.12})
    g = env.course.segments[1]
    # slope first (the foothold rule gives 0.3 m deep x 0.2 m wide grooves), then the depth asked for
    assert (g.angle_deg, g.groove_width, g.groove_depth) == (40.0, 0.2, 0.12)
    s_mid = g.cuts()[2][0] + 0.5 * g.groove_width
    x = env.course.segment_bounds(1)[0] + s_mid * math.cos(math.radians(40.0))
    assert env.course.surface_height(x) - env.course.height(x) > 0.12  # the groove is there
    env.reset(seed=0, options={"slope_deg": 33.0, "groove_depth": 0.2, "groove_width": 0.25})
    g = env.course.segments[1]
    assert (g.angle_deg, g.groove_width, g.groove_depth, g.groove_spacing) == (33.0, 0.25, 0.2, 0.5)
    assert env.course.name == "grooved-18@33deg,groove_depth=0.2,groove_width=0.25"
    env.reset(seed=0, options={"groove_width": None, "groove_depth": None})  # back to the foothold rule
    assert (env.course.segments[1].groove_width, env.course.segments[1].groove_depth) == (0.2, 0.1)


@pytest.mark.parametrize("options, match", [
    ({"groove_depth": 0.6}, r"groove_depth: 0.6 is outside \(0, 0.45\]"),
    ({"groove_depth": 0.0}, r"groove_depth: 0.0 is outside \(0, 0.45\]"),
    ({"pothole_depth": -0.1}, r"pothole_depth: -0.1 is outside \(0, 0.45\]"),
    ({"groove_spacing": 200.0}, r"groove_spacing: 200.0 is outside \(0, 100\]"),
    ({"groove_spacing": 0.2}, r"groove_spacing: 0.2 is outside \(0.2, 100\]"),
    ({"groove_spacing": 0.25, "slope_deg": 40.0, "groove_width": 0.3},
     r"groove_spacing: 0.25 is outside \(0.3, 100\]"),
    ({"groove_spacing": 0.35, "groove_width": 0.4}, r"groove_spacing: 0.35 is outside \(0.4, 100\]"),
    ({"groove_width": 0.5}, r"groove_width: 0.5 is outside \(0, 0.5\): the grooves of course 'grooved-18'"),
    ({"groove_width": 2.5}, r"groove_width: 2.5 is outside \(0, 2\]"),
    ({"groove_depth": "deep"}, r"groove_depth: 'deep' is not a number"),
    ({"friction": True}, r"friction: True is not a number"),
    ({"pothole_depth": 0.3}, r"pothole_depth: course 'grooved-18' has no potholes"),
    ({"course": "slope-18"}, r"groove_depth: course 'slope-18' has no grooved segment"),  # the kept value
])
def test_bad_level_options_are_refused_and_leave_the_level_as_it_was(options, match):
    env = ClimbAntEnv(course="grooved-18")
    env.reset(seed=0, options={"groove_depth": 0.2, "slope_deg": 20.0})
    course, model = env.course, env.model
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options=options)
    env.reset(seed=0)
    assert env.course is course and env.model is model
    env.reset(seed=0, options={"course": "slope-18", "groove_depth": None})  # clearing it is allowed
    assert env.course.name == "slope-18@20deg"


def test_groove_options_on_a_course_without_grooves_name_the_option_and_the_course():
    env = ClimbAntEnv(course="slope-18")
    for name in ("groove_depth", "groove_width", "groove_spacing"):
        with pytest.raises(ValueError, match=f"{name}: course 'slope-18' has no grooved segment"):
            env.reset(options={name: 0.3})
    own = Course((Flat(2.0), Potholes(4.0, count=1, hole_length=0.5, depth=0.2)), name="holes")
    env = ClimbAntEnv(course=own)
    with pytest.raises(ValueError, match="groove_depth: course 'holes'"):
        env.reset(options={"groove_depth": 0.1})
    env.reset(options={"pothole_depth": 0.4})
    assert env.course.segments[1].depth == 0.4


def test_course_vary_lays_the_course_out_once_and_shares_layouts():
    c = PRESETS["grooved-27"]
    assert c.vary(friction=0.6).profile is c.profile  # friction only: the same layout
    v = c.vary(slope_deg=12.0, groove_spacing=0.8, groove_depth=0.05)
    g = v.segments[1]
    assert (g.angle_deg, g.groove_spacing, g.groove_depth) == (12.0, 0.8, 0.05) and v.friction == c.friction
    assert v.name == "grooved-27@12deg,groove_depth=0.05,groove_spacing=0.8"
    assert c.vary() is c
    mine = Course((Flat(2.0), GroovedSlope(10.0, 3.0, groove_spacing=0.6, groove_width=0.25)))
    assert mine.vary(slope_deg=40.0).segments[1].groove_width == 0.25  # own grooves stay own


# ------------------------------------------------------------------------------ info["progress"]
def test_progress_is_the_furthest_fraction_of_the_course_reached():
    course = Course((Flat(3.0), Flat(4.0)), name="ten")  # 7 m long, spawn at 1.5 m
    env = ClimbAntEnv(course=course, reset_noise_scale=0.0, terminate_when_unhealthy=False)
    _, info = env.reset(seed=0)
    assert info["progress"] == 0.0
    x0 = env.data.qpos[0]
    seen = []
    for x in (x0 + 1.0, x0 + 2.75, x0 + 0.5):
        env.data.qpos[0] = x
        mujoco.mj_forward(env.model, env.data)
        _, _, terminated, _, info = env.step(np.zeros(8))
        seen.append(info["progress"])
    assert seen[1] == pytest.approx(info["max_distance"] / (course.length - x0))
    assert seen[1] == pytest.approx(2.75 / (7.0 - x0), abs=0.01)
    assert seen[0] < seen[1] == seen[2]  # the furthest point, not the current one
    env.data.qpos[0] = course.length + 0.1
    mujoco.mj_forward(env.model, env.data)
    _, _, terminated, _, info = env.step(np.zeros(8))
    assert terminated and info["success"] and info["progress"] == 1.0


# ------------------------------------------------------------------ ranges: terrain drawn at every reset
RANGES = {"groove_depth": [0.1, 0.3], "groove_width": [0.15, 0.25], "groove_spacing": [0.4, 0.7],
          "friction": [1.0, 1.5]}


def _grooves(env: ClimbAntEnv) -> tuple[float, float, float, float]:
    seg = next(s for s in env.course.segments if s.kind == "grooved-slope")
    return seg.groove_depth, seg.groove_width, seg.groove_spacing, env.course.friction


def test_ranges_draw_a_terrain_at_every_reset_within_them_and_the_same_per_seed():
    def draws(seed):
        env = ClimbAntEnv(course="grooved-18")
        env.reset(seed=seed, options={"slope_deg": 20.0, **RANGES})
        out = [_grooves(env)] + [(env.reset(), _grooves(env))[1] for _ in range(5)]
        # the model is the drawn terrain's: friction reaches MuJoCo, the grooves its geoms
        lo, hi = env._compiled.terrain_geoms
        assert np.allclose(env.model.geom_friction[lo:hi, 0], out[-1][3])
        env.close()
        return out

    a = draws(3)
    assert a == draws(3) and a != draws(4)
    assert len(set(a)) == len(a)  # a new terrain every episode
    for depth, width, spacing, friction in a:
        assert 0.1 <= depth <= 0.3 and 0.15 <= width <= 0.25 and 0.4 <= spacing <= 0.7
        assert 1.0 <= friction <= 1.5


def test_a_range_gives_the_physics_of_its_drawn_level_as_a_point():
    env = ClimbAntEnv(course="grooved-18")
    env.reset(seed=5, options={"slope_deg": 25.0, "groove_depth": [0.1, 0.3], "friction": [1.0, 1.5]})
    depth, _, _, friction = _grooves(env)
    point = ClimbAntEnv(course="grooved-18")
    point.reset(seed=0, options={"slope_deg": 25.0, "groove_depth": depth, "friction": friction})
    assert point.course == env.course
    _assert_same_model(env.model, point.model)


def test_a_point_option_replaces_a_range_and_none_restores_the_course():
    env = ClimbAntEnv(course="grooved-18")
    env.reset(seed=0, options={"groove_depth": [0.1, 0.3]})
    env.reset(options={"groove_depth": 0.25})
    assert [_grooves(env)[0] for _ in range(3) if env.reset()] == [0.25] * 3
    env.reset(options={"groove_depth": None})
    assert _grooves(env)[0] == pytest.approx(0.1)  # the preset's


@pytest.mark.parametrize("options, words", [
    ({"groove_depth": [0.3, 0.1]}, "low > high"),
    ({"friction": [1.0, 1.2, 1.5]}, "neither a number nor a range"),
    ({"friction": [1.0, 11.0]}, "friction"),
    ({"groove_width": [0.15, 0.45], "groove_spacing": [0.4, 0.7]}, "groove_spacing"),  # widest vs narrowest
])
def test_a_bad_range_is_refused_naming_it_and_leaves_the_level(options, words):
    env = ClimbAntEnv(course="grooved-18")
    env.reset(seed=0, options={"slope_deg": 20.0, "groove_depth": 0.2})
    before = env.course
    with pytest.raises(ValueError, match=words):
        env.reset(options=options)
    env.reset()
    assert env.course == before
