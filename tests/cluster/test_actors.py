"""RolloutWorker and Learner: as plain classes, then through their Ray shells (one shared ray.init)."""

from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest

os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch  # noqa: E402

torch.set_num_threads(1)

from algos.config import DDPGConfig, ExplorationConfig, NetConfig, PolyRLConfig, TRPOConfig  # noqa: E402
from algos.networks import build_gaussian_policy  # noqa: E402
from algos.normalizer import RunningMeanStd  # noqa: E402
from algos.policy import make_weights  # noqa: E402
from cluster.runtime.actors import RolloutWorker, concat_batches, remote_worker_class  # noqa: E402
from cluster.runtime.factory import LearnerSpec, WorkerSpec, env_spaces  # noqa: E402

SMALL = NetConfig(hidden_sizes=(16,))
TRPO_SMALL = TRPOConfig(policy_net=SMALL, value_net=SMALL, value_epochs=1)


def trpo_spec(num_envs: int = 2, seed: int = 0, env_id: str = "Pendulum-v1") -> WorkerSpec:
    return WorkerSpec(env_id=env_id, num_envs=num_envs, base_seed=seed, algo="trpo", algo_config=TRPO_SMALL)


def random_weights(obs_dim: int, act_dim: int, seed: int) -> dict[str, np.ndarray]:
    """Weights as ``algo.policy_weights()`` would produce them, for a fresh random actor."""
    torch.manual_seed(seed)
    actor = build_gaussian_policy(obs_dim, act_dim, SMALL, TRPO_SMALL.init_log_std)
    norm = RunningMeanStd((obs_dim,))
    return make_weights(actor, norm)


# ----------------------------------------------------------------------------------------------
# plain classes, no Ray
# ----------------------------------------------------------------------------------------------


def test_spec_validation_names_the_field():
    with pytest.raises(ValueError, match="num_envs"):
        WorkerSpec(env_id="Pendulum-v1", num_envs=0)
    with pytest.raises(ValueError, match="algo"):
        WorkerSpec(env_id="Pendulum-v1", algo="sac")
    with pytest.raises(ValueError, match="device"):
        LearnerSpec(algo="trpo", algo_config=TRPO_SMALL, obs_dim=3, act_dim=1, action_low=(-2.0,),
                    action_high=(2.0,), device="tpu")
    with pytest.raises(ValueError, match="act_dim"):
        LearnerSpec(algo="trpo", algo_config=TRPO_SMALL, obs_dim=3, act_dim=2, action_low=(-2.0,),
                    action_high=(2.0,))


def test_worker_sample_shapes_meta_and_levels():
    w = RolloutWorker(trpo_spec(num_envs=2), worker_index=1)
    obs_dim, act_dim, _, _ = env_spaces("Pendulum-v1", {})
    assert w.set_weights(random_weights(obs_dim, act_dim, 0), version=7) == 7
    batch, meta = w.sample(250)  # Pendulum episodes are 200 steps: two episodes finish
    assert batch.obs.shape == (250, 2, 3) and batch.actions.shape == (250, 2, 1)
    assert batch.rewards.shape == (250, 2) and batch.next_obs.shape == (250, 2, 3)
    assert np.all(batch.actions <= 2.0) and np.all(batch.actions >= -2.0)
    assert meta["steps"] == 500 and meta["weights_version"] == 7 and meta["worker_index"] == 1
    assert meta["pid"] == os.getpid() and len(meta["incarnation"]) == 32
    assert len(meta["episodes"]) == 2 and all(e["length"] == 200 for e in meta["episodes"])
    assert all(isinstance(e["return"], float) for e in meta["episodes"])
    with pytest.raises(ValueError, match="one per env"):
        w.set_levels([{}, {}, {}])
    w.set_levels([{}, {}])
    with pytest.raises(ValueError, match="num_steps"):
        w.sample(0)
    w.close()


def test_worker_applies_levels_at_the_next_reset_of_each_env():
    """A curriculum level is a reset-options dict; env k gets levels[k] when its next episode starts."""
    spec = WorkerSpec(env_id="climb/AntSlope-v0", env_kwargs={"course": "slope-9"}, num_envs=2,
                      algo="trpo", algo_config=TRPO_SMALL, max_episode_steps=5)
    w = RolloutWorker(spec, 0)
    w.sample(1)  # first episodes started on the constructor's course

    def slopes(k: int) -> set[float]:
        course = w.collector.envs[k].unwrapped.course
        return {course.segment_slope_deg(i) for i in range(len(course.segments))} - {0.0}

    assert slopes(0) == slopes(1) == {9.0}
    w.set_levels([{"slope_deg": 14.0}, {"slope_deg": 27.0}])
    assert slopes(0) == {9.0}  # running episodes are not interrupted
    w.sample(5)  # the 5-step episodes end and the envs reset with their new options
    assert slopes(0) == {14.0} and slopes(1) == {27.0}
    w.close()


