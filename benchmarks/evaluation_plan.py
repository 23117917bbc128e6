"""What is left to run: each row's unfinished or missing block, with the CPU time it should take, estimated from the
blocks' runs recorded so far (``python -m benchmarks.evaluate plan``).

The estimate of a run is its budget (env steps) times the median CPU seconds per env step of the recorded runs of
the same env and algorithm (``cpu_time_s`` in ``results/evaluation.csv``, a run's own CPU time); a pair with no
recorded run has no estimate. It is a plan for a 2-core machine, not a measurement: runs beside another slow down.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from benchmarks.evaluation_rows import ROWS, EvalRow
from benchmarks.grid_run import yaml_rows

__all__ = ["budget", "remaining", "remaining_markdown"]

PLAN_COLUMNS = ["row", "env", "algo", "block", "runs_left", "cpu_s_per_run", "cpu_s_left"]


def budget(row: EvalRow) -> int:
    """
    A run's env steps: the row's own ``n_timesteps``, else its YAML entry's (the env's, or the ``default`` one).

    :param row: The evaluation row.
    """
    if row.n_timesteps is not None:
        return row.n_timesteps
    entries = yaml_rows(row.algo)
    return int(float((entries.get(row.env) or entries["default"])["n_timesteps"]))


def remaining(manifest: Sequence[dict], evaluation: pd.DataFrame) -> pd.DataFrame:
    """
    The runs left of every row's latest block (a row with no block: a whole block of its size), with estimates.

    :param manifest: The started blocks (``results/blocks.json``).
    :param evaluation: The recorded runs (``results/evaluation.csv``).
    :return: One line per row with runs left (:data:`PLAN_COLUMNS`), cheapest first; ``cpu_s_per_run`` is NaN
        where no run of the row's env and algorithm is recorded.
    """
    done = evaluation[evaluation["status"] == "done"]
    per_step = (done["cpu_time_s"] / done["env_steps"]).groupby([done["env"], done["algo"]]).median()
    lines = []
    for name, row in ROWS.items():
        started = [entry for entry in manifest if entry["row"] == name]
        if started:
            block, seeds = started[-1]["block"], started[-1]["seeds"]
            finished = done[(done["row"] == name) & (done["block"] == block)]["seed"]
            left = len(set(seeds) - set(finished))
        else:
            block, left = None, row.block_size
        if left == 0:
            continue
        rate = per_step.get((row.env, row.algo), np.nan)
        per_run = float(rate) * budget(row)
        lines.append([name, row.env, row.algo, block, left, per_run, per_run * left])
    plan = pd.DataFrame(lines, columns=PLAN_COLUMNS)
    return plan.sort_values("cpu_s_left", na_position="last", kind="stable").reset_index(drop=True)


def remaining_markdown(plan: pd.DataFrame, cores: int = 2) -> list[str]:
    """
    The plan as lines of text: one per row, then the total and its wall time on ``cores`` cores.

    :param plan: The output of :func:`remaining`.
    :param cores: Cores the runs share (one run per core).
    """
    out = []
    for line in plan.itertuples():
        block = "no block yet" if pd.isna(line.block) else f"block {int(line.block)}"
        cost = "no recorded run to estimate from" if np.isnan(line.cpu_s_per_run) else (
            f"~{line.cpu_s_per_run:,.0f} CPU s per run, ~{line.cpu_s_left:,.0f} in all")  # fmt: skip
        out.append(f"{line.row} ({line.env} {line.algo}, {block}): {line.runs_left} runs left; {cost}")
    known = plan["cpu_s_left"].sum(skipna=True)
    unknown = int(plan["cpu_s_per_run"].isna().sum())
    out.append(f"total: {int(plan['runs_left'].sum())} runs, ~{known:,.0f} CPU s estimated (~{known / cores / 3600:.1f} h "
               f"on {cores} cores){f', plus {unknown} rows without an estimate' if unknown else ''}")  # fmt: skip
    return out
