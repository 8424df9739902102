"""The plain collector on real Gymnasium envs (MuJoCo InvertedPendulum, classic Pendulum) plus two
tiny purpose-built envs that exercise reset options and non-finite physics."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from algos.collector import Collector, ResetOptionsRejected
from algos.config import NetConfig
from algos.networks import build_deterministic_actor, build_gaussian_policy
from algos.normalizer import RunningMeanStd
from algos.policy import DeterministicActorPolicy, GaussianActorPolicy, make_weights

torch.set_num_threads(1)


def _gauss_policy(obs_dim: int, act_dim: int, low, high, norm: bool = True) -> GaussianActorPolicy:
    pi = build_gaussian_policy(obs_dim, act_dim, NetConfig((16,)))
    return GaussianActorPolicy(pi, RunningMeanStd((obs_dim,)) if norm else None, low, high, seed=0)


def _pendulum(max_steps: int = 7):
    return lambda: gym.make("Pendulum-v1", max_episode_steps=max_steps)


class OptionsEnv(gym.Env):
    """Counts steps; observation = [reset option "mark", step index]; episode of 3 steps. Any other reset
    option is refused (ValueError)."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def __init__(self):
        self.mark, self.t, self.seeds = 0.0, 0, []

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.seeds.append(seed)
        unknown = sorted(set(options or {}) - {"mark"})
        if unknown:
            raise ValueError(f"unknown reset options {unknown}")
        mark = (options or {}).get("mark")  # None (or absent): the env's own mark
        self.mark = -1.0 if mark is None else float(mark)
        self.t = 0
        return np.array([self.mark, 0.0], np.float32), {}

    def step(self, action):
        self.t += 1
        obs = np.array([self.mark, self.t], np.float32)
        info = {"max_height": 10.0 * self.t, "reward_up": 0.5, "note": "text is not a metric"}
        return obs, 1.0, False, self.t >= 3, info


class BlowUpEnv(OptionsEnv):
    """Returns a NaN observation at step 2 (non-finite physics)."""

    def step(self, action):
        obs, r, term, trunc, info = super().step(action)
        if self.t == 2:
            obs = np.array([np.nan, np.nan], np.float32)
        return obs, r, term, trunc, info


def test_batch_layout_and_true_next_obs_at_truncation():
    env = gym.make("Pendulum-v1")
    pol = _gauss_policy(3, 1, env.action_space.low, env.action_space.high)
    col = Collector([_pendulum(7), _pendulum(7)], pol, seed=11)
    batch, eps = col.collect(10)
    assert (
        batch.obs.shape == (10, 2, 3) and batch.actions.shape == (10, 2, 1) and batch.rewards.shape == (10, 2)
    )
    assert batch.raw_actions is not None
    assert np.all(np.abs(batch.actions) <= 2.0)  # executed actions are clipped into the box
    assert np.allclose(batch.actions, np.clip(batch.raw_actions, -2.0, 2.0))
    # TimeLimit(7): truncation at t = 6, never termination.
    assert batch.truncated[6].all() and batch.truncated.sum() == 2 and not batch.terminated.any()
    # Within an episode next_obs[t] == obs[t+1]; across the reset they differ (next_obs is the true one).
    assert np.allclose(batch.next_obs[:6], batch.obs[1:7])
    assert not np.allclose(batch.next_obs[6], batch.obs[7])
    # The true final observation is the one the env returned before the reset.
    assert len(eps) == 2 and {e["env_index"] for e in eps} == {0, 1}
    for e in eps:
        assert e["length"] == 7 and e["truncated"] and not e["terminated"] and not e["unstable"]
        i = e["env_index"]
        assert e["return"] == pytest.approx(float(batch.rewards[:7, i].sum()), rel=1e-5)
    assert col.total_steps == 20 and col.episodes == 2