def test_worker_seeding_is_a_function_of_base_seed_and_index():
    """Same (seed, index) -> identical batches; another index -> different envs."""
    obs_dim, act_dim, _, _ = env_spaces("Pendulum-v1", {})
    weights = random_weights(obs_dim, act_dim, 3)
    batches = []
    for index in (0, 0, 1):
        w = RolloutWorker(trpo_spec(num_envs=2, seed=5), worker_index=index)
        w.set_weights(weights, 0)
        batches.append(w.sample(20)[0])
        w.close()
    np.testing.assert_array_equal(batches[0].obs, batches[1].obs)
    np.testing.assert_array_equal(batches[0].actions, batches[1].actions)
    assert not np.allclose(batches[0].obs[0], batches[2].obs[0])
    # worker 0's env 1 and worker 1's env 0 would share seed 5 + 1 only if the stride were wrong
    assert not np.allclose(batches[0].obs[0, 1], batches[2].obs[0, 0])


def test_worker_exploration_state_round_trip():
    spec = WorkerSpec(env_id="Pendulum-v1", num_envs=2, base_seed=0, algo="ddpg",
                      algo_config=DDPGConfig(actor_net=SMALL, critic_net=SMALL),
                      exploration_config=ExplorationConfig(kind="ou"))
    w = RolloutWorker(spec, 0)
    from algos.networks import build_deterministic_actor

    _, _, low, high = env_spaces("Pendulum-v1", {})
    actor = build_deterministic_actor(3, low.astype(np.float32), high.astype(np.float32), SMALL)
    w.set_weights(make_weights(actor, None), 0)
    w.sample(5)
    state = w.get_state()
    assert "exploration" in state
    first = w.sample(5)[0].actions
    w.load_state(state)
    again = w.sample(5)[0].actions  # same noise continuation after restoring (envs moved on, noise did not)
    assert first.shape == again.shape
    assert not np.allclose(first, 0.0)
    w.close()


def test_worker_rng_state_continues_in_a_new_worker():
    """What a resume does: a new worker with the checkpointed state draws on, it does not replay."""
    obs_dim, act_dim, _, _ = env_spaces("Pendulum-v1", {})
    weights = random_weights(obs_dim, act_dim, 4)
    spec = WorkerSpec(env_id="Pendulum-v1", num_envs=2, base_seed=9, algo="trpo", algo_config=TRPO_SMALL,
                      max_episode_steps=10)

    def worker() -> RolloutWorker:
        w = RolloutWorker(spec, worker_index=1)
        w.set_weights(weights, 0)
        return w

    a, b, fresh = worker(), worker(), worker()
    a.sample(30)  # whole episodes: every env starts a new one at its next step, as after a resume
    state = a.get_state()
    assert len(state["rng"]["envs"]) == 2 and state["rng"]["policy"] is not None
    b.load_state(state)
    nxt_a, nxt_b, nxt_fresh = a.sample(10)[0], b.sample(10)[0], fresh.sample(10)[0]
    np.testing.assert_array_equal(nxt_a.obs, nxt_b.obs)
    np.testing.assert_array_equal(nxt_a.actions, nxt_b.actions)
    assert not np.allclose(nxt_b.obs[0], nxt_fresh.obs[0])
    for w in (a, b, fresh):
        w.close()


def test_worker_state_from_another_env_count_or_exploration_is_skipped_not_fatal():
    """A resume after the config changed (envs per worker, exploration kind) keeps the worker's own seeds."""
    def ddpg_worker(num_envs: int, kind: str, warmup: int = 0) -> RolloutWorker:
        spec = WorkerSpec(env_id="Pendulum-v1", num_envs=num_envs, algo="ddpg",
                          algo_config=DDPGConfig(actor_net=SMALL, critic_net=SMALL),
                          exploration_config=ExplorationConfig(kind=kind, warmup_steps=warmup))
        return RolloutWorker(spec, 0)

    src = ddpg_worker(2, "ou", warmup=3)
    src.collector.collect(4)
    state = src.get_state()
    same = ddpg_worker(2, "ou", warmup=3)
    assert same.load_state(state) == {} and same.exploration.calls == 4
    more_envs = ddpg_worker(3, "ou", warmup=3)
    before = more_envs.exploration.state_dict()
    skipped = more_envs.load_state(state)
    assert set(skipped) == {"exploration", "rng"}
    assert "3" in skipped["rng"] and "num_envs" in skipped["exploration"]
    assert more_envs.exploration.calls == before["calls"] == 0  # the partial load was undone
    other_kind = ddpg_worker(2, "gaussian")
    assert set(other_kind.load_state(state)) == {"exploration"}  # the env generators still fit
    assert set(ddpg_worker(2, "ou").load_state({"worker_index": 0})) == {"exploration", "rng"}
    for w in (src, same, more_envs, other_kind):
        w.close()


