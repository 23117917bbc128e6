"""The paper's result figures as data (Mead et al. 2025, Section 6 and Appendix): each panel's lines, as evaluation
rows (``benchmarks.evaluation.rows``), what the paper says of them, and that finding as a test on the blocks.

``benchmarks.evaluation.paper_figures`` draws them and computes each agreement sentence. The paper's final values per line are
the ones read from its figures (``benchmarks.analysis.summary.PAPER_REFERENCE``), where it has them.
"""

from __future__ import annotations

from dataclasses import dataclass

from benchmarks.analysis.summary import PAPER_REFERENCE
from benchmarks.evaluation.rows import ROWS
from benchmarks.runner.run import MIN_CAPS

__all__ = ["CLAIMS", "FIGURES", "Line", "PaperFigure"]

#: What the paper says of a figure's lines, as a test on the blocks (:func:`benchmarks.evaluation.paper_figures.agreement`):
#: ``lowest_best`` (the lower the minimum cap, the higher the mean), ``highest_best`` (the highest cap's mean is the
#: highest), ``lowest_worst`` (the lowest cap's mean is the lowest), ``insensitive`` (every pair of 95% intervals of
#: the means overlaps), ``first_best`` (the first line's mean is above every other's), ``first_faster`` (the first
#: line's mean curve reaches its row's criterion in fewer env steps than every other's).
CLAIMS = ("lowest_best", "highest_best", "lowest_worst", "insensitive", "first_best", "first_faster")
#: The algorithm a line's row runs, as the paper's figure names it (masked variants are this package's).
_PAPER_ALGO = {"maskable_capped_ppo": "capped_ppo", "maskable_cvar_ppo": "cvar_ppo", "maskable_cvar_pg": "cvar_pg",
               "ppo_mask": "ppo"}  # fmt: skip


@dataclass(frozen=True)
class Line:
    """
    One line of a panel.

    :param row: The evaluation row that draws it (its latest block).
    :param label: The line's label.
    :param min_cap: Its minimum cap (the minimum-cap figures; ``None`` elsewhere).
    """

    row: str
    label: str
    min_cap: float | None = None

    @property
    def paper(self) -> float | None:
        """The paper's final value for the line, read from its figure (``None``: not read, or not a baseline line)."""
        row = ROWS[self.row]
        if self.min_cap is not None or row.start_from is not None or row.min_cap is not None:
            return None
        return PAPER_REFERENCE.get((row.env, _PAPER_ALGO.get(row.algo, row.algo)))


@dataclass(frozen=True)
class PaperFigure:
    """
    One of the paper's panels.

    :param name: File stem of the PNG (``results/<name>.png``).
    :param title: The panel's title.
    :param lines: Its lines, in the paper's order.
    :param paper: What the paper's panel shows, from its text.
    :param claim: The paper's finding as a test on the lines (one of :data:`CLAIMS`).
    :param claim_rows: The rows the claim is about (empty: every line).
    :param exclude_below: Leave out of the panel and its claim the seeds whose last-10 value is below this (the
        paper's main autonomous-vehicle panel drops the runs that never reach the goal); the table still lists them.
    """

    name: str
    title: str
    lines: tuple[Line, ...]
    paper: str
    claim: str
    claim_rows: tuple[str, ...] = ()
    exclude_below: float | None = None

    def __post_init__(self) -> None:
        if self.claim not in CLAIMS:
            raise ValueError(f"claim must be one of {CLAIMS}, got {self.claim!r}")
        unknown = [row for row in (*(line.row for line in self.lines), *self.claim_rows) if row not in ROWS]
        if unknown:
            raise ValueError(f"{self.name}: rows {unknown} are not evaluation rows")


def _baselines(main: str, label: str, masked: bool = True) -> tuple[Line, ...]:
    mark = ", masked" if masked else ""
    return (Line(main, label), Line(f"{main}_cvar_ppo", f"CVaR-PPO{mark}"), Line(f"{main}_cvar_pg", f"CVaR-PG{mark}"),
            Line(f"{main}_ppo", f"Expected value (PPO){mark}"))  # fmt: skip


def _min_caps(main: str, conservative: str) -> tuple[Line, ...]:
    """
    Return Capping's three lines at the paper's minimum caps (``run_grid.MIN_CAPS``), lowest first: the main row at
    its own cap, ``<main>_min_cap_<X>`` at the others.

    :param main: The main evaluation row.
    :param conservative: What the lowest cap is.
    """
    optimal, expected, lowest = MIN_CAPS[ROWS[main].env]
    return tuple(
        Line(f"{main}_min_cap_{cap:g}" if f"{main}_min_cap_{cap:g}" in ROWS else main, f"C^M = {cap:g} ({what})", cap)
        for cap, what in ((lowest, conservative), (expected, "CVaR of the expected-value policy"),
                          (optimal, "VaR of the CVaR-optimal policy"))
    )  # fmt: skip


_VEHICLE_LINES = _baselines("vehicle_masked", "Return Capping, masked (C^M = -256)")
_VEHICLE_PAPER = ("CVaR-PPO performs very similarly to Return Capping, CVaR-PG takes significantly longer to converge; "
                  "two of CVaR-PPO's eight seeds never reached the goal")  # fmt: skip

_MAZE_LINES = _baselines("maze_paper_guard_masked", "Return Capping, masked (C^M = -151)")