def test_episode_state_persists_between_calls_and_termination_on_mujoco():
    env = gym.make("InvertedPendulum-v5")
    pol = _gauss_policy(4, 1, env.action_space.low, env.action_space.high)
    col = Collector([lambda: gym.make("InvertedPendulum-v5")], pol, seed=0)
    b1, _ = col.collect(3)
    b2, eps = col.collect(200)
    assert np.allclose(b2.obs[0, 0], b1.next_obs[-1, 0])  # the episode continued across calls
    assert b2.terminated.any() and len(eps) >= 1  # random Gaussian policy drops the pole
    t = int(np.argmax(b2.terminated[:, 0]))
    assert eps[0]["terminated"] and not np.allclose(b2.next_obs[t, 0], b2.obs[t + 1, 0])


def test_same_seed_same_batch_different_seed_different_batch():
    env = gym.make("Pendulum-v1")
    low, high = env.action_space.low, env.action_space.high
    pi = build_gaussian_policy(3, 1, NetConfig((16,)))

    def run(seed):
        col = Collector(
            [_pendulum(50)] * 2, GaussianActorPolicy(pi, RunningMeanStd((3,)), low, high), seed=seed
        )
        return col.collect(20)[0]

    a, b, c = run(5), run(5), run(6)
    assert np.array_equal(a.obs, b.obs) and np.array_equal(a.actions, b.actions)
    assert not np.array_equal(a.obs, c.obs)
    assert not np.array_equal(a.obs[:, 0], a.obs[:, 1])  # env i is seeded with seed + i


def test_policy_noise_is_not_env_zeros_stream():
    # Gymnasium seeds env 0 exactly like np.random.default_rng(seed); the policy noise must not reuse it.
    env = gym.make("Pendulum-v1")
    pol = _gauss_policy(3, 1, env.action_space.low, env.action_space.high)
    Collector([_pendulum(7)], pol, seed=123)
    env0_rng, _ = gym.utils.seeding.np_random(123)  # what env 0's reset(seed=123) installs
    assert not np.allclose(pol.rng.standard_normal(4), env0_rng.standard_normal(4))


def test_rng_state_continues_streams_in_a_new_collector():
    env = gym.make("Pendulum-v1")
    low, high = env.action_space.low, env.action_space.high
    pi = build_gaussian_policy(3, 1, NetConfig((16,)))

    def make():
        return Collector([_pendulum(10)] * 2, GaussianActorPolicy(pi, None, low, high), seed=3)

    a = make()
    a.collect(30)  # three whole episodes per env: every env resets at its next step
    state = a.rng_state()
    assert len(state["envs"]) == 2 and all(s is not None for s in state["envs"]) and state["policy"]
    b = make()
    b.load_rng_state(state)
    fresh = make()
    ca, cb, cf = a.collect(20)[0], b.collect(20)[0], fresh.collect(20)[0]
    # the restored collector draws what the original would have drawn next ...
    assert np.array_equal(ca.obs, cb.obs) and np.array_equal(ca.actions, cb.actions)
    # ... not the first episodes again
    assert not np.array_equal(cb.obs[0], cf.obs[0]) and not np.array_equal(cb.actions, cf.actions)
    # an env that never reset has no state yet and keeps its first-reset seed
    assert make().rng_state()["envs"] == [None, None]
    with pytest.raises(ValueError, match="env states for 1 envs, this collector has 2"):
        b.load_rng_state({"envs": [state["envs"][0]], "policy": None})
    with pytest.raises(ValueError, match="not a numpy bit-generator state"):
        b.load_rng_state({"envs": [{"bit_generator": "os"}, None], "policy": None})


