"""Late falls on the continuous Guarded Maze: does one oversized policy update come before each?

A *late fall* is a run of Return Capping on ``CappedGuardedMaze-v0`` that held a guard-avoiding batch CVaR
(the median of its previous :data:`HELD_UPDATES` batches at least :data:`HELD_AT`, the rows' success threshold) and
then has one batch at or below :data:`FALLEN_AT`. For every such fall this reads the two updates just before it: SB3's
``train/approx_kl`` (the mean KL estimate between the policy before and after one training phase) in the logger
table of the fallen batch and in the one before, since SB3 prints each rollout's statistics with those of the update
that made the policy that collected it (``OnPolicyAlgorithm.learn``: rollout, dump, then train). An update is a *spike* above
:data:`SPIKE_KL` (the rows' typical updates are 0.005-0.02).

The runs are those of every block of a Return Capping row on the maze (``benchmarks/blocks``) and of every screen arm
on one (``benchmarks/screen``) whose folders are on this machine; the committed table keeps the others::

    python -m benchmarks.diagnoses.late_falls --update-results    # results/late_falls.csv and late_falls.md
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from benchmarks.analysis.logs import discover, sb3_log_rows
from benchmarks.analysis.summary import merge_rows, read_committed
from benchmarks.evaluation.rows import ROWS
from benchmarks.paths import BLOCKS_DIR, RESULTS_DIR, SCREEN_DIR

__all__ = ["FALLEN_AT", "HELD_AT", "SPIKE_KL", "analyse_run", "markdown", "runs_on_disk"]

ENV = "CappedGuardedMaze-v0"
#: A batch CVaR held at or above this (the maze rows' guard-avoiding threshold) before a fall.
HELD_AT = -20.0
#: How many batches before a fall must hold (their median).
HELD_UPDATES = 5
#: A batch CVaR at or below this after holding is a fall.
FALLEN_AT = -40.0
#: An update with ``train/approx_kl`` above this is a spike.
SPIKE_KL = 0.1
#: The columns that name a run in ``results/late_falls.csv``.
KEY = ("source", "seed")
_ALGOS = ("capped_ppo", "maskable_capped_ppo")


def analyse_run(log: Path) -> dict[str, float | int | bool]:
    """
    One run's falls and spikes, from its ``train.log``.

    :param log: The run's ``train.log`` (SB3's logger tables, RL Zoo's ``verbose=1`` stdout).
    :return: ``updates``, ``last10_batch_cvar``, ``median_kl``, ``max_kl``, ``max_kl_step``, ``spikes`` (updates above
        :data:`SPIKE_KL`), ``fell`` (a late fall happened), and for the first fall ``fall_step`` (env steps of the
        fallen batch), ``held_cvar`` (the median it fell from), ``fallen_cvar``, ``fall_kl`` (the larger of the two
        updates before it) and ``fall_after_spike``; the fall's values are NaN for a run without one.
    """
    tables = sb3_log_rows(log)
    cvar = np.array([table.get("rollout/cvar", np.nan) for table in tables])
    kl = np.array([table.get("train/approx_kl", np.nan) for table in tables])
    steps = np.array([table["time/total_timesteps"] for table in tables])
    logged = ~np.isnan(kl)
    result: dict[str, float | int | bool] = {
        "updates": len(tables), "last10_batch_cvar": float(np.nanmean(cvar[-10:])) if len(tables) else np.nan,
        "median_kl": float(np.median(kl[logged])) if logged.any() else np.nan,
        "max_kl": float(kl[logged].max()) if logged.any() else np.nan,
        "max_kl_step": int(steps[logged][np.argmax(kl[logged])]) if logged.any() else -1,
        "spikes": int((kl[logged] > SPIKE_KL).sum()), "fell": False, "fall_step": -1, "held_cvar": np.nan,
        "fallen_cvar": np.nan, "fall_kl": np.nan, "fall_after_spike": False,
    }  # fmt: skip
    for index in range(HELD_UPDATES, len(tables)):
        held = float(np.nanmedian(cvar[index - HELD_UPDATES : index]))
        if held >= HELD_AT and cvar[index] <= FALLEN_AT:
            before = float(np.nanmax(kl[index - 1 : index + 1]))  # index >= HELD_UPDATES: both tables exist
            result.update(fell=True, fall_step=int(steps[index]), held_cvar=held, fallen_cvar=float(cvar[index]),
                          fall_kl=before, fall_after_spike=before > SPIKE_KL)  # fmt: skip
            break
    return result


def runs_on_disk(blocks_dir: Path | None = None, screen_dir: Path | None = None) -> list[tuple[str, int, Path]]:
    """
    The finished maze runs of Return Capping on this machine (with their ``done.json``), as ``(source, seed,
    train.log)``.

    :param blocks_dir: Root of the blocks' runs (default ``benchmarks/blocks``): a row's runs are in its runs' folder,
        and a block's source is ``row@block`` (a block's seeds start at its number, a multiple of 1000).
    :param screen_dir: Root of the screens' runs (default ``benchmarks/screen``): an arm's runs are under its name,
        and its source is ``arm:<name>``.
    """
    blocks_root = BLOCKS_DIR if blocks_dir is None else blocks_dir
    screen_root = SCREEN_DIR if screen_dir is None else screen_dir
    rows = {(row.algo, row.run(0).variant): row.name for row in ROWS.values() if row.env == ENV and row.algo in _ALGOS}
    found = [
        (f"{rows[run.algo, run.variant]}@{run.seed // 1000 * 1000}", run.seed, run.root / "train.log")
        for run in discover(blocks_root)
        if (run.algo, run.variant) in rows and run.env == ENV and run.done is not None
    ]
    for arm in sorted(path for path in screen_root.glob("*") if path.is_dir()):
        found += [
            (f"arm:{arm.name}", run.seed, run.root / "train.log")
            for run in discover(arm)
            if run.env == ENV and run.algo in _ALGOS and run.done is not None
        ]  # a warm start's first stage is another algo
    return found


def markdown(table: pd.DataFrame) -> list[str]:
    """
    The summary per source (block or arm), then every run with a fall or a spike.

    :param table: ``results/late_falls.csv``'s rows.
    """
    lines = ["# Late falls on the continuous Guarded Maze", "",
             "Generated by `python -m benchmarks.diagnoses.late_falls --update-results` (see its docstring). A fall: a "
             f"batch CVaR <= {FALLEN_AT:g} after the median of the {HELD_UPDATES} batches before it held >= {HELD_AT:g}. "
             f"A spike: an update with SB3's approx_kl > {SPIKE_KL:g}. The fall's KL is the larger of the two updates "
             "just before the fallen batch.", "",
             "| source | runs | runs that fell | falls right after a spike | runs with a spike and no fall | median KL |",
             "|---|---|---|---|---|---|"]  # fmt: skip
    for source, runs in table.groupby("source", sort=False):
        fell = runs["fell"].astype(bool)
        lines.append(f"| {source} | {len(runs)} | {int(fell.sum())} | {int(runs['fall_after_spike'].astype(bool).sum())} "
                     f"| {int(((runs['spikes'] > 0) & ~fell).sum())} | {runs['median_kl'].median():.4f} |")  # fmt: skip
    lines += ["", "| source | seed | last-10 batch CVaR | fall at step | held | fallen | KL before the fall | spikes | "
              "max KL (step) |", "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for run in table.itertuples():
        if not (run.fell or run.spikes):
            continue
        fall = (f"{run.fall_step} | {run.held_cvar:.1f} | {run.fallen_cvar:.1f} | {run.fall_kl:.3f}" if run.fell
                else "- | - | - | -")  # fmt: skip
        lines.append(f"| {run.source} | {run.seed} | {run.last10_batch_cvar:.2f} | {fall} | {run.spikes} | "
                     f"{run.max_kl:.3f} ({run.max_kl_step}) |")  # fmt: skip
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    """
    Command-line entry point.

    :param argv: Arguments (``sys.argv[1:]`` when ``None``).
    :return: 0, or 1 when no run was found.
    """
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--update-results", action="store_true", help="write results/late_falls.csv and .md")
    args = parser.parse_args(argv)
    found = runs_on_disk()
    if not found:
        print("no maze run of Return Capping on this machine", file=sys.stderr)
        return 1
    fresh = pd.DataFrame([{"source": source, "seed": seed, **analyse_run(log)} for source, seed, log in found])
    path = RESULTS_DIR / "late_falls.csv"
    table = merge_rows(read_committed(path), fresh, KEY)  # runs whose folders are not here keep their committed rows
    text = "\n".join(markdown(table)) + "\n"
    print(text)
    if args.update_results:
        table.to_csv(path, index=False, float_format="%.4f")
        (RESULTS_DIR / "late_falls.md").write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
