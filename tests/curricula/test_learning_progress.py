"""LearningProgressCurriculum (ALP-GMM): levels sampled where the competence changes."""

import copy

import numpy as np
import pytest

from curricula.config import LearningProgressConfig
from curricula.learning_progress import LearningProgressCurriculum
from tests.curricula.records import episode, is_plain

BASE = {"course": "single-slope"}


def make(num_envs=4, seed=0, **kwargs):
    kwargs.setdefault("ranges", {"slope_deg": (0.0, 45.0)})
    kwargs.setdefault("base", BASE)
    return LearningProgressCurriculum(LearningProgressConfig(**kwargs), num_envs, seed=seed)


def run_all(cur, score):
    """One episode of every env at its current level, scored by ``score(level)``."""
    episodes = [episode(i, level, progress=score(level)) for i, level in enumerate(cur.levels())]
    cur.update(episodes, env_step=0)
    return episodes


def in_band(level):
    return 20.0 <= level["slope_deg"] <= 30.0


def test_every_env_gets_a_new_sampled_level_after_each_of_its_episodes():
    cur = make()
    before = cur.levels()
    assert all(level.keys() == {"course", "slope_deg"} and level["course"] == BASE["course"]
               for level in before)
    assert all(0.0 <= level["slope_deg"] <= 45.0 for level in before)
    assert len({level["slope_deg"] for level in before}) == 4
    cur.update([episode(2, before[2], progress=0.5)], env_step=100)
    after = cur.levels()
    assert after[2] != before[2]
    assert [after[i] for i in (0, 1, 3)] == [before[i] for i in (0, 1, 3)]


def test_learning_progress_is_the_change_from_the_nearest_earlier_level():
    cur = make(num_envs=1)
    for slope, progress in ((0.0, 0.2), (45.0, 0.9), (40.0, 0.5), (2.0, 0.2), (40.0, 0.8)):
        cur.update([episode(0, {**BASE, "slope_deg": slope}, progress=progress)], env_step=0)
    history = cur.state_dict()["history"]
    assert [p for (p,) in history["params"]] == pytest.approx([0.0, 1.0, 40 / 45, 2 / 45, 40 / 45])
    assert history["competence"] == [0.2, 0.9, 0.5, 0.2, 0.8]
    # first: nothing earlier; 45 vs 0; 40 vs 45; 2 vs 0; 40 vs the earlier 40 (nearest, distance 0)
    assert history["alp"] == pytest.approx([0.0, 0.7, 0.4, 0.0, 0.3])
    assert cur.metrics()["mean_alp"] == pytest.approx(1.4 / 5)


def test_on_a_tie_the_most_recent_nearest_level_counts():
    cur = make(num_envs=1)
    for progress in (0.1, 0.6, 0.7):  # three episodes at the same slope
        cur.update([episode(0, {**BASE, "slope_deg": 10.0}, progress=progress)], env_step=0)
    assert cur.state_dict()["history"]["alp"] == pytest.approx([0.0, 0.5, 0.1])


def test_the_success_statistic_and_episodes_without_progress():
    cur = make(num_envs=2, statistic="success")
    cur.update([episode(0, {**BASE, "slope_deg": 5.0}, success=True, progress=0.1),
                episode(1, {**BASE, "slope_deg": 6.0}, success=False, progress=0.9)], env_step=0)
    assert cur.state_dict()["history"]["competence"] == [1.0, 0.0]
    cur = make(num_envs=1)  # progress statistic, a non-climb env: success as 1, failure as 0
    cur.update([episode(0, {**BASE, "slope_deg": 5.0}, success=True)], env_step=0)
    assert cur.state_dict()["history"]["competence"] == [1.0]


def test_an_episode_at_a_level_without_the_sampled_option_is_not_recorded_but_resamples():
    cur = make(num_envs=1)
    before = cur.level_for(0)
    cur.update([episode(0, {"course": "flat"}, progress=0.5)], env_step=0)
    assert cur.state_dict()["history"]["alp"] == [] and cur.level_for(0) != before


def test_the_history_keeps_the_last_pairs_only():
    cur = make(num_envs=1, history=10, fit_every=1000)
    for k in range(25):
        cur.update([episode(0, {**BASE, "slope_deg": float(k)}, progress=k / 25)], env_step=0)
    history = cur.state_dict()["history"]
    assert [p for (p,) in history["params"]] == pytest.approx([k / 45 for k in range(15, 25)])
    assert cur.state_dict()["recorded"] == 25


