"""The plain single-process collector: K Gymnasium envs + a policy copy + optional exploration.

The Ray rollout worker is a thin shell around exactly this class. It deliberately avoids
Gymnasium's vector envs so that there is no auto-reset ambiguity: each env is stepped in a plain
loop, the true ``next_obs`` is recorded before any reset, and a finished env is reset (with its
pending reset options, see :meth:`Collector.set_reset_options`) at the start of the next step.

One step for all envs::

    obs (N, D) --policy.sample--> executed (N, A), raw (N, A)
               --exploration.action(executed, obs)--> executed (N, A)   [if exploration]
    env_i.step(executed_i) for i in 0..N-1  -> next_obs, reward, terminated, truncated, info

Unstable physics: an env that reports ``info["unstable"]`` (the climb envs terminate such
episodes) or that returns a non-finite observation or reward counts one ``unstable_resets`` and
is reset. A non-finite transition is stored with ``next_obs = obs`` and reward 0 and marked
terminated, so no NaN ever reaches a learner. Exceptions raised by ``env.step`` are not caught
unless their type is listed in ``unstable_exceptions`` (a bug should not be hidden); a caught
one is handled like a non-finite step.

Seeding: env i is reset with ``seed = seed + i`` at its first reset only (later resets continue
the env's own generator); the policy's noise generator, when it has a ``seed`` method, is reseeded
with ``algos.seeding.stream(seed, POLICY_NOISE)``: a stream of its own, not the one env 0 gets from
``seed`` (Gymnasium seeds an env exactly like ``np.random.default_rng(seed)``). Give each worker a
distinct base seed (e.g. ``base + worker_index * K``).

Resuming: :meth:`Collector.rng_state` returns the generators' states (every env's ``np_random``
and the policy's noise generator) as plain containers, and :meth:`Collector.load_rng_state` puts
them back into a new collector, so a resumed run draws the numbers the interrupted one would have
drawn next instead of replaying its seeds. Episodes that were running are not restored: every env
starts a new one at its next step (from the restored generator).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

import gymnasium as gym
import numpy as np

from algos import seeding
from algos.storage import TransitionBatch


class ResetOptionsRejected(ValueError):
    """An env's ``reset`` refused (``TypeError`` or ``ValueError``) the reset options it was given.

    Attributes:
        env_index: which of the collector's envs.
        options: the options it refused, as set (without the None passed for dropped keys).
        cause: the env's error message.
    """

    def __init__(self, env_index: int, options: dict, cause: Exception) -> None:
        super().__init__(f"env {env_index} rejected the reset options {options!r}: {cause}")
        self.env_index, self.options, self.cause = env_index, dict(options), str(cause)


def _generator(state: dict[str, Any]) -> np.random.Generator:
    """A ``numpy.random.Generator`` continuing a saved ``bit_generator.state``."""
    name = state.get("bit_generator") if isinstance(state, dict) else None
    bit_generator = getattr(np.random, name, None) if isinstance(name, str) else None
    if bit_generator is None or not isinstance(bit_generator, type) or not issubclass(
        bit_generator, np.random.BitGenerator
    ):
        raise ValueError(f"not a numpy bit-generator state: {state!r:.80}")
    bg = bit_generator()
    bg.state = state
    return np.random.Generator(bg)


def _is_number(v: Any) -> bool:
    return isinstance(v, bool | int | float | np.bool_ | np.integer | np.floating) or (
        isinstance(v, np.ndarray) and v.ndim == 0 and v.dtype.kind in "biuf"
    )


def whole_reset_options(options: dict[str, Any], previous: Iterable[str]) -> dict[str, Any]:
    """What to pass to ``reset`` so that ``options`` replace the env's earlier options (which set the
    ``previous`` keys) instead of adding to them: each previous key that ``options`` lacks is passed as
    None (an env that keeps every option from reset to reset takes None as its own value)."""
    return {**dict.fromkeys(sorted(set(previous) - options.keys())), **options}


class Collector:
    """Collect fixed-length (T, N) batches from N envs, keeping episode state between calls.

    Args:
        env_fns: one zero-argument constructor per env (all with the same spaces; Box actions).
        policy: object with ``act(obs (N, D), deterministic) -> (N, A)``, ``load_weights(w)`` and
            optionally ``sample(obs, deterministic) -> (executed, raw)`` and ``seed(int)``.
        exploration: optional object with ``num_envs``, ``reset(i)``, ``action(policy_action,
            obs) -> (N, A)`` and ``exploring -> (N,) bool`` (see :mod:`algos.exploration`).
        seed: base seed; env i gets ``seed + i`` at its first reset.
        unstable_exceptions: exception types from ``env.step`` to treat as unstable physics.

    Attributes:
        num_envs: N.
        total_steps: env steps taken so far (all envs).
        unstable_resets: episodes ended because of unstable / non-finite physics.
        episodes: finished episodes.
    """

    def __init__(
        self,
        env_fns: list[Callable[[], gym.Env]],
        policy: Any,
        exploration: Any | None = None,
        seed: int = 0,
        unstable_exceptions: tuple[type[BaseException], ...] = (),
    ) -> None:
        if not env_fns:
            raise ValueError("env_fns must contain at least one env constructor")
        self.envs = [fn() for fn in env_fns]
        self.num_envs = len(self.envs)
        space = self.envs[0].action_space
        if not isinstance(space, gym.spaces.Box):
            raise ValueError(f"action_space must be a Box, got {space}")
        self.action_low = np.asarray(space.low, np.float32)
        self.action_high = np.asarray(space.high, np.float32)
        self.obs_dim = int(np.prod(self.envs[0].observation_space.shape))
        self.act_dim = int(np.prod(space.shape))
        for i, env in enumerate(self.envs[1:], start=1):
            od = int(np.prod(env.observation_space.shape))
            ad = int(np.prod(env.action_space.shape))
            if (od, ad) != (self.obs_dim, self.act_dim):
                raise ValueError(
                    f"env {i} has obs/action sizes ({od}, {ad}), env 0 has ({self.obs_dim}, {self.act_dim})"
                )
        if exploration is not None and getattr(exploration, "num_envs", self.num_envs) != self.num_envs:
            raise ValueError(f"exploration.num_envs={exploration.num_envs} != number of envs {self.num_envs}")
        self.policy = policy
        self.exploration = exploration
        self.seed = int(seed)
        if hasattr(policy, "seed") and callable(policy.seed):
            policy.seed(seeding.stream(self.seed, seeding.POLICY_NOISE))
        self.unstable_exceptions = tuple(unstable_exceptions)

        self.total_steps = 0
        self.unstable_resets = 0
        self.episodes = 0
        self._reset_options: list[dict] = [{} for _ in range(self.num_envs)]
        self._first_reset = [True] * self.num_envs
        self._needs_reset = [True] * self.num_envs
        self._obs = np.zeros((self.num_envs, self.obs_dim), np.float32)
        self._ep: list[dict[str, float]] = [{} for _ in range(self.num_envs)]
        #: the reset options each env's running episode started with
        self._ep_options: list[dict] = [{} for _ in range(self.num_envs)]
        #: the option keys each env was last reset with (passed as None when the next options drop one)
        self._applied: list[set[str]] = [set() for _ in range(self.num_envs)]

    # -- control ------------------------------------------------------------------------------

    def set_weights(self, weights: dict[str, np.ndarray]) -> None:
        """Load new policy weights (``algo.policy_weights()``)."""
        self.policy.load_weights(weights)

    def set_reset_options(self, options: dict | list[dict] | None) -> None:
        """Reset options for every later reset of each env, in force until changed.

        A dict applies to all envs, a list gives one dict per env, None clears them. Running
        episodes are not interrupted: the options take effect at each env's next reset. Each dict
        replaces the env's previous options whole: a key that the previous options set and these lack
        is passed as None (the env's own value, for an env that keeps every option until told
        otherwise), so the same options mean the same env whichever options came before
        (:func:`whole_reset_options`).
        """
        if options is None:
            self._reset_options = [{} for _ in range(self.num_envs)]
        elif isinstance(options, dict):
            self._reset_options = [dict(options) for _ in range(self.num_envs)]
        elif isinstance(options, list | tuple):
            if len(options) != self.num_envs:
                raise ValueError(f"reset options list has {len(options)} entries, expected {self.num_envs}")
            self._reset_options = [dict(o or {}) for o in options]
        else:
            raise ValueError(f"options={options!r} must be a dict, a list of dicts or None")

    def rng_state(self) -> dict[str, Any]:
        """``{"envs": [state or None per env], "policy": state or None}``: bit-generator states.

        An env that has not had its first reset yet gives None (it will be seeded as usual).
        """
        envs = [None if self._first_reset[i] else env.unwrapped.np_random.bit_generator.state
                for i, env in enumerate(self.envs)]
        rng = getattr(self.policy, "rng", None)
        return {"envs": envs, "policy": rng.bit_generator.state if rng is not None else None}

    def load_rng_state(self, state: dict[str, Any]) -> None:
        """Continue the generators saved by :meth:`rng_state` (of a collector with as many envs).

        Every env with a saved state gets it as its ``np_random`` and starts a new episode at the next
        step without being reseeded; the others keep their usual first-reset seed.
        """
        envs = state.get("envs")
        if not isinstance(envs, list | tuple) or len(envs) != self.num_envs:
            got = len(envs) if isinstance(envs, list | tuple) else envs
            raise ValueError(f"rng state has env states for {got} envs, this collector has {self.num_envs}")
        for i, st in enumerate(envs):
            if st is not None:
                self._continue_env(i, _generator(st))
        if state.get("policy") is not None and getattr(self.policy, "rng", None) is not None:
            self.policy.rng = _generator(state["policy"])

    def reseed(self, seed: np.random.SeedSequence) -> None:
        """Fresh generators spawned from ``seed`` for every env and the policy noise (a restarted worker).

        Each env starts a new episode at its next step from its new generator, without the first-reset
        seed (which would replay the run's first episodes).
        """
        children = seed.spawn(self.num_envs + 1)
        for i in range(self.num_envs):
            self._continue_env(i, np.random.default_rng(children[i]))
        if getattr(self.policy, "rng", None) is not None:
            self.policy.rng = np.random.default_rng(children[-1])

    def _continue_env(self, i: int, rng: np.random.Generator) -> None:
        """Env i draws from ``rng`` from now on and starts a new episode, without its first-reset seed."""
        self.envs[i].unwrapped.np_random = rng
        self._first_reset[i] = False
        self._needs_reset[i] = True

    def close(self) -> None:
        for env in self.envs:
            env.close()

    # -- collection ---------------------------------------------------------------------------

    def _reset_env(self, i: int) -> None:
        options = self._reset_options[i]
        opts = whole_reset_options(options, self._applied[i]) or None
        try:
            if self._first_reset[i]:
                obs, _ = self.envs[i].reset(seed=self.seed + i, options=opts)
                self._first_reset[i] = False
            else:
                obs, _ = self.envs[i].reset(options=opts)
        except (TypeError, ValueError) as err:
            if opts is None:
                raise
            raise ResetOptionsRejected(i, options, err) from err
        self._applied[i] = set(options)
        self._obs[i] = np.asarray(obs, np.float32).reshape(-1)
        self._needs_reset[i] = False
        self._ep[i] = {"return": 0.0, "length": 0, "exploratory_steps": 0}
        self._ep_options[i] = dict(options)
        if self.exploration is not None:
            self.exploration.reset(i)

    def collect(self, num_steps: int, deterministic: bool = False) -> tuple[TransitionBatch, list[dict]]:
        """Step every env ``num_steps`` times.

        Returns:
            batch: :class:`~algos.storage.TransitionBatch` with T = num_steps, N = num_envs.
            episodes: one dict per episode finished during this call: ``return``, ``length``,
                ``terminated``, ``truncated``, ``unstable``, ``env_index``, ``reset_options`` (the
                options the episode started with), ``exploratory_fraction``, every numeric ``info``
                value at the episode's last step (e.g. ``success``, ``max_height``, ``max_distance``,
                ``progress``) and, for every ``info`` key starting with ``reward_``, its episode sum
                as ``<key>_sum``.
        """
        if isinstance(num_steps, bool) or not isinstance(num_steps, int | np.integer) or num_steps < 1:
            raise ValueError(f"num_steps={num_steps!r} must be an integer >= 1")
        batch = TransitionBatch.zeros(int(num_steps), self.num_envs, self.obs_dim, self.act_dim)
        finished: list[dict] = []
        has_sample = hasattr(self.policy, "sample")
        for t in range(batch.num_steps):
            for i in range(self.num_envs):
                if self._needs_reset[i]:
                    self._reset_env(i)
            obs = self._obs.copy()
            executed = self._act(t, obs, batch, has_sample, deterministic)
            for i, env in enumerate(self.envs):
                self._step_env(t, i, env, executed[i], obs[i], batch, finished)
            self.total_steps += self.num_envs
        return batch, finished

    def _act(self, t: int, obs: np.ndarray, batch: TransitionBatch, has_sample: bool,
             deterministic: bool) -> np.ndarray:
        """Policy (and exploration) actions for step ``t``, recorded in ``batch``; the executed (N, A)."""
        n, a = self.num_envs, self.act_dim
        if has_sample:
            executed, raw = self.policy.sample(obs, deterministic)
        else:
            executed = self.policy.act(obs, deterministic)
            raw = executed
        executed = np.asarray(executed, np.float32).reshape(n, a)
        if self.exploration is not None and not deterministic:
            executed = np.asarray(self.exploration.action(executed, obs), np.float32).reshape(n, a)
            batch.exploratory[t] = np.asarray(self.exploration.exploring, np.bool_)
        executed = np.clip(executed, self.action_low, self.action_high)
        batch.obs[t], batch.actions[t] = obs, executed
        batch.raw_actions[t] = np.asarray(raw, np.float32).reshape(n, a)
        return executed

    def _step_env(self, t: int, i: int, env: gym.Env, action: np.ndarray, obs: np.ndarray,
                  batch: TransitionBatch, finished: list[dict]) -> None:
        """Step env ``i`` once, record the transition at ``(t, i)`` and close its episode if it ended."""
        unstable = False
        try:
            nxt, r, term, trunc, info = env.step(action)
            nxt = np.asarray(nxt, np.float32).reshape(-1)
            r = float(r)
        except self.unstable_exceptions:
            nxt, r, term, trunc, info = obs, 0.0, True, False, {}
            unstable = True
        if not (np.isfinite(r) and np.all(np.isfinite(nxt))):
            nxt, r, term, unstable = obs, 0.0, True, True
        if info.get("unstable", False):
            unstable = True
        batch.next_obs[t, i], batch.rewards[t, i] = nxt, r
        batch.terminated[t, i], batch.truncated[t, i] = bool(term), bool(trunc)
        self._obs[i] = nxt
        ep = self._ep[i]
        ep["return"] += r
        ep["length"] += 1
        ep["exploratory_steps"] += int(batch.exploratory[t, i])
        for k, v in info.items():
            if k.startswith("reward_") and _is_number(v):
                ep[k + "_sum"] = ep.get(k + "_sum", 0.0) + float(v)
        if term or trunc or unstable:
            batch.terminated[t, i] = bool(term) or unstable
            finished.append(self._episode_stats(i, info, bool(batch.terminated[t, i]), bool(trunc), unstable))
            if unstable:
                self.unstable_resets += 1
            self._needs_reset[i] = True

    def _episode_stats(self, i: int, info: dict, terminated: bool, truncated: bool, unstable: bool) -> dict:
        ep = self._ep[i]
        stats: dict[str, Any] = {}
        for k, v in info.items():
            if _is_number(v):
                stats[k] = bool(v) if isinstance(v, bool | np.bool_) else float(v)
        stats.update({k: v for k, v in ep.items() if k.endswith("_sum")})
        length = int(ep["length"])
        stats.update(
            {
                "return": float(ep["return"]),
                "length": length,
                "terminated": terminated,
                "truncated": truncated,
                "unstable": unstable,
                "env_index": i,
                "reset_options": dict(self._ep_options[i]),
                "exploratory_fraction": float(ep["exploratory_steps"]) / max(length, 1),
            }
        )
        stats.setdefault("success", False)
        self.episodes += 1
        return stats
