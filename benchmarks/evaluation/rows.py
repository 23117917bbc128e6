"""The rows of the evaluation table (issue 26's targets): which shipped rows get fresh-seed blocks, and what a seed
must reach. Data only; ``benchmarks.evaluation.blocks`` runs and collects the blocks."""

from __future__ import annotations

from dataclasses import dataclass, replace

from benchmarks.runner.run import Run

__all__ = ["BLOCK_SIZE", "EXACT_ENVS", "FIGURE_BLOCK_SIZE", "FIGURE_LINE", "ROWS", "ZOO_EVAL_FREQ", "EvalRow", "continued"]

#: Seeds of a block of a row with a target (issue 26), and the fewest of a line only a figure draws (issue 28).
BLOCK_SIZE = 10
#: Seeds below this are for selection (screens, studies); blocks start at multiples of it.
FIRST_BLOCK = 1000
FIGURE_BLOCK_SIZE = 5
#: The target of a row that only a figure draws.
FIGURE_LINE = "comparison"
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
    :param n_timesteps: The runs' own budget (RL Zoo's ``-n``); ``None``: the YAML row's ``n_timesteps``.
    :param start_from: A row whose run of the same seed this row's run starts from (its final model: continued, or
        mixed in by MIX; :class:`benchmarks.runner.run.Run`); it runs the same block, first.
    :param x_offset: Env steps to add to the row's curves in the paper's figures (the offset lines: the steps its
        ``start_from`` run took).
    :param above_row: A row whose latest block's mean this row's must exceed for the target (its own block).
    :param block_size: Seeds of the row's blocks: :data:`BLOCK_SIZE` for a row with a target, down to
        :data:`FIGURE_BLOCK_SIZE` for a line that only a figure draws (the paper's seeds where it states them).
    :param exact_min_seed: Where the env has an exact solver (:data:`EXACT_ENVS`), the lowest exact CVaR of a final
        policy (stochastic; the ``exact_cvar_final`` column) any seed of the block may have for the target
        (``None``: no such target).
    :param exact_min_mean: The lowest mean of the block's ``exact_cvar_final`` for the target (``None``: none).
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
    n_timesteps: int | None = None
    start_from: EvalRow | None = None
    x_offset: int = 0
    above_row: str | None = None
    block_size: int = BLOCK_SIZE
    exact_min_seed: float | None = None
    exact_min_mean: float | None = None

    def __post_init__(self) -> None:
        if self.block_size < self.least_block_size:
            raise ValueError(f"{self.name}: block_size must be >= {self.least_block_size} for target {self.target!r}, "
                             f"got {self.block_size}")  # fmt: skip
        if (self.exact_min_seed is not None or self.exact_min_mean is not None) and self.env not in EXACT_ENVS:
            raise ValueError(f"{self.name}: an exact target needs an env with an exact solver {EXACT_ENVS}, got {self.env}")

    @property
    def least_block_size(self) -> int:
        """The fewest seeds a block of this row may have: :data:`FIGURE_BLOCK_SIZE` for a figure's line, else
        :data:`BLOCK_SIZE`."""
        return FIGURE_BLOCK_SIZE if self.target == FIGURE_LINE else BLOCK_SIZE

    def run(self, seed: int) -> Run:
        """
        The grid run of one seed.

        :param seed: The seed.
        """
        source = None if self.start_from is None else self.start_from.run(seed)
        return Run(self.env, self.algo, seed, self.min_cap, self.env_kwargs, self.n_timesteps, source)

    @property
    def zoo_eval_freq(self) -> int:
        """RL Zoo's ``--eval-freq`` for the row's runs: its default where an exact solver scores ``best_model.zip``."""
        return ZOO_EVAL_FREQ if self.env in EXACT_ENVS else -1


def _rows(*rows: EvalRow) -> dict[str, EvalRow]:
    return {row.name: row for row in rows}


def _lines(main: EvalRow, size: int, *lines: tuple[str, str] | float) -> tuple[EvalRow, ...]:
    """
    A figure's other lines beside a main row: ``(suffix, algo)`` for a baseline on the main row's env and variant,
    a number for Return Capping at another minimum cap (``<main>_min_cap_<X>``); same criterion, ``size`` seeds.
    """
    made = []
    for line in lines:
        if isinstance(line, float):
            algo, min_cap, suffix = main.algo, line, f"min_cap_{line:g}"
        else:
            algo, min_cap, suffix = line[1], None, line[0]
        made.append(EvalRow(f"{main.name}_{suffix}", main.env, algo, main.threshold, main.criterion, FIGURE_LINE,
                            main.env_kwargs, min_cap=min_cap, block_size=size))  # fmt: skip
    return tuple(made)


def continued(main: EvalRow, algo: str, first_steps: int, then_steps: int) -> EvalRow:
    """
    ``main`` trained in two stages: ``algo``'s YAML row for ``first_steps`` (the row ``<main>_<stage>_<k>k``, a
    figure's line; ``<stage>`` is ``algo`` without ``maskable_``), then ``main``'s own for ``then_steps`` continuing its
    model (RL Zoo ``-i``): the row ``<main>_from_<stage>``, with ``main``'s criterion and target, drawn shifted by the
    first stage.

    :param main: The row trained in the second stage.
    :param algo: RL Zoo algorithm of the first stage.
    :param first_steps: Env steps of the first stage.
    :param then_steps: Env steps of the second.
    """
    stage = algo.removeprefix("maskable_")
    first = EvalRow(f"{main.name}_{stage}_{first_steps // 1000}k", main.env, algo, main.threshold, main.criterion,
                    FIGURE_LINE, main.env_kwargs, n_timesteps=first_steps)  # fmt: skip
    return replace(main, name=f"{main.name}_from_{stage}", n_timesteps=then_steps, start_from=first, x_offset=first_steps)


_WITHIN_4 = "within 10% of -4"
_LANDER = (("fixed_reset_seed", "4"),)
#: The betting rows' targets: issue 26's on the batch CVaR, and issue 44's on the exact CVaR of the final stochastic
#: policies (90% of the optimum, 6.8918 at p = 0.8 and 23.8834 at p = 0.88, in the mean).
_BETTING = EvalRow("betting", "CappedBetting-v0", "capped_ppo", 3.75, ">= 3.75",
                   "mean >= 3.75; exact: mean >= 6.2, every seed >= 5.5", min_mean=3.75, exact_min_seed=5.5,
                   exact_min_mean=6.2)  # fmt: skip
_VEHICLE = EvalRow("vehicle_masked", "CappedAutonomousVehicle-v0", "maskable_capped_ppo", 26.0, ">= 26.0", ">= 9/10",
                   min_fraction=0.9)  # fmt: skip
_MAZE = EvalRow("maze_paper_guard_masked", "CappedGuardedMaze-v0", "maskable_capped_ppo", -20.0, "guard-avoiding (>= -20)",
                ">= 9/10, mean >= -8, above masked CVaR-PPO's", min_fraction=0.9, min_mean=-8.0,
                above_row="maze_paper_guard_masked_cvar_ppo")  # fmt: skip
_DISCRETE = EvalRow("discrete_maze_masked", "CappedGuardedMazeDiscrete-v0", "maskable_capped_ppo", -4.4, _WITHIN_4,
                    ">= 9/10", min_fraction=0.9)  # fmt: skip
_LUNAR = EvalRow("lunar_lander", "CappedLunarLander-v0", "capped_ppo", 200.0, ">= 200", ">= 9/10, mean >= 240", _LANDER,
                 0.9, 240.0)  # fmt: skip
#: The risk-neutral policy of the paper's Lunar Lander lines: PPO for the 4e5 steps the paper says it needed
#: (Section 6); Return Capping (offset) continues it, MIX mixes it in.
_LANDER_PPO_400K = EvalRow("lunar_lander_ppo_400k", "CappedLunarLander-v0", "ppo", 200.0, ">= 200", FIGURE_LINE, _LANDER,
                           n_timesteps=400_000, block_size=FIGURE_BLOCK_SIZE)  # fmt: skip
_DISCRETE_NOMASK = EvalRow("discrete_maze", "CappedGuardedMazeDiscrete-v0", "capped_ppo", -4.4, _WITHIN_4, ">= 8/10",
                           min_fraction=0.8)  # fmt: skip
_MAZE_REFERENCE = EvalRow("maze_reference_guard_masked", "CappedGuardedMaze-v0", "maskable_capped_ppo", -20.0,
                          "guard-avoiding (>= -20)", ">= 9/10, mean >= -8", _REFERENCE_GUARD, 0.9, -8.0)  # fmt: skip
#: The mazes' rows after a CVaR-PPO first stage (its YAML row, RL Zoo ``-i``): CVaR-PPO does not commit to the guard
#: route early, where Return Capping from scratch sometimes does (study_findings.md). The budget is the row's own.
_DISCRETE_FROM_CVAR_PPO = continued(_DISCRETE_NOMASK, "cvar_ppo", 50_000, 50_000)
_REFERENCE_FROM_CVAR_PPO = continued(_MAZE_REFERENCE, "maskable_cvar_ppo", 400_000, 600_000)
_MAZE_FROM_CVAR_PPO = continued(_MAZE, "maskable_cvar_ppo", 400_000, 600_000)
#: The paper's own setting on the continuous maze (issue 41): unmasked (its env returns an all-ones mask), the shipped
#: capped_ppo row from scratch, one command: the paper's appendix row trained with the reference code's PPO update
#: (frozen after the anchor, benchmarks/anchor.py, and the screen reference_update_maze_unmasked on seeds 0-2).
_MAZE_UNMASKED = EvalRow("maze_paper_guard", "CappedGuardedMaze-v0", "capped_ppo", -20.0, "guard-avoiding (>= -20)",
                         ">= 9/10, mean >= -8, above unmasked CVaR-PPO's", min_fraction=0.9, min_mean=-8.0,
                         above_row="maze_paper_guard_cvar_ppo")  # fmt: skip
_REFERENCE_UNMASKED = EvalRow("maze_reference_guard", "CappedGuardedMaze-v0", "capped_ppo", -20.0,
                              "guard-avoiding (>= -20)", ">= 9/10, mean >= -8", _REFERENCE_GUARD, 0.9, -8.0)  # fmt: skip
#: The paper's seeds where it states them: 8 on the autonomous vehicle, 6 on the continuous maze (appendix).
_PAPER_SEEDS = {"CappedAutonomousVehicle-v0": 8, "CappedGuardedMaze-v0": 6}
_BASELINES = (("cvar_ppo", "cvar_ppo"), ("cvar_pg", "cvar_pg"), ("ppo", "ppo"))
_MASKED_BASELINES = (("cvar_ppo", "maskable_cvar_ppo"), ("cvar_pg", "maskable_cvar_pg"), ("ppo", "ppo_mask"))

#: The rows of the evaluation table: Return Capping's (issue 26's targets) first, then the lines the paper's figures
#: draw beside them (issue 28): baselines and the paper's other minimum caps.
ROWS: dict[str, EvalRow] = _rows(
    _DISCRETE,
    _DISCRETE_NOMASK,
    _DISCRETE_FROM_CVAR_PPO,
    _VEHICLE,
    _MAZE_REFERENCE,
    _REFERENCE_FROM_CVAR_PPO,
    _MAZE,
    _MAZE_FROM_CVAR_PPO,
    EvalRow("betting_088", "CappedBetting-v0", "capped_ppo", 17.0, ">= 17",
            "every seed >= 17, mean >= 20.5; exact: mean >= 21.5, every seed >= 20.5", (("win_prob", "0.88"),), 1.0,
            20.5, exact_min_seed=20.5, exact_min_mean=21.5),
    _BETTING,
    _LUNAR,
    EvalRow("maze_paper_guard_masked_cvar_ppo", "CappedGuardedMaze-v0", "maskable_cvar_ppo", -20.0,
            "guard-avoiding (>= -20)", FIGURE_LINE),
    _MAZE_UNMASKED,
    _REFERENCE_UNMASKED,
    EvalRow("maze_paper_guard_cvar_ppo", "CappedGuardedMaze-v0", "cvar_ppo", -20.0, "guard-avoiding (>= -20)",
            FIGURE_LINE),
    EvalRow("lunar_lander_cvar_ppo", "CappedLunarLander-v0", "cvar_ppo", 200.0, ">= 200", FIGURE_LINE, _LANDER),
    EvalRow("lunar_lander_ppo", "CappedLunarLander-v0", "ppo", 200.0, ">= 200", FIGURE_LINE, _LANDER),
    # The paper's minimum-cap figures: each row's other two caps (the row's own is its main row above).
    *_lines(_DISCRETE, BLOCK_SIZE, -4.0, -40.0),
    *_lines(_VEHICLE, BLOCK_SIZE, 27.0, 6.0),
    *_lines(_BETTING, FIGURE_BLOCK_SIZE, 16.0, -16.0),
    *_lines(_MAZE, _PAPER_SEEDS[_MAZE.env], -3.7, -54.0),
    *_lines(_LUNAR, FIGURE_BLOCK_SIZE, 270.0, -128.0),
    # The paper's baseline figures (the continuous maze's CVaR-PPO and Lunar Lander's CVaR-PPO and PPO are above).
    *_lines(_BETTING, FIGURE_BLOCK_SIZE, *_BASELINES),
    *_lines(_VEHICLE, _PAPER_SEEDS[_VEHICLE.env], *_MASKED_BASELINES),
    *_lines(_MAZE, _PAPER_SEEDS[_MAZE.env], *_MASKED_BASELINES[1:]),
    *_lines(_DISCRETE, FIGURE_BLOCK_SIZE, *_MASKED_BASELINES),
    _LANDER_PPO_400K,
    *(row.start_from for row in (_DISCRETE_FROM_CVAR_PPO, _MAZE_FROM_CVAR_PPO, _REFERENCE_FROM_CVAR_PPO)),
    EvalRow("lunar_lander_offset", "CappedLunarLander-v0", "capped_ppo", 200.0, ">= 200", FIGURE_LINE, _LANDER,
            n_timesteps=1_100_000, start_from=_LANDER_PPO_400K, x_offset=400_000, block_size=FIGURE_BLOCK_SIZE),
    EvalRow("lunar_lander_mix", "CappedLunarLander-v0", "mix_cvar_pg", 200.0, ">= 200", FIGURE_LINE, _LANDER,
            start_from=_LANDER_PPO_400K, block_size=FIGURE_BLOCK_SIZE),
)  # fmt: skip