FIGURES: tuple[PaperFigure, ...] = (
    PaperFigure(
        "paper_betting_baselines", "Betting Game: baselines", _baselines("betting", "Return Capping (C^M = 0)", False),
        "neither CVaR-PPO nor CVaR-PG matches Return Capping; CVaR-PG converges to the overly conservative policy of "
        "never betting (CVaR close to 0)", "first_best",
    ),
    PaperFigure(
        "paper_betting_min_caps", "Betting Game, Return Capping: minimum cap",
        _min_caps("betting", "conservative: never bet"),
        "the minimum cap affects performance, the VaR of the CVaR-optimal policy (16) gives the best results, and all "
        "three are above the baselines", "highest_best",
    ),
    PaperFigure(
        "paper_vehicle_baselines", "Autonomous Vehicle: baselines (seeds that never reach the goal left out)",
        _VEHICLE_LINES, _VEHICLE_PAPER + ", and are left out of this panel", "insensitive",
        ("vehicle_masked", "vehicle_masked_cvar_ppo"), exclude_below=0.0,
    ),
    PaperFigure(
        "paper_vehicle_appendix", "Autonomous Vehicle: baselines, every seed (the paper's appendix figure)",
        _VEHICLE_LINES, _VEHICLE_PAPER + "; with them, CVaR-PPO's mean is substantially worse than the other methods'",
        "first_best", ("vehicle_masked", "vehicle_masked_cvar_ppo"),
    ),
    PaperFigure(
        "paper_vehicle_min_caps", "Autonomous Vehicle, Return Capping (masked): minimum cap",
        _min_caps("vehicle_masked", "CVaR of the random policy"),
        "the minimum cap had minimal effect on training", "insensitive",
    ),
    PaperFigure(
        "paper_maze_baselines", "Continuous Guarded Maze: baselines",
        (*_MAZE_LINES, Line("maze_paper_guard_masked_from_cvar_ppo",
                                       "Return Capping after 4e5 of CVaR-PPO (ours, not in the paper)")),
        "Return Capping outperforms every baseline: all six of its seeds reach the CVaR-optimal policy; of CVaR-PPO's "
        "six, two reach it, one the risk-neutral policy and three never reach the goal; no CVaR-PG run reaches the "
        "goal", "first_best", tuple(line.row for line in _MAZE_LINES),
    ),
    PaperFigure(
        "paper_maze_unmasked", "Continuous Guarded Maze, the paper's own setting (unmasked, as its code): baselines",
        (Line("maze_paper_guard", "Return Capping (C^M = -151)"), Line("maze_paper_guard_cvar_ppo", "CVaR-PPO")),
        "Return Capping outperforms every baseline: all six of its seeds reach the CVaR-optimal policy; of CVaR-PPO's "
        "six, two reach it, one the risk-neutral policy and three never reach the goal", "first_best",
    ),
    PaperFigure(
        "paper_maze_min_caps", "Continuous Guarded Maze, Return Capping (masked): minimum cap",
        _min_caps("maze_paper_guard_masked", "conservative"),
        "the final policy is highly sensitive to the minimum cap, and the lowest cap is best (a high cap converges "
        "to the shorter risk-neutral route)", "lowest_best",
    ),
    PaperFigure(
        "paper_discrete_maze_baselines", "Discrete Guarded Maze: baselines",
        _baselines("discrete_maze_masked", "Return Capping, masked (C^M = -90)"),
        "CVaR-PPO consistently converges to the optimal policy too, but Return Capping does in about half as many env "
        "steps", "first_faster", ("discrete_maze_masked", "discrete_maze_masked_cvar_ppo"),
    ),
    PaperFigure(
        "paper_discrete_maze_min_caps", "Discrete Guarded Maze, Return Capping (masked): minimum cap",
        _min_caps("discrete_maze_masked", "conservative"),
        "the final policy is highly sensitive to the minimum cap, and the lowest cap is best: a high cap converges to "
        "the shorter risk-neutral route, a low one leaves the policy indifferent to path length while returns are "
        "above it, which lets it find the guard-avoiding route", "lowest_best",
    ),
    PaperFigure(
        "paper_lunar_lander_baselines", "Lunar Lander: baselines",
        (Line("lunar_lander", "Return Capping (C^M = 200)"),
         Line("lunar_lander_offset", "Return Capping (offset: from the risk-neutral PPO, shifted by its 4e5 steps)"),
         Line("lunar_lander_cvar_ppo", "CVaR-PPO"), Line("lunar_lander_mix", "MIX (mixing the risk-neutral PPO)"),
         Line("lunar_lander_ppo", "Expected value (PPO)")),
        "Return Capping lands on the left without being overly conservative; CVaR-PPO converges to a very "
        "conservative left landing and does not improve (blindness to success); MIX converges to the risk-neutral "
        "policy", "first_best", ("lunar_lander", "lunar_lander_cvar_ppo", "lunar_lander_mix", "lunar_lander_ppo"),
    ),
    PaperFigure(
        "paper_lunar_lander_min_caps", "Lunar Lander, Return Capping: minimum cap",
        _min_caps("lunar_lander", "conservative"),
        "unlike the other envs, the conservative minimum cap (-128) does not converge consistently to the optimal "
        "CVaR policy; the baselines figure uses the risk-neutral policy's CVaR (200)", "lowest_worst",
    ),
)  # fmt: skip
