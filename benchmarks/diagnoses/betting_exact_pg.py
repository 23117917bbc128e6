"""Return Capping's policy update with the exact gradient, no sampling, on the betting game (issue 44's diagnosis).

The shipped betting rows stop at 61% (p = 0.8) and 87% (p = 0.88) of the optimal CVaR_0.2; the capped objective
``E[min(R, C)]`` of their final policies is within a few percent of its optimum at their final cap. This asks what
the same policy network and optimiser reach when nothing is estimated: the betting game's whole outcome tree (every
(round, wealth) node every bet can reach) is built once, and ``E[min(R, C)]`` of the network's stochastic policy is
computed on it by backward induction in torch (:func:`capped_objective`), so its gradient is the exact policy
gradient of Return Capping's objective. Adam (the rows' optimiser, learning rate 1e-3) ascends it from the rows'
initialisation, optionally with an entropy bonus ``β · Σ_s d(s) H(π(·|s))`` (``d``: the reach probability of each
node) for the first part of the steps, at either a fixed cap (the optimal VaR_0.2: the cap the paper's result
needs), a cap that follows the exact VaR_0.2 of the current policy every ``cap_every`` steps (the rows' η = 1
rule, without its sampling error), or a cap that climbs the Rockafellar-Uryasev objective's slope (:func:`ru_cap_step`:
a cap that keeps rising while the policy follows it). The exact CVaR_0.2 of the policy is followed as it trains.

If this noise-free ascent reaches the optimum, the rows' gap is sampling error; if it stalls, the gap is in the
objective's landscape for this policy class and optimiser (softmax policies that turn deterministic on a wrong bet
get no gradient to leave it), and larger batches alone cannot close it.

    python -m benchmarks.diagnoses.betting_exact_pg --update-results     # writes results/betting_exact_pg.md
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Hashable, Sequence
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import pandas as pd
import torch as th
from torch import nn

from benchmarks.diagnoses.betting_runs import probability_below
from benchmarks.paths import RESULTS_DIR
from sb3_cvar import CappedPPO
from sb3_cvar.exact import capped_optimum, optimal_cvar, return_distribution
from sb3_cvar.exact.distribution import ReturnDistribution
from sb3_cvar.exact.model import round_key
from sb3_cvar.exact.solve import finite_model

__all__ = ["OutcomeTree", "ascend", "capped_objective", "main", "outcome_tree", "ru_cap_step"]

ENV = "CappedBetting-v0"
ALPHA = 0.2
NET_ARCH = {"pi": [256, 256], "vf": [256, 256]}
#: The runs of ``--update-results``: (win probability, cap rule, entropy bonus β, share of the steps it lasts).
RUNS = ((0.8, "fixed", 0.0, 0.0), (0.8, "fixed", 0.1, 0.7), (0.8, "track", 0.0, 0.0), (0.8, "track", 0.1, 0.7),
        (0.8, "ru", 0.0, 0.0), (0.8, "ru", 0.1, 0.7), (0.88, "fixed", 0.0, 0.0), (0.88, "track", 0.1, 0.7))  # fmt: skip


@dataclass(frozen=True)
class OutcomeTree:
    """
    The betting game's outcome tree under every bet, merged by (round, wealth), as tensors, layer by layer.

    Per layer: ``obs`` (the env's observations of its nodes) and one entry per (node, bet, outcome) transition:
    ``node``, ``action``, ``prob``, ``final_return`` (the return after it) and ``child`` (the node it leads to in the
    next layer, −1 where the episode ends).
    """

    layers: tuple[dict[str, th.Tensor], ...]
    n_actions: int


def outcome_tree(**env_kwargs: float) -> OutcomeTree:
    """:return: The :class:`OutcomeTree` of ``CappedBetting-v0`` with these keywords."""
    model, env = finite_model(ENV, env_kwargs)
    env.close()
    assert model is not None
    layers = []
    nodes: list[tuple] = [(model.initial, 0.0)]
    while nodes:
        following: dict[Hashable, int] = {}  # the next layer's nodes, in the order they are first reached
        next_nodes: list[tuple] = []
        rows = []
        for index, (state, ret) in enumerate(nodes):
            for action in range(model.n_actions):
                for prob, reward, new_state, done in model.outcomes(state, action):
                    child = -1
                    if not done:
                        key = (model.state_key(new_state), round_key(ret + reward))
                        if key not in following:
                            following[key] = len(next_nodes)
                            next_nodes.append((new_state, ret + reward))
                        child = following[key]
                    rows.append((index, action, prob, ret + reward, child))
        columns = list(zip(*rows, strict=True))
        layers.append({
            "obs": th.as_tensor(np.stack([model.obs(state, ret) for state, ret in nodes])),
            "node": th.as_tensor(columns[0]), "action": th.as_tensor(columns[1]),
            "prob": th.as_tensor(columns[2], dtype=th.float32),
            "final_return": th.as_tensor(columns[3], dtype=th.float32), "child": th.as_tensor(columns[4]),
        })  # fmt: skip
        nodes = next_nodes
    return OutcomeTree(tuple(layers), model.n_actions)


def capped_objective(
    tree: OutcomeTree, policy: nn.Module, cap: float, entropy_weight: float = 0.0
) -> tuple[th.Tensor, th.Tensor]:
    """
    ``E[min(R, cap)]`` of an SB3 policy's stochastic policy, exactly, differentiably, and its reach-weighted entropy.

    :param tree: The game's :class:`OutcomeTree`.
    :param policy: An SB3 ``ActorCriticPolicy`` (``get_distribution`` on observations).
    :param cap: The cap ``C``.
    :param entropy_weight: If non-zero, also compute ``Σ_s d(s) H(π(·|s))`` (``d`` held constant: no gradient
        through the reach probabilities); otherwise it is 0.
    :return: ``(E[min(R, C)], entropy term)``.
    """
    probs = [policy.get_distribution(layer["obs"]).distribution.probs for layer in tree.layers]
    entropy = th.zeros(())
    if entropy_weight:
        reach = th.ones(1)
        for layer, layer_probs in zip(tree.layers, probs, strict=True):
            entropy = entropy + (reach * -(layer_probs * th.log(layer_probs + 1e-12)).sum(dim=1)).sum()
            going_on = layer["child"] >= 0
            if not going_on.any():
                break
            with th.no_grad():
                flow = reach[layer["node"]] * layer_probs[layer["node"], layer["action"]] * layer["prob"]
                size = int(layer["child"].max()) + 1
                reach = th.zeros(size).index_put((layer["child"][going_on],), flow[going_on], accumulate=True)
    value = th.zeros(0)  # the next layer's node values (none after the last)
    for layer, layer_probs in zip(reversed(tree.layers), reversed(probs), strict=True):
        capped_end = th.minimum(layer["final_return"], th.tensor(cap))
        after = th.where(layer["child"] >= 0, value[layer["child"].clamp(min=0)] if value.numel() else capped_end,
                         capped_end)  # fmt: skip
        q = th.zeros(len(layer_probs), tree.n_actions).index_put(
            (layer["node"], layer["action"]), layer["prob"] * after, accumulate=True
        )
        value = (layer_probs * q).sum(dim=1)
    return value[0], entropy


def ru_cap_step(returns: ReturnDistribution, cap: float, step: float, alpha: float) -> float:
    """
    One step up the Rockafellar-Uryasev objective ``C - E[(C - R)+] / α`` in ``C``, along its slope just below ``C``.

    :param returns: The return distribution of the current policy.
    :param cap: The current cap ``C``.
    :param step: The step (return units per unit of slope).
    :param alpha: The CVaR level ``α``.
    :return: ``C + step · (1 - P(R < C) / α)``.
    """
    return cap + step * (1.0 - probability_below(returns, cap) / alpha)


def ascend(
    win_prob: float, cap_rule: str, entropy_weight: float = 0.0, entropy_share: float = 0.0, steps: int = 2000,
    every: int = 250, cap_every: int = 10, learning_rate: float = 1e-3, net_arch: dict | None = None, seed: int = 0,
    ru_step: float = 1.0,
) -> pd.DataFrame:  # fmt: skip
    """
    Adam on the exact capped objective, from the betting rows' network and initialisation.

    :param win_prob: The game's win probability.
    :param cap_rule: ``"fixed"``: the cap is the optimal VaR_0.2 throughout; ``"track"``: it starts at 0 and is set to
        the exact VaR_0.2 of the current policy (floored at 0, the rows' minimum cap) every ``cap_every`` steps;
        ``"ru"``: it starts at 0 and every ``cap_every`` steps climbs the Rockafellar-Uryasev objective
        ``C - E[(C - R)+] / α`` of the current policy along its slope just below ``C``, ``1 - P(R < C) / α``:
        ``C <- max(C + ru_step · (1 - P(R < C) / α), 0)`` (exact ``P``). At ``C = VaR`` that slope is >= 0, so the cap
        is pushed past the policy's VaR whenever the policy keeps less than ``α`` of its returns below ``C``: a cap
        that keeps rising while the policy follows it.
    :param entropy_weight: The entropy bonus β (0: none).
    :param entropy_share: The share of the steps that carry it.
    :param steps: Adam steps.
    :param every: Evaluate every this many steps (and at the start and the end).
    :param cap_every: Steps between cap updates (``"track"``).
    :param learning_rate: Adam's learning rate.
    :param net_arch: The network (default: the rows').
    :param seed: Seed of the initialisation.
    :param ru_step: The ``"ru"`` rule's step (return units per unit of slope).
    :return: One row per evaluation: ``win_prob, cap_rule, beta, step, cap, capped_objective, capped_optimum,
        cvar, cvar_greedy, optimum``.
    """
    if cap_rule not in ("fixed", "track", "ru"):
        raise ValueError(f"cap_rule must be 'fixed', 'track' or 'ru', got {cap_rule!r}")
    kwargs = {"win_prob": win_prob}
    optimum = optimal_cvar(ENV, ALPHA, **kwargs)
    tree = outcome_tree(**kwargs)
    agent = CappedPPO("MlpPolicy", gym.make(ENV, **kwargs), cvar_alpha=ALPHA, seed=seed,
                      policy_kwargs={"net_arch": net_arch or NET_ARCH, "activation_fn": nn.ReLU})  # fmt: skip
    optimiser = th.optim.Adam(agent.policy.parameters(), lr=learning_rate)
    cap = optimum.var if cap_rule == "fixed" else 0.0
    capped_optima: dict[float, float] = {}  # cap -> the optimal E[min(R, C)] (one backward induction per cap)
    rows = []
    for step in range(steps + 1):
        if cap_rule != "fixed" and step and step % cap_every == 0:
            returns = return_distribution(ENV, agent, **kwargs)
            if cap_rule == "track":
                cap = max(returns.var(ALPHA), 0.0)
            else:
                cap = max(ru_cap_step(returns, cap, ru_step, ALPHA), 0.0)
        beta = entropy_weight if step < entropy_share * steps else 0.0
        value, entropy = capped_objective(tree, agent.policy, cap, beta)
        if step % every == 0 or step == steps:
            rows.append({
                "win_prob": win_prob, "cap_rule": cap_rule, "beta": entropy_weight, "beta_share": entropy_share,
                "step": step, "cap": cap, "capped_objective": float(value.detach()),
                "capped_optimum": capped_optima.setdefault(cap, capped_optimum(ENV, cap, **kwargs).capped_value),
                "cvar": return_distribution(ENV, agent, **kwargs).cvar(ALPHA),
                "cvar_greedy": return_distribution(ENV, agent, deterministic=True, **kwargs).cvar(ALPHA),
                "optimum": optimum.cvar,
            })  # fmt: skip
        if step < steps:
            optimiser.zero_grad()
            (-(value + beta * entropy)).backward()
            optimiser.step()
    return pd.DataFrame(rows)


def markdown(table: pd.DataFrame) -> list[str]:
    """:return: ``results/betting_exact_pg.md``: what was run, then each run's evaluations."""
    lines = ["# Betting game: Return Capping's objective ascended with the exact gradient", "",
             "Generated by `python -m benchmarks.diagnoses.betting_exact_pg --update-results`. The rows' policy "
             "network and initialisation (seed 0),",
             "Adam at lr 1e-3 on the exact E[min(R, C)] (no sampling), an entropy bonus β for the first share of the "
             "steps where given;",
             "the cap fixed at the optimal VaR_0.2, or following the exact VaR_0.2 of the policy every 10 steps from 0 "
             "(*track*), or every 10 steps",
             "one step up the Rockafellar-Uryasev slope from 0 (*ru*: C <- max(C + 1 - P(R < C) / 0.2, 0), exact P). "
             "Exact CVaR_0.2",
             "of the stochastic policy and its greedy version; the capped objective beside its optimum at that cap.", "",
             "| p | cap | β (share) | Adam steps | cap value | E[min(R, C)] / optimum at C | CVaR stochastic | "
             "CVaR greedy | optimum |",
             "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for row in table.itertuples():
        beta = f"{row.beta:g} ({row.beta_share:.0%})" if row.beta else "0"
        lines.append(
            f"| {row.win_prob:g} | {row.cap_rule} | {beta} | {row.step} | {row.cap:.2f} | "
            f"{row.capped_objective:.3f} / {row.capped_optimum:.3f} | {row.cvar:.2f} | {row.cvar_greedy:.2f} | "
            f"{row.optimum:.2f} |"
        )
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    """
    Command-line entry point.

    :param argv: Arguments (``sys.argv[1:]`` when ``None``).
    :return: 0.
    """
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=2000, help="Adam steps per run")
    parser.add_argument("--update-results", action="store_true", help="write benchmarks/results/betting_exact_pg.md")
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    tables = []
    for win_prob, cap_rule, beta, share in RUNS:
        tables.append(ascend(win_prob, cap_rule, beta, share, steps=args.steps, every=max(1, args.steps // 6)))
        print("\n".join(markdown(tables[-1])[-len(tables[-1]) :]), flush=True)
    text = "\n".join(markdown(pd.concat(tables, ignore_index=True))) + "\n"
    if args.update_results:
        (RESULTS_DIR / "betting_exact_pg.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