def _fresh_ddpg_workers(spec: WorkerSpec, index: int):
    """A factory of DDPG rollout workers ``index`` of ``spec`` holding the same actor weights: each call is
    what Ray's restart does (the constructor runs again), then the driver's weight broadcast."""
    from algos.networks import build_deterministic_actor

    obs_dim, _, low, high = env_spaces(spec.env_id, {})
    weights = make_weights(build_deterministic_actor(obs_dim, low.astype(np.float32), high.astype(np.float32),
                                                     SMALL), None)

    def worker() -> RolloutWorker:
        w = RolloutWorker(spec, index)
        w.set_weights(weights, 0)
        return w

    return worker


def test_restarted_worker_skips_the_warmup_it_did_and_does_not_replay_its_streams():
    """What the pool does after Ray re-ran a worker's constructor (``restore_after_restart``)."""
    spec = WorkerSpec(env_id="Pendulum-v1", num_envs=2, base_seed=3, algo="ddpg",
                      algo_config=DDPGConfig(actor_net=SMALL, critic_net=SMALL),
                      exploration_config=ExplorationConfig(kind="gaussian", warmup_steps=20))
    worker = _fresh_ddpg_workers(spec, 1)

    original = worker()
    first = original.sample(30)[0]  # 30 calls: the 20-call warm-up is over
    assert original.exploration.calls == 30
    restarted = worker()  # Ray re-ran the constructor: the warm-up counter and generators start over
    assert restarted.exploration.calls == 0
    assert restarted.restore_after_restart(None, restart=1, steps_since_state=60) == {}
    assert restarted.exploration.calls == 30  # 60 env steps of 2 envs: no second warm-up
    again = restarted.sample(5)[0]
    policy = np.clip(original.collector.policy.act(again.obs.reshape(-1, 3)).reshape(5, 2, 1), -2, 2)
    assert np.abs(again.actions - policy).max() < 1.0  # Gaussian noise around the policy, not uniform warm-up
    assert not np.allclose(again.obs[0], first.obs[0])  # new episodes from fresh streams, not the first ones
    # a second restart gets other streams again; a state from the last checkpoint is applied first
    state = original.get_state()
    other = worker()
    assert other.restore_after_restart(state, restart=2, steps_since_state=0) == {}
    assert other.exploration.calls == 30
    assert not np.allclose(other.sample(5)[0].obs[0], again.obs[0])
    for w in (original, restarted, other):
        w.close()


POLYRL = PolyRLConfig(bond_length=0.2, restart_prob=0.5)


def test_restarted_polyrl_worker_counts_the_episodes_since_its_checkpoint():
    """PolyRL's restart probability decays with episodes started; a restart must not forget them."""
    spec = WorkerSpec(env_id="Swimmer-v5", num_envs=2, base_seed=5, algo="ddpg", max_episode_steps=10,
                      algo_config=DDPGConfig(actor_net=SMALL, critic_net=SMALL),
                      exploration_config=ExplorationConfig(kind="polyrl", warmup_steps=4, polyrl=POLYRL))
    worker = _fresh_ddpg_workers(spec, 0)  # Swimmer: PolyRL needs two action dimensions

    original = worker()
    original.sample(15)  # one episode per env finished: 2 starts each
    state = original.get_state()
    _, meta = original.sample(20)  # two more episodes per env after the checkpoint
    since = [sum(e["env_index"] == i for e in meta["episodes"]) for i in range(2)]
    assert since == [2, 2]
    polyrl = original.exploration.inner
    restarted = worker()
    assert restarted.restore_after_restart(state, restart=1, steps_since_state=40,
                                           episodes_since_state=since) == {}
    assert restarted.exploration.inner._episodes.tolist() == polyrl._episodes.tolist() == [4, 4]
    np.testing.assert_allclose(restarted.exploration.inner.epsilon_n, polyrl.epsilon_n)
    with pytest.raises(ValueError, match="counts must be 2 integers >= 0"):
        restarted.exploration.count_episodes([1, -1])
    for w in (original, restarted):
        w.close()