def test_the_mixture_is_fitted_every_fit_every_episodes_with_at_most_max_components():
    cur = make(num_envs=10, fit_every=20, max_components=3)
    rng = np.random.default_rng(0)
    run_all(cur, lambda level: float(rng.random()))
    assert cur.metrics()["fits"] == 0.0 and cur.state_dict()["mixture"] is None
    run_all(cur, lambda level: float(rng.random()))
    metrics = cur.metrics()
    assert metrics["fits"] == 1.0 and 1.0 <= metrics["components"] <= 3.0
    mixture = cur.state_dict()["mixture"]
    assert len(mixture["weights"]) == len(mixture["means"]) == len(mixture["covariances"])
    assert len(mixture["means"][0]) == 2  # [slope, alp]
    for _ in range(3):
        run_all(cur, lambda level: float(rng.random()))
    assert cur.metrics()["fits"] == 2.0  # 50 episodes: fits at 20 and 40


def test_samples_concentrate_where_competence_rises():
    """Competence rises with practice only for slopes in [20, 30] (elsewhere it stays 0), so the ALP is
    there: after a few hundred episodes most levels handed out lie in that band."""
    cur = make(num_envs=10, fit_every=50, history=300, random_fraction=0.1, seed=1)
    practice = [0]

    def score(level):
        if not in_band(level):
            return 0.0
        practice[0] += 1
        return min(1.0, practice[0] / 1000)

    batches = [run_all(cur, score) for _ in range(30)]
    late = [e["level"] for batch in batches[-10:] for e in batch]
    assert np.mean([in_band(level) for level in late]) > 0.6  # uniform sampling would give 0.22
    assert cur.metrics()["fits"] == 6.0 and cur.metrics()["mean_alp"] > 0.0


def test_before_the_first_fit_samples_are_uniform():
    cur = make(num_envs=500, fit_every=10_000)
    slopes = np.array(cur.values())
    assert 0.0 <= slopes.min() and slopes.max() <= 45.0
    assert abs(slopes.mean() - 22.5) < 2.0 and np.mean(slopes < 15.0) == pytest.approx(1 / 3, abs=0.07)


def test_the_same_seed_gives_the_same_levels():
    assert make(seed=3).levels() == make(seed=3).levels()
    assert make(seed=3).levels() != make(seed=4).levels()


def test_all_levels_are_the_corners_and_eval_levels_a_small_grid():
    cur = make()
    assert cur.all_levels() == [{**BASE, "slope_deg": 0.0}, {**BASE, "slope_deg": 45.0}]
    assert [level["slope_deg"] for level in cur.eval_levels()] == [0.0, 11.25, 22.5, 33.75, 45.0]
    two = make(ranges={"slope_deg": (0.0, 40.0), "friction": (0.5, 1.5)}, base={})
    assert two.all_levels() == [{"slope_deg": s, "friction": f} for s in (0.0, 40.0) for f in (0.5, 1.5)]
    assert two.eval_levels() == two.all_levels() + [{"slope_deg": 20.0, "friction": 1.0}]
    assert cur.value_bin == 4.5 and two.value_bin == 4.0  # the per-level statistics bin continuous values


def test_level_for_hands_out_copies():
    cur = make(base={"course": "single-slope", "extra": {"a": 1}})
    level = cur.level_for(0)
    level["slope_deg"] = -1.0
    level["extra"]["a"] = 2
    assert cur.level_for(0)["slope_deg"] >= 0.0 and cur.level_for(0)["extra"] == {"a": 1}


def test_state_round_trip_is_exact_and_draws_the_same_next_samples():
    a = make(num_envs=6, fit_every=12, history=40, max_components=3, seed=5)
    rng = np.random.default_rng(1)

    def score(level):
        return float(rng.random()) if in_band(level) else 0.0

    for _ in range(5):
        run_all(a, score)
    assert a.metrics()["fits"] >= 2
    state = a.state_dict()
    assert is_plain(state)
    b = make(num_envs=6, fit_every=12, history=40, max_components=3, seed=123)  # the saved generator wins
    b.load_state_dict(copy.deepcopy(state))
    assert b.state_dict() == state and b.levels() == a.levels() and b.metrics() == a.metrics()
    for _ in range(6):  # more fits and samples: the copy decides exactly alike
        batch = run_all(a, score)
        b.update(copy.deepcopy(batch), env_step=0)
        assert b.levels() == a.levels()
    assert b.state_dict() == a.state_dict()


def test_a_state_of_other_ranges_or_another_kind_is_refused():
    state = make().state_dict()
    with pytest.raises(ValueError, match="ranges"):
        make(ranges={"slope_deg": (0.0, 30.0)}).load_state_dict(state)
    with pytest.raises(ValueError, match="kind must be 'learning_progress'"):
        make().load_state_dict({"kind": "schedule"})