def test_reset_options_seeds_info_metrics_and_reward_sums():
    env = OptionsEnv()
    pol = DeterministicActorPolicy(
        build_deterministic_actor(2, env.action_space.low, env.action_space.high, NetConfig((8,)))
    )
    col = Collector([OptionsEnv, OptionsEnv], pol, seed=40)
    col.set_reset_options({"mark": 1.0})
    batch, eps = col.collect(4)  # episode of 3 steps, then a new one starts at t = 3
    assert np.all(batch.obs[:3, :, 0] == 1.0)
    col.set_reset_options([{"mark": 2.0}, {"mark": 3.0}])  # running episodes are not cut
    batch, eps2 = col.collect(5)
    assert np.all(batch.obs[:2, :, 0] == 1.0)
    assert np.all(batch.obs[2:, 0, 0] == 2.0) and np.all(batch.obs[2:, 1, 0] == 3.0)
    # each episode reports the options it started with, not the ones set while it ran
    assert [ep["reset_options"]["mark"] for ep in eps2] == [1.0, 1.0, 2.0, 3.0]
    assert col.envs[0].seeds[:2] == [40, None] and col.envs[1].seeds[0] == 41  # seeds at first reset only
    e = eps[0]
    assert e["max_height"] == 30.0 and e["reward_up_sum"] == pytest.approx(1.5)
    assert "note" not in e and e["success"] is False and e["length"] == 3
    with pytest.raises(ValueError, match="entries"):
        col.set_reset_options([{}])
    col.set_reset_options(None)
    batch, _ = col.collect(6)
    assert np.any(batch.obs[:, 0, 0] == -1.0)  # cleared options reach the env


def test_refused_reset_options_name_the_env_and_the_options():
    env = OptionsEnv()
    pol = DeterministicActorPolicy(
        build_deterministic_actor(2, env.action_space.low, env.action_space.high, NetConfig((8,)))
    )
    col = Collector([OptionsEnv, OptionsEnv], pol, seed=0)
    col.set_reset_options([{"mark": 1.0}, {"colour": "red"}])
    with pytest.raises(ResetOptionsRejected) as info:
        col.collect(1)
    err = info.value
    assert isinstance(err, ValueError) and (err.env_index, err.options) == (1, {"colour": "red"})
    assert err.cause == "unknown reset options ['colour']"
    assert str(err) == "env 1 rejected the reset options {'colour': 'red'}: unknown reset options ['colour']"
    col.set_reset_options(None)  # env 1 is still to be reset: now with no options at all
    _, eps = col.collect(3)
    assert [ep["reset_options"] for ep in eps] == [{"mark": 1.0}, {}]


def test_nonfinite_physics_is_reset_counted_and_never_stored():
    env = BlowUpEnv()
    pol = DeterministicActorPolicy(
        build_deterministic_actor(2, env.action_space.low, env.action_space.high, NetConfig((8,)))
    )
    col = Collector([BlowUpEnv], pol, seed=0)
    batch, eps = col.collect(5)
    assert np.all(np.isfinite(batch.obs)) and np.all(np.isfinite(batch.next_obs))
    assert batch.terminated[1, 0] and batch.rewards[1, 0] == 0.0
    assert np.array_equal(batch.next_obs[1, 0], batch.obs[1, 0])
    assert col.unstable_resets >= 1 and eps[0]["unstable"] and eps[0]["terminated"]
    assert batch.obs[2, 0, 1] == 0.0  # reset happened


class _CountingExploration:
    """Minimal real exploration object (the interface of algos.exploration) for the collector's calls."""

    def __init__(self, num_envs):
        self.num_envs = num_envs
        self.resets = []
        self._exploring = np.zeros(num_envs, bool)

    def reset(self, i):
        self.resets.append(i)

    def action(self, policy_action, obs):
        self._exploring = np.array([True] + [False] * (self.num_envs - 1))
        out = policy_action.copy()
        out[0] = 5.0  # outside the box: the collector clips into it
        return out

    @property
    def exploring(self):
        return self._exploring


def test_exploration_hooks_and_weights_roundtrip():
    env = OptionsEnv()
    actor = build_deterministic_actor(2, env.action_space.low, env.action_space.high, NetConfig((8,)))
    pol = DeterministicActorPolicy(actor, RunningMeanStd((2,)))
    ex = _CountingExploration(2)
    col = Collector([OptionsEnv, OptionsEnv], pol, exploration=ex, seed=0)
    batch, eps = col.collect(4)
    assert ex.resets == [0, 1, 0, 1]  # first reset and after each 3-step episode
    assert batch.exploratory[:, 0].all() and not batch.exploratory[:, 1].any()
    assert np.all(batch.actions[:, 0] == 1.0)
    assert eps[0]["exploratory_fraction"] == 1.0
    calm, _ = col.collect(2, deterministic=True)  # deterministic: the policy's own actions, no exploration
    assert not calm.exploratory.any() and np.all(np.abs(calm.actions[:, 0]) < 1.0)
    # Weights from a different actor change the actions.
    other = build_deterministic_actor(2, env.action_space.low, env.action_space.high, NetConfig((8,)))
    with torch.no_grad():
        other.net.out.bias.fill_(0.7)
    norm = RunningMeanStd((2,))
    norm.update(np.random.default_rng(0).normal(size=(100, 2)))
    col.set_weights(make_weights(other, norm))
    obs = np.zeros((1, 2), np.float32)
    assert not np.allclose(pol.act(obs), actor(torch.zeros(1, 2)).detach().numpy())
    assert np.allclose(pol.obs_norm.mean, norm.mean)


