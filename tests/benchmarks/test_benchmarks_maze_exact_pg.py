"""The discrete maze's exact-gradient diagnosis (benchmarks.diagnoses.maze_exact_pg): its outcome distribution against
closed forms and Monte Carlo episodes of the env, its gradient against finite differences, its cap rule."""

from __future__ import annotations

import itertools
import math
from statistics import NormalDist

import gymnasium as gym
import numpy as np
import pytest
import torch as th

from benchmarks.diagnoses import maze_exact_pg
from benchmarks.diagnoses.maze_exact_pg import (
    ALPHA,
    CAP_ETA,
    MIN_CAP,
    NetworkLogits,
    _report,
    ascend,
    capped_objective,
    maze_model,
    outcomes,
    route_shares,
    var_cvar,
)
from benchmarks.runner.run import policy_kwargs_of, yaml_entry
from sb3_cvar.common.capping import update_cap
from sb3_cvar.envs.guarded_maze_discrete import MOVES, GuardedMazeDiscreteEnv
from sb3_cvar.exact.guarded_maze import maze_routes

MODEL = maze_model()


def route_logits(route: list[tuple[int, int]], weight: float = 60.0) -> th.Tensor:
    """A table that follows ``route`` at every step (other moves have probability about e^-60)."""
    logits = th.zeros(MODEL.max_steps, len(MODEL.cells), len(MOVES), dtype=th.float64)
    for cell, nxt in itertools.pairwise(route):
        logits[:, MODEL.cells.index(cell), MOVES.index((nxt[0] - cell[0], nxt[1] - cell[1]))] = weight
    return logits


def test_the_guard_avoiding_route_returns_minus_four() -> None:
    safe, _ = maze_routes(GuardedMazeDiscreteEnv())
    out = outcomes(MODEL, route_logits(safe), masked=False)
    var, cvar = var_cvar(out, ALPHA)
    assert var == pytest.approx(-4.0, abs=1e-6)
    assert cvar == pytest.approx(-4.0, abs=1e-6)
    assert route_shares(out) == pytest.approx((1.0, 0.0, 0.0), abs=1e-9)
    assert float(capped_objective(out, -20.0)) == pytest.approx(-20.0)
    assert float(capped_objective(out, 0.0)) == pytest.approx(-4.0)


def test_the_guard_route_is_a_gaussian_around_four() -> None:
    _, short = maze_routes(GuardedMazeDiscreteEnv())
    out = outcomes(MODEL, route_logits(short), masked=True)
    var, cvar = var_cvar(out, ALPHA)
    z = NormalDist().inv_cdf(ALPHA)
    assert var == pytest.approx(4.0 + 30.0 * z, abs=1e-4)
    assert cvar == pytest.approx(4.0 - 30.0 * NormalDist().pdf(z) / ALPHA, abs=1e-4)
    assert route_shares(out) == pytest.approx((0.0, 1.0, 0.0), abs=1e-9)
    # E[min(X, 4)] of N(4, 30²) is 4 − 30 φ(0)
    assert float(capped_objective(out, 4.0)) == pytest.approx(4.0 - 30.0 * NormalDist().pdf(0.0), abs=1e-6)


@pytest.mark.parametrize("masked", [False, True])
def test_outcomes_match_episodes_of_the_env(masked: bool) -> None:
    rng = np.random.default_rng(3)
    logits = th.as_tensor(rng.normal(0.0, 1.0, (MODEL.max_steps, len(MODEL.cells), len(MOVES))))
    logits[:, :, 0] += 1.5  # lean right and down, toward both routes, so that episodes are short
    logits[:, :, 1] += 0.5
    out = outcomes(MODEL, logits, masked)
    assert float(out.prob.sum()) == pytest.approx(1.0, abs=1e-12)
    env = GuardedMazeDiscreteEnv()
    env.reset(seed=5)
    cap, returns, routes = -20.0, [], []
    for _ in range(3000):
        env.reset()
        total, t, done, entered = 0.0, 0, False, False
        while not done:
            cell = MODEL.cells.index(env.position)
            step_logits = logits[t, cell].clone()
            if masked:
                step_logits[~th.as_tensor(env.action_masks())] = -np.inf
            probs = th.softmax(step_logits, dim=-1).numpy()
            _, reward, done, _, info = env.step(int(rng.choice(len(MOVES), p=probs)))
            total, t, entered = total + reward, t + 1, entered or info["guard_noise"] != 0.0
        returns.append(total)
        routes.append("timeout" if not info["is_success"] else "guard" if entered else "safe")
    returns_array = np.array(returns)
    n = len(returns)
    for name, share in zip(("safe", "guard", "timeout"), route_shares(out), strict=True):
        rate = routes.count(name) / n
        assert rate == pytest.approx(share, abs=4 * np.sqrt(share * (1 - share) / n) + 1e-3), name
    expected_mean = float((out.prob.detach().numpy() * out.base).sum())
    assert returns_array.mean() == pytest.approx(expected_mean, abs=4 * returns_array.std() / np.sqrt(n))
    capped = np.minimum(returns_array, cap)
    assert capped.mean() == pytest.approx(float(capped_objective(out, cap)), abs=4 * capped.std() / np.sqrt(n))


