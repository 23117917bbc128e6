"""``benchmarks.diagnoses.betting_exact_pg``: Return Capping's objective on the betting game's whole outcome tree."""

from __future__ import annotations

from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest
import torch as th

from benchmarks.diagnoses import betting_exact_pg
from sb3_cvar import CappedPPO
from sb3_cvar.exact import capped_optimum, return_distribution
from sb3_cvar.exact.distribution import ReturnDistribution

ENV = "CappedBetting-v0"


@pytest.mark.parametrize("cap", [-3.0, 5.0, 25.0])
def test_the_capped_objective_is_the_enumerated_distributions_capped_mean(cap: float) -> None:
    # An independent computation: sb3_cvar.exact enumerates the policy's return distribution; its E[min(R, C)].
    tree = betting_exact_pg.outcome_tree(win_prob=0.8, n_rounds=3)
    assert [len(layer["obs"]) for layer in tree.layers][:2] == [1, 16]  # 9 bets: the no-bet node and 2 x 8 others
    agent = CappedPPO("MlpPolicy", gym.make(ENV, win_prob=0.8, n_rounds=3), seed=1, policy_kwargs={"net_arch": [16]})
    with th.no_grad():  # a policy far from uniform
        agent.policy.action_net.weight.mul_(300.0)
    value, entropy = betting_exact_pg.capped_objective(tree, agent.policy, cap)
    expected = return_distribution(ENV, agent, win_prob=0.8, n_rounds=3).capped_mean(cap)
    assert float(value) == pytest.approx(expected, rel=1e-5, abs=1e-5) and float(entropy) == 0.0


def test_the_gradient_ascends_the_objective_and_the_entropy_term_is_reach_weighted() -> None:
    tree = betting_exact_pg.outcome_tree(win_prob=0.8, n_rounds=2)
    agent = CappedPPO("MlpPolicy", gym.make(ENV, win_prob=0.8, n_rounds=2), seed=0, policy_kwargs={"net_arch": [16]})
    # At SB3's initialisation the policy is uniform over the 9 bets in every state. Round 1 is reached unless the
    # first bet was all-in (1 in 9) and lost (0.2): the episode ends at wealth 0.
    _, entropy = betting_exact_pg.capped_objective(tree, agent.policy, 4.0, entropy_weight=1.0)
    assert float(entropy) == pytest.approx(th.log(th.tensor(9.0)).item() * (1 + (1 - 0.2 / 9)), rel=1e-4)
    optimiser = th.optim.Adam(agent.policy.parameters(), lr=1e-2)
    before = float(betting_exact_pg.capped_objective(tree, agent.policy, 4.0)[0])
    for _ in range(20):
        value, _ = betting_exact_pg.capped_objective(tree, agent.policy, 4.0)
        optimiser.zero_grad()
        (-value).backward()
        optimiser.step()
    assert float(betting_exact_pg.capped_objective(tree, agent.policy, 4.0)[0]) > before + 0.1


def test_ascend_reports_each_evaluation() -> None:
    table = betting_exact_pg.ascend(0.8, "track", steps=20, every=10, net_arch={"pi": [16], "vf": [8]})
    assert table["step"].tolist() == [0, 10, 20] and table["cap"].iloc[0] == 0.0
    assert (table["capped_objective"] <= table["capped_optimum"] + 1e-6).all()
    assert betting_exact_pg.markdown(table)[-1].startswith("| 0.8 | track | 0 | 20 |")
    with pytest.raises(ValueError, match="cap_rule must be 'fixed', 'track' or 'ru'"):
        betting_exact_pg.ascend(0.8, "sometimes")


def test_the_ru_cap_step_climbs_the_rockafellar_uryasev_slope() -> None:
    returns = ReturnDistribution(np.array([-16.0, 0.0, 8.0, 24.0]), np.array([0.1, 0.05, 0.35, 0.5]))
    step = betting_exact_pg.ru_cap_step
    assert step(returns, 8.0, 2.0, 0.2) == pytest.approx(8.0 + 2.0 * (1 - 0.15 / 0.2))  # P(R < 8) = 0.15 < alpha: up
    assert step(returns, 0.0, 1.0, 0.2) == pytest.approx(0.5)  # P(R < 0) = 0.1; an atom at C is not below it
    assert step(returns, -20.0, 1.0, 0.2) == pytest.approx(-19.0)  # nothing below: slope 1
    assert step(returns, 24.0, 2.0, 0.2) == pytest.approx(24.0 - 3.0)  # P(R < 24) = 0.5 > alpha: down
    # The step's sign is that of the RU objective C - E[(C - R)+] / alpha's slope just below C (at C = VaR = 8 it
    # rises into C and falls after it: the rule pushes the cap past a policy's VaR, for the policy to follow).

    def ru(cap: float) -> float:
        return cap - float(np.dot(np.maximum(cap - returns.values, 0.0), returns.probs)) / 0.2

    assert ru(8.0) > ru(7.9) and ru(8.1) < ru(8.0) and ru(24.0) < ru(23.9)


def test_the_table_policy_starts_uniform_and_runs_through_ascend() -> None:
    # The table starts uniform: its E[min(R, C)] and CVaR are the uniform policy's, computed independently by
    # enumerating a function policy; ascend runs it through the same evaluations as the network.
    kwargs = {"win_prob": 0.8, "n_rounds": 3}
    tree = betting_exact_pg.outcome_tree(**kwargs)
    table = betting_exact_pg.TablePolicy(tree)
    assert len(table.rows) == sum(len(layer["obs"]) for layer in tree.layers)  # every node has its own observation
    uniform = return_distribution(ENV, lambda obs: np.full(9, 1 / 9), **kwargs).capped_mean(4.0)
    assert float(betting_exact_pg.capped_objective(tree, table, 4.0)[0]) == pytest.approx(uniform, rel=1e-5)
    run = betting_exact_pg.ascend(0.8, "track", steps=2, every=2, start_cap=5.0, policy="table")
    assert run["policy"].tolist() == ["table", "table"] and run["cap"].iloc[0] == 5.0
    assert run["cvar"].iloc[0] == pytest.approx(
        return_distribution(ENV, lambda obs: np.full(9, 1 / 9), win_prob=0.8).cvar(0.2)
    )
    with pytest.raises(ValueError, match="policy must be 'network' or 'table'"):
        betting_exact_pg.ascend(0.8, "fixed", policy="tabular")


def test_the_table_reaches_the_capped_optimum() -> None:
    # Three rounds, a fixed cap: Adam on the table's exact E[min(R, C)] reaches that cap's optimum (sb3_cvar.exact's
    # backward induction, an independent computation).
    kwargs = {"win_prob": 0.8, "n_rounds": 3}
    tree = betting_exact_pg.outcome_tree(**kwargs)
    table = betting_exact_pg.TablePolicy(tree)
    optimiser = th.optim.Adam(table.parameters(), lr=0.1)
    for _ in range(300):
        value, _ = betting_exact_pg.capped_objective(tree, table, 4.0)
        optimiser.zero_grad()
        (-value).backward()
        optimiser.step()
    best = capped_optimum(ENV, 4.0, **kwargs).capped_value
    assert float(value) == pytest.approx(best, abs=0.02)
    # The same E[min(R, C)] read through sb3_cvar.exact's enumeration of the table's policy (SB3's model interface).
    enumerated = return_distribution(ENV, SimpleNamespace(policy=table), **kwargs).capped_mean(4.0)
    assert enumerated == pytest.approx(float(value), abs=1e-4)