def test_collector_rejects_bad_input():
    env = OptionsEnv()
    pol = DeterministicActorPolicy(
        build_deterministic_actor(2, env.action_space.low, env.action_space.high, NetConfig((8,)))
    )
    with pytest.raises(ValueError, match="env_fns"):
        Collector([], pol)
    col = Collector([OptionsEnv], pol)
    with pytest.raises(ValueError, match="num_steps"):
        col.collect(0)
    with pytest.raises(ValueError, match="num_envs"):
        Collector([OptionsEnv], pol, exploration=_CountingExploration(2))


class RaisingEnv(OptionsEnv):
    """Raises FloatingPointError at step 2 (e.g. a simulator that raises on a non-finite state)."""

    def step(self, action):
        if self.t == 1:
            self.t += 1
            raise FloatingPointError("non-finite qacc")
        return super().step(action)


def test_listed_step_exceptions_count_as_unstable_others_propagate():
    env = RaisingEnv()
    pol = DeterministicActorPolicy(
        build_deterministic_actor(2, env.action_space.low, env.action_space.high, NetConfig((8,)))
    )
    col = Collector([RaisingEnv], pol, seed=0, unstable_exceptions=(FloatingPointError,))
    batch, eps = col.collect(4)
    assert col.unstable_resets == 2 and eps[0]["unstable"] and batch.terminated[1, 0]  # steps 1 and 3
    assert np.array_equal(batch.next_obs[1, 0], batch.obs[1, 0]) and batch.rewards[1, 0] == 0.0
    with pytest.raises(FloatingPointError):
        Collector([RaisingEnv], pol, seed=0).collect(4)


def test_reset_options_replace_the_previous_ones_whole_on_the_climb_env():
    """Options that set different keys (a groove depth among plain slopes): an env that ran the deep grooves
    and is then sent a plain slope gets that slope's own grooves, not the earlier depth kept (the climb
    env keeps every reset option until told otherwise); and a course switch is undone the same way."""
    import climb  # noqa: F401 (registers the envs)

    def make():
        return gym.make("climb/AntGroovedSlope-v0", course="grooved-18", max_episode_steps=2)

    env = make()
    pol = _gauss_policy(env.observation_space.shape[0], env.action_space.shape[0], env.action_space.low,
                        env.action_space.high)
    col = Collector([make], pol, seed=0)
    u = col.envs[0].unwrapped

    def grooves():
        return [(s.angle_deg, s.groove_depth) for s in u.course.segments if s.kind == "grooved-slope"]

    col.set_reset_options([{"slope_deg": 33.0, "groove_depth": 0.2}])
    _, eps = col.collect(2)
    assert grooves() == [(33.0, 0.2)] and eps[0]["reset_options"] == {"slope_deg": 33.0, "groove_depth": 0.2}
    col.set_reset_options([{"slope_deg": 30.0}])
    _, eps = col.collect(2)
    assert grooves() == [(30.0, 0.1)] and eps[0]["reset_options"] == {"slope_deg": 30.0}  # the preset depth
    col.set_reset_options([{"course": "steps-small"}])
    col.collect(2)
    assert u.course.name == "steps-small"
    col.set_reset_options([{"slope_deg": 9.0}])
    col.collect(2)
    assert u.course.name.startswith("grooved-18") and grooves() == [(9.0, 0.1)]
