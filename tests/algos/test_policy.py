"""Worker policies: the NumPy forward pass equals the torch module for every activation; other networks fall
back to torch."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from algos.config import ACTIVATIONS, NetConfig
from algos.networks import build_deterministic_actor, build_gaussian_policy
from algos.normalizer import RunningMeanStd
from algos.policy import DeterministicActorPolicy, GaussianActorPolicy, make_weights
from algos.transfer import residualize

LOW, HIGH = -np.array([1.0, 2.0], np.float32), np.array([1.0, 0.5], np.float32)


def _norm(rng) -> RunningMeanStd:
    norm = RunningMeanStd((5,))
    norm.update(rng.normal(2.0, 3.0, (200, 5)))
    return norm


@pytest.mark.parametrize("activation", ACTIVATIONS)
def test_numpy_forward_matches_torch_and_follows_new_weights(activation):
    rng = np.random.default_rng(0)
    torch.manual_seed(0)
    pi = build_gaussian_policy(5, 2, NetConfig((16, 8), activation=activation))
    norm = _norm(rng)
    pol = GaussianActorPolicy(pi, norm, LOW, HIGH, seed=0)
    assert pol._layers is not None  # the fast path is in use
    obs = rng.normal(2.0, 3.0, (7, 5)).astype(np.float32)
    with torch.no_grad():
        mean, _ = pi(torch.as_tensor(norm.normalize(obs)))
    _, raw = pol.sample(obs, deterministic=True)
    np.testing.assert_allclose(raw, mean.numpy(), rtol=1e-5, atol=1e-6)
    # new weights (and a changed log_std) reach the NumPy copy
    with torch.no_grad():
        for p in pi.parameters():
            p.add_(0.1)
    pol.load_weights(make_weights(pi, norm))
    with torch.no_grad():
        mean, log_std = pi(torch.as_tensor(norm.normalize(obs)))
    np.testing.assert_allclose(pol.sample(obs, deterministic=True)[1], mean.numpy(), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(pol._std, np.exp(pi.log_std.detach().numpy()), rtol=1e-6)

    torch.manual_seed(1)
    actor = build_deterministic_actor(5, LOW, HIGH, NetConfig((16, 8), activation=activation))
    det = DeterministicActorPolicy(actor, norm)
    with torch.no_grad():
        expect = actor(torch.as_tensor(norm.normalize(obs))).numpy()
    got = det.act(obs)
    assert got.dtype == np.float32 and np.all(got >= LOW) and np.all(got <= HIGH)
    np.testing.assert_allclose(got, expect, rtol=1e-5, atol=1e-6)


def test_residual_network_runs_through_torch():
    torch.manual_seed(0)
    pi = build_gaussian_policy(5, 2, NetConfig((8,)))
    pi.net = residualize(pi.net)
    pol = GaussianActorPolicy(pi, None, LOW, HIGH, seed=0)
    assert pol._layers is None
    obs = np.random.default_rng(1).normal(size=(3, 5)).astype(np.float32)
    with torch.no_grad():
        mean, _ = pi(torch.as_tensor(obs))
    np.testing.assert_allclose(pol.sample(obs, deterministic=True)[1], mean.numpy(), rtol=1e-6)
