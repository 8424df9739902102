"""Course geometry (analytic heights vs ray casting into the compiled model) and validation."""

import math

import mujoco
import numpy as np
import pytest

from climb.courses import (
    PRESETS,
    SLAB_THICKNESS,
    VARIANT_RANGES,
    Course,
    Flat,
    GroovedSlope,
    Potholes,
    Slope,
    Steps,
    course_variant,
    get_course,
    segment_from_dict,
)
from climb.terrain import compile_course, ray_height


def _away_from_breaks(course: Course, xs: np.ndarray, tol: float = 1e-4) -> np.ndarray:
    """Drop x's within tol of a profile breakpoint (vertical walls have two heights there)."""
    d = np.min(np.abs(xs[:, None] - course.profile.xp[None, :]), axis=1)
    return xs[d > tol]


@pytest.mark.parametrize("name", list(PRESETS))
def test_profile_matches_ray_cast_into_compiled_model(name):
    course = PRESETS[name]
    cc = compile_course(course)
    data = mujoco.MjData(cc.model)
    mujoco.mj_forward(cc.model, data)
    rng = np.random.default_rng(0)
    xs = _away_from_breaks(course, rng.uniform(-1.9, course.length + 2.9, size=150))
    half_w = 0.5 * course.width
    for y in (0.0, 0.9 * half_w, -0.9 * half_w):
        ray = np.array([ray_height(cc.model, data, x, y) for x in xs])
        np.testing.assert_allclose(ray, course.height(xs), atol=1e-9)
    # Beyond the width there is no terrain at all.
    assert math.isnan(ray_height(cc.model, data, 1.0, half_w + 0.05))


def test_known_heights_from_segment_parameters():
    a = math.radians(18.0)
    c = Course((Flat(3.0), Slope(18.0, 8.0), Flat(2.0)))
    assert c.height(1.0) == pytest.approx(0.0)
    assert c.height(3.0 + 2.0) == pytest.approx(2.0 * math.tan(a))
    assert c.length == pytest.approx(3.0 + 8.0 * math.cos(a) + 2.0)
    assert c.end_height == pytest.approx(8.0 * math.sin(a))
    assert c.height(c.length - 0.5) == pytest.approx(8.0 * math.sin(a))

    s = Course((Flat(1.0), Steps(0.1, 0.5, 4), Flat(1.0)))
    for i in range(4):
        assert s.height(1.0 + 0.5 * i + 0.25) == pytest.approx(0.1 * (i + 1))
    assert s.height(3.5) == pytest.approx(0.4)

    # Groove on a 9 degree slope: the floor lies groove_depth below the surface (perpendicular), i.e.
    # depth/cos(a) below it vertically, at the groove centre.
    g = GroovedSlope(9.0, 4.0, groove_spacing=1.0, groove_depth=0.1, groove_width=0.4)
    cg = Course((Flat(2.0), g, Flat(1.0)))
    b = math.radians(9.0)
    xc = 2.0 + 1.0 * math.cos(b)
    assert cg.height(xc) == pytest.approx(1.0 * math.sin(b) - 0.1 / math.cos(b))
    x_land = 2.0 + 1.5 * math.cos(b)  # half-way between grooves: on the surface
    assert cg.height(x_land) == pytest.approx(1.5 * math.sin(b))

    p = Course((Flat(1.0), Potholes(6.0, count=2, hole_length=0.5, depth=0.3), Flat(1.0)))
    assert p.height(1.0 + 2.0) == pytest.approx(-0.3)  # centre of the first hole
    assert p.height(1.0 + 4.0) == pytest.approx(-0.3)
    assert p.height(1.0 + 3.0) == pytest.approx(0.0)


def test_presets_cover_the_thesis_courses_and_multi_slope_angles():
    expected = {"flat", "steps-small", "steps-large", "slope-9", "slope-18", "slope-27", "slope-36",
                "slope-45", "grooved-18", "grooved-27", "grooved-36", "grooved-45", "multi-slope",
                "multi-slope-potholes"}
    assert set(PRESETS) == expected
    ms = PRESETS["multi-slope"]
    slopes = [s.angle_deg for s in ms.segments if s.kind == "grooved-slope"]
    assert slopes == [9.0, 18.0, 27.0, 36.0, 45.0]
    flats_between = [s.length for s in ms.segments[2:-1:2]]
    assert flats_between == [6.0] * 4
    assert PRESETS["steps-large"].segments[1].height == 2 * PRESETS["steps-small"].segments[1].height
    assert all(c.friction == 1.5 for c in PRESETS.values())
    assert sum(s.kind == "potholes" for s in PRESETS["multi-slope-potholes"].segments) == 9
    # Footholds for the steepest slopes (see the feasibility notes): deeper grooves from 36 degrees.
    assert PRESETS["grooved-27"].segments[1].groove_depth == 0.1
    assert PRESETS["grooved-36"].segments[1].groove_depth == 0.3
    assert PRESETS["grooved-45"].segments[1].groove_width == 0.2  # as wide as the notches: no leg trap
    for seg in PRESETS["multi-slope-potholes"].segments:
        if seg.kind == "potholes" and seg.groove_spacing > 0:
            assert seg.depth > seg.groove_depth


