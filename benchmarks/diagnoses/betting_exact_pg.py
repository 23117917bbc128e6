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

With ``--table`` the policy is a table instead (:class:`TablePolicy`: one vector of logits per observation of the
tree, all 0 at the start, so uniform, as the network's initialisation nearly is), ascended by Adam at 1e-2: Adam
scales each parameter's step by its own gradient's size, so a rarely reached node's logits move as fast as the root's,
and no shared weights carry one node's update to another. What the table reaches with the optimal cap says whether
the objective can be ascended at all; what it reaches with the cap following the policy's VaR says whether that rule
has fixed points below the optimum whatever the policy class. A network run at the table's learning rate is the
control.

    python -m benchmarks.diagnoses.betting_exact_pg --update-results     # writes results/betting_exact_pg.md
    python -m benchmarks.diagnoses.betting_exact_pg --table --update-results     # results/betting_exact_pg_table.md
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Hashable, Sequence
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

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

__all__ = ["OutcomeTree", "TablePolicy", "ascend", "capped_objective", "main", "outcome_tree", "ru_cap_step"]

ENV = "CappedBetting-v0"
ALPHA = 0.2
NET_ARCH = {"pi": [256, 256], "vf": [256, 256]}
#: The runs of ``--update-results``: (win probability, cap rule, entropy bonus β, share of the steps it lasts).
RUNS = ((0.8, "fixed", 0.0, 0.0), (0.8, "fixed", 0.1, 0.7), (0.8, "track", 0.0, 0.0), (0.8, "track", 0.1, 0.7),
        (0.8, "ru", 0.0, 0.0), (0.8, "ru", 0.1, 0.7), (0.88, "fixed", 0.0, 0.0), (0.88, "track", 0.1, 0.7))  # fmt: skip
#: The runs of ``--table --update-results``: (win probability, cap rule, the cap it starts from, policy, learning
#: rate), no entropy bonus. The network run is the table's control at the same learning rate.
TABLE_RUNS = ((0.8, "fixed", 0.0, "table", 1e-2), (0.8, "track", 0.0, "table", 1e-2), (0.8, "track", 40.0, "table", 1e-2),
              (0.8, "ru", 0.0, "table", 1e-2), (0.88, "fixed", 0.0, "table", 1e-2), (0.88, "track", 0.0, "table", 1e-2),
              (0.8, "fixed", 0.0, "network", 1e-2))  # fmt: skip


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


class TablePolicy(nn.Module):
    """
    A tabular softmax policy over the observations of an :class:`OutcomeTree`, with the part of an SB3 policy's
    interface that :func:`capped_objective` and :func:`sb3_cvar.exact.return_distribution` use (``obs_to_tensor``,
    ``get_distribution``). Nodes with equal observations share a row; an observation not in the tree is an error.

    :param tree: The game's :class:`OutcomeTree`.
    """

    def __init__(self, tree: OutcomeTree) -> None:
        super().__init__()
        self.rows: dict[bytes, int] = {}
        for layer in tree.layers:
            for obs in layer["obs"].numpy().astype(np.float32):
                self.rows.setdefault(obs.tobytes(), len(self.rows))
        self.logits = nn.Parameter(th.zeros(len(self.rows), tree.n_actions))

    def obs_to_tensor(self, obs: np.ndarray) -> tuple[th.Tensor, bool]:
        """:return: The observations as a float32 tensor, and ``True`` (vectorised), as SB3's policies return."""
        return th.as_tensor(np.asarray(obs, dtype=np.float32)), True

    def get_distribution(self, obs: th.Tensor) -> Any:
        """:return: An object whose ``distribution`` is the categorical distribution of each observation's row."""
        index = th.as_tensor([self.rows[row.tobytes()] for row in obs.detach().numpy().astype(np.float32)])
        return SimpleNamespace(distribution=th.distributions.Categorical(logits=self.logits[index]))


def capped_objective(tree: OutcomeTree, policy: Any, cap: float, entropy_weight: float = 0.0) -> tuple[th.Tensor, th.Tensor]:
    """
    ``E[min(R, cap)]`` of an SB3 policy's stochastic policy, exactly, differentiably, and its reach-weighted entropy.

    :param tree: The game's :class:`OutcomeTree`.
    :param policy: An SB3 ``ActorCriticPolicy`` or a :class:`TablePolicy` (``get_distribution`` on observations).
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
    ru_step: float = 1.0, start_cap: float = 0.0, policy: str = "network",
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
    :param start_cap: The cap ``"track"`` and ``"ru"`` start from (the rows' minimum cap, 0, by default).
    :param policy: ``"network"`` (the rows' network, ``net_arch``, seeded) or ``"table"`` (:class:`TablePolicy`).
    :return: One row per evaluation: ``win_prob, cap_rule, beta, beta_share, policy, learning_rate, start_cap, step,
        cap, capped_objective, capped_optimum, cvar, cvar_greedy, optimum``.
    """
    if cap_rule not in ("fixed", "track", "ru"):
        raise ValueError(f"cap_rule must be 'fixed', 'track' or 'ru', got {cap_rule!r}")
    if policy not in ("network", "table"):
        raise ValueError(f"policy must be 'network' or 'table', got {policy!r}")
    kwargs: dict[str, Any] = {"win_prob": win_prob}
    optimum = optimal_cvar(ENV, ALPHA, **kwargs)
    tree = outcome_tree(**kwargs)
    if policy == "table":
        agent: Any = SimpleNamespace(policy=TablePolicy(tree))  # what return_distribution reads of an SB3 model
    else:
        agent = CappedPPO("MlpPolicy", gym.make(ENV, **kwargs), cvar_alpha=ALPHA, seed=seed,
                          policy_kwargs={"net_arch": net_arch or NET_ARCH, "activation_fn": nn.ReLU})  # fmt: skip
    optimiser = th.optim.Adam(agent.policy.parameters(), lr=learning_rate)
    cap = optimum.var if cap_rule == "fixed" else start_cap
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
                "policy": policy, "learning_rate": learning_rate, "start_cap": start_cap, "step": step,
                "cap": cap, "capped_objective": float(value.detach()),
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


def _evaluation_cells(row: Any) -> str:
    """:return: The cells both tables end with, from one evaluation (an ``itertuples`` row of :func:`ascend`)."""
    return (
        f"{row.step} | {row.cap:.2f} | {row.capped_objective:.3f} / {row.capped_optimum:.3f} | {row.cvar:.2f} | "
        f"{row.cvar_greedy:.2f} | {row.optimum:.2f} |"
    )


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
        lines.append(f"| {row.win_prob:g} | {row.cap_rule} | {beta} | {_evaluation_cells(row)}")
    return lines


def table_markdown(table: pd.DataFrame) -> list[str]:
    """:return: ``results/betting_exact_pg_table.md``: what was run, then each run's evaluations."""
    lines = ["# Betting game: the exact ascent with a tabular policy", "",
             "Generated by `python -m benchmarks.diagnoses.betting_exact_pg --table --update-results`. As "
             "`betting_exact_pg.md` (the exact E[min(R, C)], Adam, no",
             "sampling, no entropy bonus), with a table of logits per observation (all 0 at the start: uniform) in "
             "place of the rows' network,",
             "except the last run (the network at the table's learning rate). Cap rules as there: fixed at the optimal "
             "VaR_0.2, *track* (the exact",
             "VaR_0.2 of the policy every 10 steps, from the start cap, floored at 0; the rows' η = 1), *ru* "
             "(Rockafellar-Uryasev steps from the start cap).", "",
             "| p | policy (Adam lr) | cap (from) | Adam steps | cap value | E[min(R, C)] / optimum at C | "
             "CVaR stochastic | CVaR greedy | optimum |",
             "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for row in table.itertuples():
        start = "" if row.cap_rule == "fixed" else f" ({row.start_cap:g})"
        lines.append(
            f"| {row.win_prob:g} | {row.policy} ({row.learning_rate:g}) | {row.cap_rule}{start} | {_evaluation_cells(row)}"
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
    parser.add_argument("--table", action="store_true", help="the tabular runs (TABLE_RUNS) instead of RUNS")
    parser.add_argument(
        "--update-results",
        action="store_true",
        help="write benchmarks/results/betting_exact_pg.md (betting_exact_pg_table.md with --table)",
    )
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    runs: list[dict[str, Any]]
    if args.table:
        render, name = table_markdown, "betting_exact_pg_table.md"
        runs = [{"win_prob": win_prob, "cap_rule": cap_rule, "start_cap": start, "policy": policy, "learning_rate": lr}
                for win_prob, cap_rule, start, policy, lr in TABLE_RUNS]  # fmt: skip
    else:
        render, name = markdown, "betting_exact_pg.md"
        runs = [{"win_prob": win_prob, "cap_rule": cap_rule, "entropy_weight": beta, "entropy_share": share}
                for win_prob, cap_rule, beta, share in RUNS]  # fmt: skip
    tables = []
    for run in runs:
        tables.append(ascend(**run, steps=args.steps, every=max(1, args.steps // 6)))
        print("\n".join(render(tables[-1])[-len(tables[-1]) :]), flush=True)
    text = "\n".join(render(pd.concat(tables, ignore_index=True))) + "\n"
    if args.update_results:
        (RESULTS_DIR / name).write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
