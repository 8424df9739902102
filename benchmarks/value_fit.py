"""TRPO's value fit on real 16384-step batches: what each setting costs and how well it predicts.

The committed 10M-step headline run's learner (``benchmarks/results/grooved_headline/curriculum``: policy,
value net, normalizers) collects ``--batches`` consecutive batches on its grooved slope (18 degrees),
8 envs x 2048 steps each, with its own policy. For every value-fit setting the value net starts from the
run's weights, is fitted on batch k (TRPO's step 6, exactly as an update runs it), and is scored on batch
k + 1, which is what the next update's advantages come from: the explained variance of batch k + 1's GAE
returns (computed with the run's value net, as the next update would see them before its own fit) and the
fit's CPU seconds (one torch thread). Means over the batch pairs.

    OMP_NUM_THREADS=1 python -m benchmarks.value_fit

Writes ``benchmarks/results/value_fit.md``.
"""

from __future__ import annotations

import copy
import dataclasses
import os
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch  # noqa: E402

import climb  # noqa: E402,F401  (registers the climb envs)
from algos.collector import Collector  # noqa: E402
from algos.maths import explained_variance  # noqa: E402
from algos.trpo import TRPO  # noqa: E402
from benchmarks.fisher_subsample import headline_learner  # noqa: E402
from benchmarks.machine import machine  # noqa: E402
from benchmarks.report import header, parser, write_report  # noqa: E402

SETTINGS = [  # (value_epochs, value_minibatch_size, value_holdout)
    (10, 128, 0.0), (10, 256, 0.0), (10, 512, 0.0), (5, 512, 0.0), (10, 1024, 0.0), (3, 128, 0.0),
    (10, 128, 0.1), (10, 512, 0.1),
]


def returns_of(algo: TRPO, batch) -> tuple[torch.Tensor, torch.Tensor]:
    """(normalized obs, GAE returns) of ``batch`` under ``algo``'s current value net (steps 1-2)."""
    b = batch.num_steps * batch.num_envs
    obs = algo._norm_obs(batch.obs.reshape(b, algo.obs_dim))
    nxt = algo._norm_obs(batch.next_obs.reshape(b, algo.obs_dim))
    _, _, ret = algo._advantages(batch, obs, nxt)
    return obs, ret


def fit_setting(base: TRPO, data: list, epochs: int, mb: int, holdout: float) -> tuple:
    """One value-fit setting over the batch pairs: the row ``(epochs, minibatch, holdout, mean explained
    variance on the next batch, mean fit CPU s, mean epochs run)``."""
    evs, secs, ran = [], [], []
    for k in range(len(data) - 1):
        algo = copy.deepcopy(base)
        algo.config = dataclasses.replace(algo.config, value_epochs=epochs, value_minibatch_size=mb,
                                          value_holdout=holdout)
        algo._build_optimizer()
        obs, ret = data[k]
        c0 = time.process_time()
        out = algo._fit_value(obs, ret)
        secs.append(time.process_time() - c0)
        ran.append(out.get("value_epochs", epochs))
        nobs, nret = data[k + 1]
        with torch.no_grad():
            evs.append(explained_variance(algo._values(nobs), nret))
    return epochs, mb, holdout, statistics.mean(evs), statistics.mean(secs), statistics.mean(ran)


def main() -> None:
    ap = parser(__doc__, out="value_fit.md")
    ap.add_argument("--batches", type=int, default=3)
    ap.add_argument("--envs", type=int, default=8)
    ap.add_argument("--steps", type=int, default=2048)
    args = ap.parse_args()
    torch.set_num_threads(1)
    before = machine()
    base, cfg, fns = headline_learner(args.envs)
    col = Collector(fns, base.make_policy(), seed=3)
    col.collect(64)
    batches = [col.collect(args.steps)[0] for _ in range(args.batches)]
    col.close()
    data = [returns_of(base, b) for b in batches]  # (obs, returns) as the run's value net sees them
    rows = []
    for setting in SETTINGS:
        rows.append(fit_setting(base, data, *setting))
        print(rows[-1], flush=True)
    with torch.no_grad():
        ev0 = statistics.mean(explained_variance(base._values(o), r) for o, r in data[1:])
    write_report(args.out, report(args, cfg, rows, ev0, before))


def report(args, cfg, rows: list[tuple], ev0: float, before: dict) -> list[str]:
    b = args.envs * args.steps
    lines = header("TRPO's value fit on real 16384-step batches: cost and next-batch fit", __file__,
                   env=("OMP_NUM_THREADS",), before=before, after=machine())
    lines += [
        f"1 torch thread. {args.batches} consecutive batches of {b} steps ({args.envs} envs x {args.steps}) "
        f"on `{cfg.env.id}` ({dict(cfg.env.kwargs)}) with the headline run's policy; each setting fits the "
        "run's value net on batch k and is scored on batch k + 1 (mean over the pairs). Without any fit the "
        f"run's value net explains {ev0:.3f} of the next batch's returns' variance.",
        "",
        "| value_epochs | value_minibatch_size | value_holdout | epochs run | explained variance, next batch "
        "| fit CPU s | Adam steps |",
        "|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for epochs, mb, holdout, ev, sec, ran in rows:
        steps = ran * -(-int(b * (1 - holdout)) // mb)
        lines.append(f"| {epochs} | {mb} | {holdout} | {ran:.1f} | {ev:.4f} | {sec:.2f} | {steps:.0f} |")
    return lines


if __name__ == "__main__":
    main()