def test_with_slope_changes_slopes_only_and_segment_lookup():
    c = PRESETS["multi-slope"].with_slope(12.0)
    assert [s.angle_deg for s in c.segments if s.kind == "grooved-slope"] == [12.0] * 5
    assert [s.kind for s in c.segments] == [s.kind for s in PRESETS["multi-slope"].segments]
    assert c.segment_index(-1.0) == 0 and c.segment_index(1.0) == 0
    assert c.segment_index(3.5) == 1 and c.segment_slope_deg(1) == 12.0
    assert c.segment_index(c.length + 1.0) == len(c.segments) - 1
    steps = PRESETS["steps-small"]
    assert steps.with_slope(30.0).segments == steps.segments


def test_with_slope_gives_preset_grooves_the_presets_footholds():
    """A curriculum raising slope_deg on grooved-18 reaches grooved-45's footholds; own grooves stay."""
    for lo, hi in (("grooved-18", "grooved-45"), ("grooved-45", "grooved-18"), ("grooved-27", "grooved-36")):
        angle = PRESETS[hi].segments[1].angle_deg
        assert PRESETS[lo].with_slope(angle).segments == PRESETS[hi].segments
    steep = PRESETS["multi-slope-potholes"].with_slope(40.0)
    holes = [s for s in steep.segments if s.kind == "potholes" and s.angle_deg != 0.0]
    assert len(holes) == 5 and all(h.groove_depth == 0.3 and h.depth == pytest.approx(0.4) for h in holes)
    shallow = PRESETS["multi-slope-potholes"].with_slope(10.0)
    assert all(h.groove_depth == 0.1 and h.depth == pytest.approx(0.2)
               for h in shallow.segments if h.kind == "potholes" and h.angle_deg != 0.0)
    mine = GroovedSlope(20.0, 4.0, groove_spacing=0.6, groove_depth=0.15, groove_width=0.25)
    own = Course((Flat(2.0), mine))
    (g,) = [s for s in own.with_slope(45.0).segments if s.kind == "grooved-slope"]
    assert (g.angle_deg, g.groove_spacing, g.groove_depth, g.groove_width) == (45.0, 0.6, 0.15, 0.25)


def test_compiled_models_are_cached_per_course():
    a = compile_course(Course((Flat(2.0), Slope(10.0, 2.0))))
    b = compile_course(Course((Flat(2.0), Slope(10.0, 2.0))))
    assert a is b
    assert compile_course(Course((Flat(2.0), Slope(11.0, 2.0)))) is not a
    assert a.model.geom_friction[a.terrain_geoms[0], 0] == pytest.approx(1.5)


def test_friction_is_configurable_and_used_by_contacts():
    cc = compile_course(Course((Flat(5.0),), friction=0.4))
    lo, hi = cc.terrain_geoms
    np.testing.assert_allclose(cc.model.geom_friction[lo:hi, 0], 0.4)
    # The terrain's priority makes its (lower) friction win over the Ant's 1.0.
    assert (cc.model.geom_priority[lo:hi] > cc.model.geom_priority[cc.torso_geom]).all()


@pytest.mark.parametrize("make, field, value", [
    (lambda: get_course("no-such-course"), "course", "no-such-course"),
    (lambda: segment_from_dict({"type": "ramp", "angle_deg": 3}), "type", "ramp"),
    (lambda: Slope(90.0, 1.0), "Slope.angle_deg", "90"),
    (lambda: Slope(-90.0, 1.0), "Slope.angle_deg", "-90"),
    (lambda: GroovedSlope(120.0, 1.0), "GroovedSlope.angle_deg", "120"),
    (lambda: Slope(10.0, 0.0), "Slope.length", "0"),
    (lambda: Flat(-1.0), "Flat.length", "-1"),
    (lambda: GroovedSlope(10.0, 5.0, groove_spacing=0.0), "GroovedSlope.groove_spacing", "0"),
    (lambda: GroovedSlope(10.0, 5.0, groove_depth=SLAB_THICKNESS), "GroovedSlope.groove_depth", "0.5"),
    (lambda: Steps(0.1, 0.5, 0), "Steps.count", "0"),
    (lambda: Potholes(6.0, count=0), "Potholes.count", "0"),
    (lambda: Potholes(6.0, count=2, hole_length=3.0), "Potholes.hole_length", "3"),
    (lambda: Course(()), "Course.segments", "()"),
    (lambda: Course((Flat(1.0),), width=0.0), "Course.width", "0"),
    (lambda: Course((Flat(1.0),), friction=-1.0), "Course.friction", "-1"),
    (lambda: Course((Flat(1.0),), spawn_x=5.0), "Course.spawn_x", "5"),
    (lambda: Course(("flat",)), "Course.segments[0]", "flat"),
    (lambda: PRESETS["slope-9"].with_slope(95.0), "slope_deg", "95"),
])
def test_bad_input_raises_value_error_naming_field_value_and_range(make, field, value):
    with pytest.raises(ValueError) as e:
        make()
    msg = str(e.value)
    assert field in msg and value in msg
    assert "allowed" in msg or " is outside [" in msg or " is outside (" in msg, msg


