"""Return Capping's update with the exact gradient, no sampling, on the discrete Guarded Maze (issue 41's question).

The unmasked discrete maze's row ends on the guard route on 4 of the 10 seeds of its block 1000, the masked row on
1; the paper's code has no runnable unmasked discrete maze to run beside it. This asks whether the early commitment
is the method's or comes from the samples: with nothing estimated, does Return Capping, from a uniform policy and
the cap at the minimum cap (the row's −90), reach the guard-avoiding route (−4, the optimal CVaR_0.2)?

The maze is small enough to enumerate. A policy here is a table of logits per (cell, step): free parameters, all 0
at the start (uniform), or the rows' policy network evaluated at each (cell, step) (:class:`NetworkLogits`). Before
its first entry onto the guard an episode's running return is −(steps taken), so (cell, step) is exactly what the
rows' policies observe there (cell one-hot and Σr); after it the policy here does not see the noise the guard paid
(the rows' policies do), which only matters after the route is chosen. Under such a policy an episode's outcome is
(the step it ends at, whether it reached the goal, how many times it entered the guard, k); given those the return
is ``base + guard_std · √k · Z`` with ``Z ~ N(0, 1)``. :func:`outcomes` computes the probability of every outcome by
a forward pass over (cell, k) in torch, so that ``E[min(R, C)]`` (:func:`capped_objective`, in closed form per
outcome) has the exact policy gradient of the capped objective, and :func:`var_cvar` gives the exact VaR_α and
CVaR_α of the policy.

:func:`ascend` is Return Capping without samples: ``steps_per_update`` Adam steps on ``E[min(R, C)]`` at a fixed cap
(the table at Adam's 1e-2, as ``betting_exact_pg``'s; the network at the rows' 1e-3 and ε 1e-5), then the package's
cap rule (:func:`sb3_cvar.common.capping.update_cap`, η 0.2, the cap at least −90) with the exact VaR_0.2, for as
many updates as the row has (100k steps / 1,000 per update). Masked, moves into a wall are never taken (the logits
of invalid moves are −∞), as in ``maskable_capped_ppo``'s row. With ``entropy_coef`` β the ascent is on
``E[min(R, C)] + β · E[Σ_t H(π(·|s_t))]``, the policy's entropy summed over an episode's steps (as PPO's entropy
bonus is per step): does a policy kept spread find the guard-avoiding route? That bonus also pays for longer
episodes, and the guard-avoiding route is the longer one (14 steps against 6); with ``entropy_steps`` only the first
steps count, which an episode takes by either route.

    python -m benchmarks.diagnoses.maze_exact_pg --update-results     # writes results/maze_exact_pg.md
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import pandas as pd
import torch as th
from scipy.stats import norm
from torch import nn

from benchmarks.paths import RESULTS_DIR
from benchmarks.runner.run import policy_kwargs_of, yaml_entry
from sb3_cvar import CappedPPO
from sb3_cvar.common.capping import update_cap
from sb3_cvar.envs.guarded_maze_discrete import DEFAULT_RETURN_SCALE, MOVES, GuardedMazeDiscreteEnv

__all__ = [
    "MazeModel",
    "NetworkLogits",
    "Outcomes",
    "ascend",
    "capped_objective",
    "main",
    "maze_model",
    "outcomes",
    "var_cvar",
]

ALPHA = 0.2
MIN_CAP = -90.0
CAP_ETA = 0.2
UPDATES = 100
#: The maze's horizon.
MAX_STEPS = GuardedMazeDiscreteEnv().max_steps
#: The entropy bonuses tried on the network (raw return units per nat and step; an episode's entropy is at most
#: ln 4 = 1.39 per step): does keeping the policy spread carry the network past the guard route?
ENTROPY_COEFS = (0.1, 0.3, 1.0)
#: (masked, seed, β, updates, steps) of the runs with the bonus in the first updates only, then Return Capping's
#: objective alone; the last four count only the first 6 steps' entropy (the guard route's length, which the safe route
#: also takes): a bonus that does not pay for longer episodes.
ENTROPY_ANNEALED = ((False, 0, 0.1, 20, MAX_STEPS), (False, 0, 0.1, 50, MAX_STEPS), (False, 1, 0.1, 20, MAX_STEPS),
                    (True, 0, 0.1, 20, MAX_STEPS), (False, 0, 0.03, 20, MAX_STEPS), (False, 0, 0.1, 20, 6),
                    (False, 0, 0.03, 20, 6), (False, 1, 0.1, 20, 6), (True, 0, 0.1, 20, 6))  # fmt: skip
#: The runs of ``--update-results``: (masked, Adam steps per update, learning rate, policy, seed, the cap it starts
#: from, the entropy bonus β). Two start the network's cap where the safe route scores more than the guard route (0),
#: and above the guard route's mean (16, as the continuous maze's rows). The exact ascent has no trust region (PPO's
#: clipping keeps each of the rows' updates near its rollout's policy): two take steps a tenth the size. The last add
#: an entropy bonus (for every update, the last element; or for the first ones).
RUNS = tuple((*run, UPDATES, MAX_STEPS) for run in (
    (False, 20, 1e-2, "table", 0, MIN_CAP, 0.0), (True, 20, 1e-2, "table", 0, MIN_CAP, 0.0),
    (False, 20, 1e-3, "network", 0, MIN_CAP, 0.0), (True, 20, 1e-3, "network", 0, MIN_CAP, 0.0),
    (False, 20, 1e-3, "network", 1, MIN_CAP, 0.0), (False, 20, 1e-3, "network", 0, 0.0, 0.0),
    (False, 20, 1e-3, "network", 0, 16.0, 0.0), (False, 20, 1e-4, "network", 0, MIN_CAP, 0.0),
    (True, 20, 1e-4, "network", 0, MIN_CAP, 0.0),
    *((False, 20, 1e-3, "network", 0, MIN_CAP, beta) for beta in ENTROPY_COEFS),
)) + tuple((masked, 20, 1e-3, "network", seed, MIN_CAP, beta, until, steps)
        for masked, seed, beta, until, steps in ENTROPY_ANNEALED)  # fmt: skip
RESULTS_CSV = "maze_exact_pg.csv"
ENV_ID = "CappedGuardedMazeDiscrete-v0"
KEYS = (
    "masked",
    "steps_per_update",
    "learning_rate",
    "policy",
    "seed",
    "initial_cap",
    "entropy_coef",
    "entropy_updates",
    "entropy_steps",
)


@dataclass(frozen=True)
class MazeModel:
    """
    The discrete maze's moves over its free cells as matrices, and the layout of its episodes' outcomes.

    The moves are indexed by (cell, action) flattened; a move into a wall leaves the agent in its cell. The outcomes
    (:func:`outcomes`) are reaching the goal at steps 1..max_steps, then timing out, each with k = 0..max_steps guard
    entries.

    :param cells: The free cells, ``(row, col)``.
    :param start: Index of the start cell.
    :param stay: ``[cell, move]``: 1 where a move that does not end the episode or enter a guard leads to the cell.
    :param enter: ``[cell, move]``: 1 where a move that enters a guard cell leads to the cell.
    :param to_goal: ``[move]``: 1 where the move reaches the goal (the goal is not a guard cell).
    :param valid: ``[cell, action]``: ``True`` where the move is not into a wall (the env's action mask).
    :param max_steps: The horizon.
    :param base: Each outcome's return without the guard noise.
    :param entries: Each outcome's number of guard entries, k.
    :param reached: Whether each outcome reached the goal.
    :param guard_std: The guard noise's standard deviation per entry.
    """

    cells: tuple[tuple[int, int], ...]
    start: int
    stay: th.Tensor
    enter: th.Tensor
    to_goal: th.Tensor
    valid: th.Tensor
    max_steps: int
    base: np.ndarray
    entries: np.ndarray
    reached: np.ndarray
    guard_std: float


def maze_model(env: GuardedMazeDiscreteEnv | None = None) -> MazeModel:
    """
    :param env: The core env (``None``: the paper's, the env's defaults).
    :return: Its :class:`MazeModel`.
    """
    env = env if env is not None else GuardedMazeDiscreteEnv()
    cells = tuple((r, c) for r in range(env.n_rows) for c in range(env.n_cols) if env.is_free(r, c))
    index = {cell: i for i, cell in enumerate(cells)}
    target, entry, reaches, valid = [], [], [], []
    for r, c in cells:
        for dr, dc in MOVES:
            moved = env.is_free(r + dr, c + dc)
            nxt = (r + dr, c + dc) if moved else (r, c)
            target.append(index[nxt])
            entry.append(int(moved and nxt in env.guards))
            reaches.append(nxt == env.goal)
            valid.append(moved)
    n_moves = len(target)
    matrices = {name: th.zeros(len(cells), n_moves, dtype=th.float64) for name in ("stay", "enter")}
    for move, (cell, enters, ends) in enumerate(zip(target, entry, reaches, strict=True)):
        if not ends:
            matrices["enter" if enters else "stay"][cell, move] = 1.0
    cumulative = np.cumsum([env.step_reward(t) for t in range(1, env.max_steps + 1)])
    k_max = env.max_steps + 1  # at most one entry per step
    base = np.concatenate([np.repeat(env.goal_reward + cumulative, k_max), np.full(k_max, cumulative[-1])])
    reached = np.arange(base.size) < env.max_steps * k_max
    return MazeModel(cells, index[env.start], matrices["stay"], matrices["enter"], th.tensor(reaches, dtype=th.float64),
                     th.tensor(valid).reshape(len(cells), len(MOVES)), env.max_steps, base,
                     np.tile(np.arange(k_max), env.max_steps + 1), reached, env.guard_std)  # fmt: skip


@dataclass(frozen=True)
class Outcomes:
    """
    Every outcome of an episode under a policy: probability, base return and guard entries.

    An outcome's return is ``base + guard_std · √k · Z``, ``Z ~ N(0, 1)``.

    :param prob: Probability of each outcome (a tensor, differentiable in the policy's logits).
    :param base: Its return without the guard noise.
    :param entries: Its number of guard entries, k.
    :param reached: Whether it reached the goal.
    :param guard_std: The noise's standard deviation per entry.
    :param step_entropy: ``[max_steps]``: at each step t, the expected entropy (nats) of the policy at the cell an
        episode is in, 0 for an episode that has ended (a tensor, differentiable in the logits).
    """

    prob: th.Tensor
    base: np.ndarray
    entries: np.ndarray
    reached: np.ndarray
    guard_std: float
    step_entropy: th.Tensor

    @property
    def entropy(self) -> th.Tensor:
        """The expected sum of the policy's entropy over an episode's steps."""
        return self.step_entropy.sum()

    @property
    def scale(self) -> np.ndarray:
        """The standard deviation of each outcome's return."""
        return self.guard_std * np.sqrt(self.entries)


def outcomes(model: MazeModel, logits: th.Tensor, masked: bool) -> Outcomes:
    """
    The exact outcome distribution of the policy ``softmax(logits[t, cell])``, by a forward pass over (cell, k).

    :param model: The maze.
    :param logits: ``[max_steps, n_cells, 4]``: the policy's logits at each step (0-based) and cell.
    :param masked: Moves into a wall have probability 0 (the env's action mask).
    :return: The :class:`Outcomes`: reaching the goal at each step with each k, and timing out with each k.
    """
    mass = th.zeros(len(model.cells), model.max_steps + 1, dtype=th.float64)  # [cell, k], the running episodes
    mass[model.start, 0] = 1.0
    probs, entropy = [], []
    for t in range(model.max_steps):
        step_logits = logits[t].double()
        if masked:
            step_logits = step_logits.masked_fill(~model.valid, -math.inf)
        policy = th.softmax(step_logits, dim=-1)  # [cell, action]
        log_policy = th.log_softmax(step_logits, dim=-1)
        if masked:  # 0 · log 0 is 0; the masked fill also keeps the gradient of the −∞ entries at 0, not NaN
            log_policy = log_policy.masked_fill(~model.valid, 0.0)
        entropy.append(-(mass.sum(dim=1) * (policy * log_policy).sum(dim=1)).sum())
        flow = (mass[:, None, :] * policy[:, :, None]).reshape(-1, mass.shape[1])  # [move, k]
        probs.append(model.to_goal @ flow)  # reached at step t + 1, per k
        entered = model.enter @ flow
        mass = model.stay @ flow + th.cat([th.zeros_like(entered[:, :1]), entered[:, :-1]], dim=1)
    probs.append(mass.sum(dim=0))  # timed out
    return Outcomes(th.cat(probs), model.base, model.entries, model.reached, model.guard_std, th.stack(entropy))


def _shortfall(level: float, base: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """``E[(level − X)^+]`` for ``X ~ N(base, scale²)`` (a point mass where ``scale`` is 0)."""
    gap = level - base
    safe = np.where(scale > 0, scale, 1.0)
    gaussian = gap * norm.cdf(gap / safe) + safe * norm.pdf(gap / safe)
    return np.where(scale > 0, gaussian, np.maximum(gap, 0.0))


def capped_objective(out: Outcomes, cap: float) -> th.Tensor:
    """
    ``E[min(R, C)]`` of the outcomes: ``min(X, C) = C − (C − X)^+``, in closed form per outcome.

    :param out: The policy's outcomes.
    :param cap: The cap C.
    :return: A scalar tensor, differentiable in the policy's logits.
    """
    per_outcome = cap - _shortfall(cap, out.base, out.scale)
    return (out.prob * th.as_tensor(per_outcome)).sum()


def var_cvar(out: Outcomes, alpha: float) -> tuple[float, float]:
    """
    The exact VaR_α (the lower α-quantile, by bisection on the mixture's CDF) and CVaR_α of the outcomes.

    CVaR_α = VaR_α − E[(VaR_α − R)^+] / α (Rockafellar and Uryasev, 2000), which holds with atoms too.

    :param out: The policy's outcomes.
    :param alpha: The level in ``(0, 1]``.
    :return: ``(VaR_α, CVaR_α)``.
    """
    prob = out.prob.detach().numpy()
    scale = out.scale

    def cdf(x: float) -> float:
        safe = np.where(scale > 0, scale, 1.0)
        below = np.where(scale > 0, norm.cdf((x - out.base) / safe), (out.base <= x).astype(float))
        return float((prob * below).sum())

    spread = 10.0 * float(scale.max(initial=0.0)) + 1.0
    low, high = float(out.base.min()) - spread, float(out.base.max()) + spread
    for _ in range(80):
        middle = 0.5 * (low + high)
        low, high = (low, middle) if cdf(middle) >= alpha else (middle, high)
    var = high
    return var, var - float((prob * _shortfall(var, out.base, scale)).sum()) / alpha


def route_shares(out: Outcomes) -> tuple[float, float, float]:
    """:return: The probability of reaching the goal without entering the guard, of reaching it through the guard,
    and of timing out."""
    prob = out.prob.detach().numpy()
    safe = float(prob[out.reached & (out.entries == 0)].sum())
    guard = float(prob[out.reached & (out.entries > 0)].sum())
    return safe, guard, float(prob[~out.reached].sum())


class NetworkLogits(nn.Module):
    """
    The discrete-maze row's policy network (``MlpPolicy`` with the ``policy_kwargs`` of its YAML row in
    ``hyperparams/``, seeded) as a ``[max_steps, n_cells, 4]`` table of logits: at step t and cell c it sees the env's
    observation there before any guard entry (the cell's one-hot and Σr = the sum of the first t step rewards, times
    the env's return scale).

    :param model: The maze.
    :param seed: The network's seed.
    :param masked: Whose row: ``maskable_capped_ppo``'s (``True``) or ``capped_ppo``'s.
    """

    def __init__(self, model: MazeModel, seed: int, masked: bool = False) -> None:
        super().__init__()
        policy_kwargs = policy_kwargs_of(yaml_entry("maskable_capped_ppo" if masked else "capped_ppo", ENV_ID))
        #: Adam's ε of the row (its ``optimizer_kwargs``), for :func:`ascend`'s optimiser.
        self.adam_eps = float(policy_kwargs.pop("optimizer_kwargs", {}).get("eps", 1e-8))
        env = gym.make(ENV_ID)
        agent = CappedPPO("MlpPolicy", env, cvar_alpha=ALPHA, seed=seed, device="cpu", policy_kwargs=policy_kwargs)
        core = env.unwrapped
        assert isinstance(core, GuardedMazeDiscreteEnv)
        self.policy = agent.policy
        env.close()
        running = np.cumsum([0.0] + [core.step_reward(t) for t in range(1, model.max_steps)]) * DEFAULT_RETURN_SCALE
        obs = np.zeros((model.max_steps, len(model.cells), core.n_rows * core.n_cols + 1), dtype=np.float32)
        for i, (r, c) in enumerate(model.cells):
            obs[:, i, r * core.n_cols + c] = 1.0
        obs[:, :, -1] = running[:, None]
        self.register_buffer("obs", th.as_tensor(obs.reshape(-1, obs.shape[-1])))
        self.shape = (model.max_steps, len(model.cells), len(MOVES))

    def forward(self) -> th.Tensor:
        """:return: The logits, ``[max_steps, n_cells, 4]``."""
        features = self.policy.extract_features(self.obs, self.policy.pi_features_extractor)
        latent = self.policy.mlp_extractor.forward_actor(features)
        return self.policy.action_net(latent).reshape(self.shape)


def ascend(masked: bool, steps_per_update: int, learning_rate: float, updates: int = UPDATES,
           model: MazeModel | None = None, policy: str = "table", seed: int = 0,
           initial_cap: float = MIN_CAP, entropy_coef: float = 0.0,
           entropy_updates: int | None = None, entropy_steps: int | None = None) -> pd.DataFrame:  # fmt: skip
    """
    Return Capping with exact gradients from a uniform table (or the rows' network) and the cap at the minimum cap.

    :param masked: Moves into walls are never taken.
    :param steps_per_update: Adam steps on ``E[min(R, C)]`` at each cap.
    :param learning_rate: Adam's learning rate.
    :param updates: Cap updates.
    :param model: The maze (``None``: the paper's).
    :param policy: ``"table"`` (logits per (cell, step), all 0 at the start) or ``"network"``
        (:class:`NetworkLogits`; Adam's ε the row's).
    :param seed: The network's seed (unused by the table).
    :param initial_cap: The cap of the first update (the rows': the minimum cap).
    :param entropy_coef: β of an entropy bonus: the ascent is on ``E[min(R, C)] + β · E[Σ_t H(π(·|s_t))]`` (raw
        return units per nat; 0: Return Capping's objective alone).
    :param entropy_updates: The bonus is in the first this many updates, then off (``None``: in all of them).
    :param entropy_steps: The bonus counts the entropy of an episode's first this many steps only (``None``: of all
        of them). A bonus on every step pays for longer episodes; one on the first steps, which every episode that
        reaches the goal by either route takes, does not.
    :return: One row per update (after its policy steps and before its cap update): the cap, the exact VaR and CVaR
        of the policy, ``E[min(R, C)]`` and the route shares.
    """
    model = model if model is not None else maze_model()
    if policy == "table":
        table = th.zeros(model.max_steps, len(model.cells), len(MOVES), dtype=th.float64, requires_grad=True)
        logits_of = lambda: table  # noqa: E731
        optimiser = th.optim.Adam([table], lr=learning_rate)
    elif policy == "network":
        network = NetworkLogits(model, seed, masked)
        logits_of = network
        optimiser = th.optim.Adam(network.parameters(), lr=learning_rate, eps=network.adam_eps)
    else:
        raise ValueError(f"policy must be 'table' or 'network', got {policy!r}")
    cap, rows = float(initial_cap), []
    for update in range(updates):
        beta = entropy_coef if entropy_updates is None or update < entropy_updates else 0.0
        for _ in range(steps_per_update):
            optimiser.zero_grad()
            out = outcomes(model, logits_of(), masked)
            (-(capped_objective(out, cap) + beta * out.step_entropy[:entropy_steps].sum())).backward()
            optimiser.step()
        with th.no_grad():
            out = outcomes(model, logits_of(), masked)
            var, cvar = var_cvar(out, ALPHA)
            safe, guard, timeout = route_shares(out)
            rows.append({"update": update + 1, "cap": cap, "var": var, "cvar": cvar,
                         "capped": float(capped_objective(out, cap)), "safe": safe, "guard": guard,
                         "timeout": timeout})  # fmt: skip
        cap = update_cap(cap, var, CAP_ETA, MIN_CAP)
    return pd.DataFrame(rows)


def _report(frame: pd.DataFrame) -> str:
    lines = [
        "# The discrete maze: Return Capping with the exact gradient",
        "",
        "Generated by `python -m benchmarks.diagnoses.maze_exact_pg --update-results` from `maze_exact_pg.csv` "
        "(the module's docstring says what is computed). *Table*: logits per (cell, step), uniform at the start; "
        "*network*: the rows' policy network and initialisation (seeded), on the observations before any guard "
        f"entry. The cap from {MIN_CAP:g} by the package's rule (η {CAP_ETA}) with the exact VaR_{ALPHA}; "
        f"{UPDATES} updates, as the rows' 100k steps of 1,000. *Safe*, *guard*, *timeout*: the policy's probability "
        "of reaching the goal without entering the guard, through it, and of timing out; *peak guard*: the largest "
        "guard share over the run and the update it was reached at. The optimum is −4 (the guard-avoiding route; "
        "the 6-step route through the guard has a CVaR_0.2 of about −38). *Entropy β*: the ascent is on "
        "E[min(R, C)] + β · E[Σ_t H(π(·|s_t))] (raw return units per nat and step), the sum over the first steps only "
        "where the row says so.",
        "",
        "| masked | policy (seed) | Adam steps per update | learning rate | update | cap | exact VaR | exact CVaR | "
        "safe | guard | timeout | peak guard |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for key, run in frame.groupby(list(KEYS), sort=False):
        masked, steps, lr, policy, seed, initial_cap, entropy_coef, entropy_updates, entropy_steps = key
        run = run.sort_values("update")
        peak = run.loc[run["guard"].idxmax()]
        shown = f"{policy}" if policy == "table" else f"{policy} ({seed})"
        shown += "" if initial_cap == MIN_CAP else f", cap from {initial_cap:g}"
        shown += f", entropy β {entropy_coef:g}" if entropy_coef else ""
        shown += f" for {entropy_updates} updates" if entropy_coef and entropy_updates < len(run) else ""
        shown += f", on the first {entropy_steps} steps" if entropy_coef and entropy_steps < MAX_STEPS else ""
        for update in (1, 2, 5, 10, 20, 50, len(run)):
            if update > len(run):
                continue
            row = run.iloc[update - 1]
            lines.append(f"| {'yes' if masked else 'no'} | {shown} | {steps} | {lr:g} | {update} | {row.cap:.2f} | "
                         f"{row['var']:.2f} | {row.cvar:.2f} | {row.safe:.3f} | {row.guard:.3f} | "
                         f"{row.timeout:.3f} | {peak.guard:.3f} ({int(peak['update'])}) |")  # fmt: skip
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    """
    Run the ascents and print (or write) the report.

    With ``--update-results`` every finished run is appended to ``results/maze_exact_pg.csv`` as it ends, and runs
    already there are not run again (a stopped run resumes).

    :param argv: Command-line arguments (``None``: ``sys.argv[1:]``).
    :return: Exit code.
    """
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--update-results", action="store_true", help="write results/maze_exact_pg.{csv,md}")
    parser.add_argument("--updates", type=int, default=UPDATES, help="cap updates per run")
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    model = maze_model()
    path = RESULTS_DIR / RESULTS_CSV
    frame = pd.read_csv(path) if args.update_results and path.is_file() else pd.DataFrame(columns=[*KEYS, "update"])
    done = {tuple(key) for key in frame[list(KEYS)].drop_duplicates().itertuples(index=False)}
    for key in RUNS:
        if key in done:
            continue
        masked, steps, lr, policy, seed, initial_cap, entropy_coef, entropy_updates, entropy_steps = key
        run = ascend(masked, steps, lr, args.updates, model, policy, seed, initial_cap, entropy_coef, entropy_updates,
                     entropy_steps)  # fmt: skip
        run = pd.concat([pd.DataFrame([dict(zip(KEYS, key, strict=True))] * len(run)), run], axis=1)
        frame = run if frame.empty else pd.concat([frame, run], ignore_index=True)
        print(run.iloc[-1].to_dict(), file=sys.stderr, flush=True)
        if args.update_results:
            frame.to_csv(path, index=False)
    text = _report(frame)
    if args.update_results:
        (RESULTS_DIR / "maze_exact_pg.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