@pytest.mark.parametrize("masked", [False, True])
def test_the_gradient_is_the_objectives(masked: bool) -> None:
    """Of ``E[min(R, C)] + β · entropy``, against finite differences (masked: no NaN from the invalid moves)."""
    rng = np.random.default_rng(0)
    logits = th.as_tensor(rng.normal(0.0, 1.0, (MODEL.max_steps, len(MODEL.cells), len(MOVES)))).requires_grad_(True)

    def objective(values: th.Tensor) -> th.Tensor:
        out = outcomes(MODEL, values, masked)
        return capped_objective(out, -30.0) + 0.7 * out.entropy

    objective(logits).backward()
    assert logits.grad is not None and bool(th.isfinite(logits.grad).all())
    for index in [(0, MODEL.start, 0), (3, MODEL.start + 1, 1), (5, MODEL.cells.index((6, 4)), 0)]:
        with th.no_grad():
            plus, minus = logits.clone(), logits.clone()
            plus[index] += 1e-5
            minus[index] -= 1e-5
            slope = (objective(plus) - objective(minus)) / 2e-5
        assert float(logits.grad[index]) == pytest.approx(float(slope), rel=1e-4, abs=1e-8)


def test_ascend_applies_the_cap_rule_to_the_exact_var_and_is_reported() -> None:
    frame = ascend(masked=True, steps_per_update=1, learning_rate=1e-2, updates=3, model=MODEL)
    assert frame["cap"].iloc[0] == MIN_CAP
    for before, after in itertools.pairwise(frame.itertuples()):
        assert after.cap == pytest.approx(update_cap(before.cap, before.var, CAP_ETA, MIN_CAP))
    assert (frame[["safe", "guard", "timeout"]].sum(axis=1)).to_numpy() == pytest.approx(np.ones(3))
    for column, value in (("entropy_steps", 100), ("entropy_updates", 3), ("entropy_coef", 0.0),
                          ("initial_cap", MIN_CAP), ("seed", 0), ("policy", "table"), ("learning_rate", 1e-2),
                          ("steps_per_update", 1), ("masked", True)):  # fmt: skip
        frame.insert(0, column, value)
    report = _report(frame)
    last = frame.iloc[-1]
    peak = frame["guard"].idxmax()
    assert (f"| yes | table | 1 | 0.01 | 3 | {last.cap:.2f} | {last['var']:.2f} | {last.cvar:.2f} | {last.safe:.3f} | "
            f"{last.guard:.3f} | {last.timeout:.3f} | {frame.guard[peak]:.3f} ({peak + 1}) |") in report  # fmt: skip