def test_concat_batches_joins_env_axis():
    obs_dim, act_dim, _, _ = env_spaces("Pendulum-v1", {})
    weights = random_weights(obs_dim, act_dim, 0)
    parts = []
    for i in range(2):
        w = RolloutWorker(trpo_spec(num_envs=1 + i), i)
        w.set_weights(weights, 0)
        parts.append(w.sample(4)[0])
        w.close()
    joined = concat_batches(parts)
    assert joined.obs.shape == (4, 3, 3)
    np.testing.assert_array_equal(joined.obs[:, :1], parts[0].obs)
    np.testing.assert_array_equal(joined.rewards[:, 1:], parts[1].rewards)


# ----------------------------------------------------------------------------------------------
# Ray shells (one ray.init(num_cpus=2) for the module)
# ----------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ray_session():
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def test_remote_workers_one_put_broadcast_and_two_returns(ray_session):
    ray = ray_session
    cls = remote_worker_class(max_restarts=0, num_cpus=1)
    workers = [cls.remote(trpo_spec(num_envs=1), i) for i in range(2)]
    obs_dim, act_dim, _, _ = env_spaces("Pendulum-v1", {})
    ref = ray.put(random_weights(obs_dim, act_dim, 0))  # one object in the store for all workers
    assert ray.get([w.set_weights.remote(ref, 3) for w in workers]) == [3, 3]
    pairs = [w.sample.options(num_returns=2).remote(8) for w in workers]
    metas = ray.get([m for _, m in pairs])
    batches = ray.get([b for b, _ in pairs])
    assert [m["weights_version"] for m in metas] == [3, 3]
    assert metas[0]["pid"] != metas[1]["pid"] != os.getpid()
    assert all(b.obs.shape == (8, 1, 3) for b in batches)
    for w in workers:
        ray.kill(w)


def test_killed_worker_restarts_and_pool_resyncs(ray_session):
    """SIGKILL the worker process mid-sample: RayActorError, restart (new pid), weights and levels resent."""
    ray = ray_session
    from cluster.runtime.pool import WorkerPool

    pool = WorkerPool(trpo_spec(num_envs=1), num_workers=1, max_restarts=2, cpus_per_worker=1)
    obs_dim, act_dim, _, _ = env_spaces("Pendulum-v1", {})
    pool.set_weights(ray.put(random_weights(obs_dim, act_dim, 0)), 5)
    pool.set_levels([{"slope_deg": 5.0}])  # carried by the worker (Pendulum itself ignores unknown options)
    old_pid = pool.slots[0].pid
    _, meta_ref = pool.submit(0, 300_000)  # long enough (~15 s) to be killed in the middle
    time.sleep(1.0)
    os.kill(old_pid, signal.SIGKILL)
    assert pool.fetch_meta(0, meta_ref, expect_version=5) is None  # dropped, worker re-synchronised
    assert pool.restarts == 1 and pool.slots[0].pid != old_pid
    _, meta_ref = pool.submit(0, 10)
    meta = pool.fetch_meta(0, meta_ref, expect_version=5)
    assert meta is not None and meta["weights_version"] == 5 and meta["pid"] == pool.slots[0].pid
    assert ray.get(pool.slots[0].actor.info.remote())["levels"] == [{"slope_deg": 5.0}]  # level re-sent
    pool.shutdown()


def test_worker_that_runs_out_of_restarts_is_a_clear_error(ray_session):
    from cluster.errors import WorkersLostError
    from cluster.runtime.pool import WorkerPool

    pool = WorkerPool(trpo_spec(num_envs=1), num_workers=1, max_restarts=0, cpus_per_worker=1)
    _, meta_ref = pool.submit(0, 300_000)
    time.sleep(0.5)
    os.kill(pool.slots[0].pid, signal.SIGKILL)
    with pytest.raises(WorkersLostError, match="max_restarts"):
        pool.fetch_meta(0, meta_ref)
    pool.shutdown()