def test_course_from_dict_for_configs():
    c = get_course({"segments": [{"type": "flat", "length": 2.0}, {"type": "slope", "angle_deg": 5.0}],
                    "friction": 1.0, "name": "mine"})
    assert isinstance(c.segments[1], Slope) and c.friction == 1.0 and c.name == "mine"
    with pytest.raises(ValueError, match="colour"):
        get_course({"segments": [{"type": "flat"}], "colour": "red"})


def test_surface_height_fills_grooves_and_potholes():
    c = PRESETS["grooved-45"]
    x0, _ = c.segment_bounds(1)
    g = c.segments[1]
    a = math.radians(45.0)
    s_mid = g.cuts()[3][0] + 0.5 * g.groove_width  # centre of the 4th groove, along the surface
    x = x0 + s_mid * math.cos(a)
    assert c.surface_height(x) == pytest.approx(s_mid * math.sin(a))
    # At 45 degrees the vertical line through the groove centre meets the groove's downhill wall
    # (perpendicular to the slope) (width/2)/sin(a) below the surface, before the floor.
    assert c.height(x) == pytest.approx(s_mid * math.sin(a) - 0.5 * g.groove_width / math.sin(a))
    xs = np.linspace(-1.9, c.length + 2.9, 2000)
    assert np.all(c.surface_height(xs) >= c.height(xs) - 1e-9)
    for name in ("flat", "steps-large", "slope-27"):  # nothing cut: surface is the terrain
        p = PRESETS[name]
        xs = np.linspace(-1.9, p.length + 2.9, 500)
        np.testing.assert_allclose(p.surface_height(xs), p.height(xs))
    ph = PRESETS["multi-slope-potholes"]
    x_hole = ph.segment_bounds(2)[0] + 3.0  # middle of the first flat's pothole
    assert ph.surface_height(x_hole) == pytest.approx(ph.height(x_hole) + 0.3)


# ------------------------------------------------------------------ the variant family
def test_a_variant_is_the_same_course_for_the_same_angle_and_seed_and_names_itself():
    a = get_course("variant-30-1001")
    assert a == course_variant(30.0, 1001) and a.name == "variant-30-1001"
    assert a != course_variant(30.0, 1002) and a != course_variant(33.0, 1001)
    slopes = [s for s in a.segments if s.kind == "grooved-slope"]
    assert max(s.angle_deg for s in slopes) == 30.0 and a.spawn_x == 2.0
    assert a.segments[0] == Flat(3.0) and a.segments[-1] == Flat(2.0)
    lo, hi = VARIANT_RANGES["friction"]
    assert lo <= a.friction <= hi


def test_the_variant_family_spans_its_ranges():
    courses = [course_variant(angle, seed) for angle in (0.0, 20.0, 36.0) for seed in range(40)]
    counts = set()
    for c in courses:
        slopes = [s for s in c.segments if s.kind == "grooved-slope"]
        counts.add(len(slopes))
        angle = float(c.name.split("-")[1])
        assert max(s.angle_deg for s in slopes) == angle
        assert all(angle - 20.0 - 1e-9 <= s.angle_deg for s in slopes)
        if len(slopes) > 1 and angle > 0:
            assert len({s.angle_deg for s in slopes}) == len(slopes)  # slopes of different angles
        assert 6.0 - 0.1 <= sum(s.length for s in slopes) <= 16.0 + 0.1
        for key in ("groove_depth", "groove_width", "groove_spacing"):
            lo, hi = VARIANT_RANGES[key]
            values = {getattr(s, key) for s in slopes}
            assert len(values) == 1 and lo <= values.pop() <= hi  # one groove size per course
    assert counts == {1, 2, 3}


@pytest.mark.parametrize("name", ["variant-30", "variant-x-1", "variant-30--1", "variant-70-1"])
def test_a_bad_variant_name_is_refused_naming_the_form(name):
    with pytest.raises(ValueError, match="variant-<angle in"):
        get_course(name)