def test_the_entropy_is_the_expected_number_of_decisions_times_ln4_under_a_uniform_policy() -> None:
    out = outcomes(MODEL, th.zeros(MODEL.max_steps, len(MODEL.cells), len(MOVES)), masked=False)
    k_max = MODEL.max_steps + 1
    steps = np.where(out.reached, np.arange(out.base.size) // k_max + 1, MODEL.max_steps)
    assert float(out.entropy) == pytest.approx(math.log(4) * float((out.prob.detach().numpy() * steps).sum()))
    # Step t's entropy is ln 4 times the probability that the episode is still running at t.
    running = [float(out.prob.detach().numpy()[steps > t].sum()) for t in range(MODEL.max_steps)]
    assert out.step_entropy.detach().numpy() == pytest.approx(math.log(4) * np.array(running))
    safe, _ = maze_routes(GuardedMazeDiscreteEnv())
    assert float(outcomes(MODEL, route_logits(safe), masked=False).entropy) == pytest.approx(0.0, abs=1e-20)


def test_an_entropy_bonus_pays_for_every_step() -> None:
    """The bonus is the entropy summed over an episode's steps: a large one makes the policy time out more."""
    uniform = route_shares(outcomes(MODEL, th.zeros(MODEL.max_steps, len(MODEL.cells), len(MOVES)), masked=False))
    plain = ascend(masked=False, steps_per_update=5, learning_rate=1e-2, updates=1, model=MODEL)
    bonus = ascend(masked=False, steps_per_update=5, learning_rate=1e-2, updates=1, model=MODEL, entropy_coef=10.0)
    assert plain["timeout"].iloc[0] < uniform[2] - 0.01 < uniform[2] + 0.01 < bonus["timeout"].iloc[0]
    # In the first update only: the second update is Return Capping's alone, from where the first left the policy.
    first = ascend(masked=False, steps_per_update=5, learning_rate=1e-2, updates=2, model=MODEL, entropy_coef=10.0,
                   entropy_updates=1)  # fmt: skip
    assert first.iloc[0].to_dict() == bonus.iloc[0].to_dict()
    never = ascend(masked=False, steps_per_update=5, learning_rate=1e-2, updates=2, model=MODEL, entropy_coef=10.0,
                   entropy_updates=0)  # fmt: skip
    assert never.equals(ascend(masked=False, steps_per_update=5, learning_rate=1e-2, updates=2, model=MODEL))
    assert not first.iloc[1:].equals(never.iloc[1:])
    # On the first steps only: a bonus on none of them is no bonus; on the first 6, not the same as on all.
    none = ascend(masked=False, steps_per_update=5, learning_rate=1e-2, updates=1, model=MODEL, entropy_coef=10.0,
                  entropy_steps=0)  # fmt: skip
    assert none.equals(plain)
    six = ascend(masked=False, steps_per_update=5, learning_rate=1e-2, updates=1, model=MODEL, entropy_coef=10.0,
                 entropy_steps=6)  # fmt: skip
    assert six["timeout"].iloc[0] < bonus["timeout"].iloc[0] - 0.01


def test_the_network_sees_the_envs_observations_before_the_guard() -> None:
    network = NetworkLogits(MODEL, seed=0)
    with th.no_grad():
        probs = th.softmax(network(), dim=-1)
    safe, _ = maze_routes(GuardedMazeDiscreteEnv())
    env = gym.make("CappedGuardedMazeDiscrete-v0")
    obs, _ = env.reset(seed=0)
    for t, (cell, nxt) in enumerate(itertools.pairwise(safe)):
        index = MODEL.cells.index(cell)
        assert network.obs[t * len(MODEL.cells) + index].numpy() == pytest.approx(obs)
        with th.no_grad():
            expected = network.policy.get_distribution(th.as_tensor(obs)[None]).distribution.probs[0]
        assert probs[t, index].numpy() == pytest.approx(expected.numpy(), abs=1e-6)
        obs, *_ = env.step(MOVES.index((nxt[0] - cell[0], nxt[1] - cell[1])))
    env.close()


@pytest.mark.parametrize("masked", [False, True])
def test_the_network_is_the_rows_from_its_yaml(masked: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    """The network and Adam's eps come from the row's ``policy_kwargs``: a changed row changes the diagnosis."""
    algo = "maskable_capped_ppo" if masked else "capped_ppo"
    row = yaml_entry(algo, "CappedGuardedMazeDiscrete-v0")
    network = NetworkLogits(MODEL, seed=0, masked=masked)
    widths = [layer.out_features for layer in network.policy.mlp_extractor.policy_net if isinstance(layer, th.nn.Linear)]
    assert widths == policy_kwargs_of(row)["net_arch"]["pi"]
    assert network.adam_eps == policy_kwargs_of(row)["optimizer_kwargs"]["eps"]
    changed = {**row, "policy_kwargs": "dict(net_arch=dict(pi=[8], vf=[8]), activation_fn=nn.Tanh)"}
    monkeypatch.setattr(maze_exact_pg, "yaml_entry", lambda algo_, env: changed if algo_ == algo else row)
    small = NetworkLogits(MODEL, seed=0, masked=masked)
    assert [layer.out_features for layer in small.policy.mlp_extractor.policy_net if isinstance(layer, th.nn.Linear)] == [8]
    assert isinstance(small.policy.mlp_extractor.policy_net[1], th.nn.Tanh)
    assert small.adam_eps == 1e-8  # PyTorch's default when the row sets none


def test_policy_kwargs_of_evaluates_the_zoo_string() -> None:
    assert policy_kwargs_of({"policy_kwargs": "dict(net_arch=[4, 4], activation_fn=nn.ReLU)"}) == {
        "net_arch": [4, 4], "activation_fn": th.nn.ReLU}  # fmt: skip
    assert policy_kwargs_of({"policy_kwargs": {"net_arch": [3]}}) == {"net_arch": [3]}
    assert policy_kwargs_of({}) == {}


def test_ascend_rejects_an_unknown_policy() -> None:
    with pytest.raises(ValueError, match="policy must be 'table' or 'network'"):
        ascend(masked=False, steps_per_update=1, learning_rate=1e-2, updates=1, model=MODEL, policy="tabel")