@pytest.mark.parametrize("kwargs, match", [
    ({"ranges": {}}, "ranges: "),
    ({"ranges": {"slope_deg": (10.0, 10.0)}}, r"ranges.slope_deg: \[10.0, 10.0\] must be finite"),
    ({"ranges": {"slope_deg": (30.0, 10.0)}}, "ranges.slope_deg"),
    ({"ranges": {"slope_deg": (0.0, float("inf"))}}, "ranges.slope_deg"),
    ({"ranges": {"slope_deg": (0.0,)}}, r"ranges.slope_deg: .* must be \[low, high\]"),
    ({"ranges": {"slope_deg": ("a", 1.0)}}, "ranges.slope_deg: .* must be two numbers"),
    ({"ranges": {3: (0.0, 1.0)}}, "ranges: 3 is not an option name"),
    ({"base": {"slope_deg": 3.0}}, r"base: \['slope_deg'\] are also sampled"),
    ({"base": ["course"]}, "base: "),
    ({"statistic": "height"}, "statistic: 'height'"),
    ({"fit_every": 0}, r"fit_every: 0 is outside \[1, inf\)"),
    ({"history": 9}, r"history: 9 is outside \[10, inf\)"),
    ({"random_fraction": 1.1}, r"random_fraction: 1.1 is outside \[0, 1\]"),
    ({"max_components": 0}, r"max_components: 0 is outside \[1, inf\)"),
])
def test_bad_config_is_refused_naming_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        LearningProgressConfig(**kwargs)


def _cluster(rng, centre, n, competence):
    """``n`` episodes of env 0 at levels near ``centre`` (option values), scored by ``competence()``."""
    return [episode(0, {k: v + 0.01 * rng.standard_normal() for k, v in centre.items()},
                    progress=competence()) for _ in range(n)]


def test_episode_levels_are_recorded_in_the_unit_cube():
    cur = make(ranges={"slope_deg": (10.0, 30.0)}, fit_every=100)
    assert cur.value_bin == pytest.approx(2.0)  # (30 - 10) / 10
    cur.update([episode(0, {"slope_deg": s}, progress=0.5) for s in (20.0, 40.0, 0.0, 15.0)], env_step=0)
    assert cur.state_dict()["history"]["params"] == [[0.5], [1.0], [0.0], [0.25]]  # clipped to the cube


def test_metrics_before_any_episode():
    assert make().metrics() == {"mean_alp": 0.0, "components": 0.0, "fits": 0.0}


@pytest.mark.parametrize("max_components", [1, 2])
def test_the_fit_tries_one_to_max_components(max_components):
    # Two far-apart clusters: two components fit them best, unless only one is allowed.
    rng = np.random.default_rng(0)
    cur = make(ranges={"a": (0.0, 1.0), "b": (0.0, 1.0)}, base={}, fit_every=80,
               max_components=max_components)
    cur.update(_cluster(rng, {"a": 0.2, "b": 0.2}, 40, lambda: float(rng.integers(2)))
               + _cluster(rng, {"a": 0.8, "b": 0.8}, 40, lambda: 0.5), env_step=0)
    assert cur.metrics()["components"] == max_components and cur.fits == 1


def test_components_are_picked_by_their_mean_learning_progress():
    # Competence jumps around at low b (large ALP) and is constant at high b (no ALP): with no random
    # samples every level comes from the low-b component.
    rng = np.random.default_rng(1)
    cur = make(num_envs=50, ranges={"a": (0.0, 1.0), "b": (0.0, 1.0)}, base={}, fit_every=80,
               random_fraction=0.0, max_components=2)
    cur.update(_cluster(rng, {"a": 0.9, "b": 0.1}, 40, lambda: float(rng.integers(2)))
               + _cluster(rng, {"a": 0.1, "b": 0.9}, 40, lambda: 0.5), env_step=0)
    cur.update([episode(i, level, progress=0.5) for i, level in enumerate(cur.levels())], env_step=0)
    bs = np.array([level["b"] for level in cur.levels()])
    assert np.mean(bs < 0.5) > 0.9


def test_a_mixture_without_learning_progress_samples_uniformly():
    cur = make(num_envs=40, fit_every=40, random_fraction=0.0)
    cur.update([episode(i, level, progress=0.5) for i, level in enumerate(cur.levels())], env_step=0)
    assert cur.fits == 1 and cur.metrics()["mean_alp"] == 0.0
    slopes = np.array([level["slope_deg"] for level in cur.levels()])
    assert slopes.min() < 10.0 and slopes.max() > 35.0


def test_random_fraction_one_samples_uniformly_after_a_fit():
    def spread(random_fraction):
        cur = make(num_envs=200, fit_every=200, random_fraction=random_fraction, seed=2)
        run_all(cur, lambda level: 1.0 if in_band(level) else 0.0)
        assert cur.fits == 1
        return np.mean([not 15.0 <= level["slope_deg"] <= 35.0 for level in cur.levels()])

    assert spread(1.0) > 0.45  # uniform: 25 / 45 of the range lies outside [15, 35]
    assert spread(0.0) < 0.3


def test_the_same_seed_gives_the_same_fits():
    def played(seed):
        cur = make(num_envs=10, fit_every=10, seed=seed)
        for _ in range(4):
            run_all(cur, lambda level: 1.0 if in_band(level) else 0.0)
        return cur.state_dict()

    assert played(0) == played(0)
    assert played(0)["mixture"] != played(1)["mixture"]
