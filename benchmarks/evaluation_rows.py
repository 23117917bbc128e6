"""The rows of the evaluation table (issue 26's targets): which shipped rows get fresh-seed blocks, and what a seed
must reach. Data only; ``benchmarks.evaluate`` runs and collects the blocks."""

from __future__ import annotations

from dataclasses import dataclass

from benchmarks.run_grid import Run

__all__ = ["EXACT_ENVS", "ROWS", "ZOO_EVAL_FREQ", "EvalRow"]

#: RL Zoo's default ``--eval-freq`` (``rl_zoo3/train.py``), used for rows with an exact solver.
ZOO_EVAL_FREQ = 25_000
#: Envs with an exact solver (``sb3_cvar.exact``): their blocks also score the final and best models exactly.
EXACT_ENVS = ("CappedBetting-v0", "CappedAutonomousVehicle-v0")

_REFERENCE_GUARD = (("penalty_steps", "32"), ("guard_prob", "0.05"), ("fixed_guard_cost", "64.0"))


@dataclass(frozen=True)
class EvalRow:
    """
    One row of the evaluation table: an (env, algorithm, env variant) the package ships, and what a seed must reach.

    :param name: The row's name on the command line and in the tables.
    :param env: Env id.
    :param algo: RL Zoo algorithm name (its YAML row in ``hyperparams/{algo}.yml`` is what is frozen).
    :param threshold: A seed succeeds when its last-10-update batch CVaR is at least this.
    :param criterion: The success criterion in words.
    :param target: The target on a block (issue 26), in words.
    :param env_kwargs: RL Zoo ``--env-kwargs`` of the variant.
    :param min_fraction: Fewest successes per seed of the block for the target.
    :param min_mean: Lowest mean of the block's last-10 values for the target (``None``: no mean target).
    :param min_cap: A minimum cap other than the YAML row's (``-params min_cap:X``, the grid's ``min_cap_<X>``
        variant: the paper's minimum-cap figures); ``None``: the row's own.
    """

    name: str
    env: str
    algo: str
    threshold: float
    criterion: str
    target: str
    env_kwargs: tuple[tuple[str, str], ...] = ()
    min_fraction: float = 0.0
    min_mean: float | None = None
    min_cap: float | None = None

    def run(self, seed: int) -> Run:
        """
        The grid run of one seed.

        :param seed: The seed.
        """
        return Run(self.env, self.algo, seed, min_cap=self.min_cap, env_kwargs=self.env_kwargs)

    @property
    def zoo_eval_freq(self) -> int:
        """RL Zoo's ``--eval-freq`` for the row's runs: its default where an exact solver scores ``best_model.zip``."""
        return ZOO_EVAL_FREQ if self.env in EXACT_ENVS else -1


def _rows(*rows: EvalRow) -> dict[str, EvalRow]:
    return {row.name: row for row in rows}


_WITHIN_4 = "within 10% of -4"
#: The rows of the evaluation table (issue 26's targets), Return Capping first, then the baselines its figures use.
ROWS: dict[str, EvalRow] = _rows(
    EvalRow("discrete_maze_masked", "CappedGuardedMazeDiscrete-v0", "maskable_capped_ppo", -4.4, _WITHIN_4, ">= 9/10",
            min_fraction=0.9),
    EvalRow("discrete_maze", "CappedGuardedMazeDiscrete-v0", "capped_ppo", -4.4, _WITHIN_4, ">= 8/10", min_fraction=0.8),
    EvalRow("vehicle_masked", "CappedAutonomousVehicle-v0", "maskable_capped_ppo", 26.0, ">= 26.0", ">= 9/10",
            min_fraction=0.9),
    EvalRow("maze_reference_guard_masked", "CappedGuardedMaze-v0", "maskable_capped_ppo", -20.0,
            "guard-avoiding (>= -20)", ">= 9/10, mean >= -8", _REFERENCE_GUARD, 0.9, -8.0),
    EvalRow("maze_paper_guard_masked", "CappedGuardedMaze-v0", "maskable_capped_ppo", -20.0, "guard-avoiding (>= -20)",
            ">= 9/10, mean above masked CVaR-PPO's", min_fraction=0.9),
    EvalRow("betting_088", "CappedBetting-v0", "capped_ppo", 17.0, ">= 17", "every seed >= 17, mean >= 20.5",
            (("win_prob", "0.88"),), 1.0, 20.5),
    EvalRow("betting", "CappedBetting-v0", "capped_ppo", 3.75, ">= 3.75", "mean >= 3.75", min_mean=3.75),
    EvalRow("lunar_lander", "CappedLunarLander-v0", "capped_ppo", 200.0, ">= 200", ">= 9/10, mean >= 240",
            (("fixed_reset_seed", "4"),), 0.9, 240.0),
    EvalRow("maze_paper_guard_masked_cvar_ppo", "CappedGuardedMaze-v0", "maskable_cvar_ppo", -20.0,
            "guard-avoiding (>= -20)", "comparison"),
    EvalRow("lunar_lander_cvar_ppo", "CappedLunarLander-v0", "cvar_ppo", 200.0, ">= 200", "comparison",
            (("fixed_reset_seed", "4"),)),
    EvalRow("lunar_lander_ppo", "CappedLunarLander-v0", "ppo", 200.0, ">= 200", "comparison", (("fixed_reset_seed", "4"),)),
    # The paper's minimum-cap figures (issue 28): each row's other two caps (the row's own is its main row above).
    EvalRow("discrete_maze_masked_min_cap_-4", "CappedGuardedMazeDiscrete-v0", "maskable_capped_ppo", -4.4, _WITHIN_4,
            "comparison", min_cap=-4.0),
    EvalRow("discrete_maze_masked_min_cap_-40", "CappedGuardedMazeDiscrete-v0", "maskable_capped_ppo", -4.4, _WITHIN_4,
            "comparison", min_cap=-40.0),
    EvalRow("vehicle_masked_min_cap_27", "CappedAutonomousVehicle-v0", "maskable_capped_ppo", 26.0, ">= 26.0",
            "comparison", min_cap=27.0),
    EvalRow("vehicle_masked_min_cap_6", "CappedAutonomousVehicle-v0", "maskable_capped_ppo", 26.0, ">= 26.0",
            "comparison", min_cap=6.0),
)  # fmt: skip