def test_pool_slices_levels_per_worker(ray_session):
    from cluster.runtime.pool import WorkerPool

    pool = WorkerPool(trpo_spec(num_envs=2), num_workers=2, max_restarts=0, cpus_per_worker=0.5)
    levels = [{"slope_deg": float(d)} for d in (1, 2, 3, 4)]
    pool.set_levels(levels)
    infos = ray_session.get([s.actor.info.remote() for s in pool.slots])
    assert [info["levels"] for info in infos] == [levels[:2], levels[2:]]
    pool.shutdown()


def test_learner_versions_metrics_and_state_round_trip():
    from cluster.runtime.actors import Learner

    obs_dim, act_dim, low, high = env_spaces("Pendulum-v1", {})
    spec = LearnerSpec(algo="trpo", algo_config=TRPO_SMALL, obs_dim=obs_dim, act_dim=act_dim,
                       action_low=tuple(low), action_high=tuple(high), seed=4)
    learner = Learner(spec)
    version, weights = learner.get_weights()
    assert version == 0 and learner.get_device() == "cpu"
    batches = []
    for i in range(2):
        w = RolloutWorker(trpo_spec(num_envs=1), i)
        w.set_weights(weights, version)
        batches.append(w.sample(64)[0])
        w.close()
    metrics = learner.update(*batches)  # two workers' batches joined along the env axis
    assert learner.get_weights()[0] == 1
    assert metrics["learner/update_time"] > 0 and np.isfinite(metrics["kl"])
    state = learner.state_dict()
    other = Learner(LearnerSpec(**{**spec.__dict__, "seed": 99}))
    other.load_state_dict(state)
    a, b = learner.get_weights(), other.get_weights()
    assert a[0] == b[0] == 1
    for key in a[1]:
        np.testing.assert_array_equal(a[1][key], b[1][key])


def test_learner_deferred_value_fit_reaches_the_driver_even_through_a_checkpoint():
    """update(defer=True) leaves value_loss to finish_update(); a state_dict() in between finishes
    the fit (the checkpoint holds the fitted value net) and keeps its metrics for the next finish_update()."""
    from cluster.runtime.actors import Learner

    obs_dim, act_dim, low, high = env_spaces("Pendulum-v1", {})
    spec = LearnerSpec(algo="trpo", algo_config=TRPO_SMALL, obs_dim=obs_dim, act_dim=act_dim,
                       action_low=tuple(low), action_high=tuple(high), seed=4)
    learner = Learner(spec)
    worker = RolloutWorker(trpo_spec(num_envs=2), 0)
    version, weights = learner.get_weights()
    worker.set_weights(weights, version)
    batch = worker.sample(32)[0]
    worker.close()
    assert learner.finish_update() == {}  # nothing pending yet
    metrics = learner.update(batch, defer=True)
    assert "value_loss" not in metrics and np.isfinite(metrics["kl"])
    vf_before = {k: v.clone() for k, v in learner.algo.vf.state_dict().items()}
    state = learner.state_dict()  # finishes the pending fit
    assert any(not torch.equal(vf_before[k], v) for k, v in state["algo"]["vf"].items())
    done = learner.finish_update()
    assert np.isfinite(done["value_loss"]) and done["learner/update_time"] > 0
    assert learner.finish_update() == {}


def test_ddpg_learner_checkpoint_replay_is_optional():
    from cluster.runtime.actors import Learner

    spec = LearnerSpec(algo="ddpg", algo_config=DDPGConfig(actor_net=SMALL, critic_net=SMALL, buffer_size=500,
                                                           learning_starts=10, batch_size=8),
                       obs_dim=3, act_dim=1, action_low=(-2.0,), action_high=(2.0,))
    learner = Learner(spec)
    w = RolloutWorker(WorkerSpec(env_id="Pendulum-v1", num_envs=2, algo="ddpg", algo_config=spec.algo_config,
                                 exploration_config=ExplorationConfig(kind="gaussian")), 0)
    w.set_weights(learner.get_weights()[1], 0)
    metrics = learner.update(w.sample(20)[0])
    w.close()
    assert metrics["grad_steps"] > 0
    assert "obs" not in learner.state_dict(include_replay=False)["algo"]["replay"]
    assert learner.state_dict(include_replay=True)["algo"]["replay"]["obs"].shape == (40, 3)
    # the state holds CPU copies (a driver without a GPU can unpickle it; later updates do not change it)
    state = learner.state_dict()["algo"]
    tensors = [t for part in ("actor", "critic", "actor_target") for t in state[part].values()]
    assert tensors and all(t.device.type == "cpu" for t in tensors)
    live = dict(learner.algo.actor.named_parameters())
    assert all(t.data_ptr() != live[k].data_ptr() for k, t in state["actor"].items() if k in live)
