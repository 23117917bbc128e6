"""The paper's metric from the grid's own logs, summaries over seeds, figures, and ``benchmarks/RESULTS.md``.

Regenerate everything from the runs under ``benchmarks/runs/``::

    python -m benchmarks.metrics            # or: python benchmarks/metrics.py --write-results

The metric (Mead et al. 2025, Section 6) is CVaR_α of each update's own training episodes (stochastic policy,
uncapped returns) against env steps. It is computed from the runs' Monitor files (``{i}.monitor.csv``, one per
env copy, every finished episode with its raw return ``r`` and length ``l``): an episode belongs to the update
(rollout) in which it *ends*. Each env copy contributes ``n_steps`` steps to every rollout, so an episode that ends
at cumulative step ``s`` (1-based) of its monitor file ends in rollout ``(s - 1) // n_steps``; that rollout ends at
``(u + 1) * n_envs * n_steps`` env steps. This is the same grouping as the algorithms' ``rollout/cvar``.

The pieces, one role per module: :mod:`benchmarks.logs` reads the runs, :mod:`benchmarks.stats` holds the metric and
the statistics, :mod:`benchmarks.summary` the per-run rows and aggregates, :mod:`benchmarks.figures` the PNGs and
:mod:`benchmarks.report` ``RESULTS.md``; this module is the command line and re-exports their public names.

Choices where the paper is silent (written into ``RESULTS.md`` too):

- ``final_batch_cvar`` is the CVaR of the last update's episodes (a single batch, as in the paper's curves);
  ``last10_batch_cvar``, the mean of the last 10 updates' batch CVaRs, is less noisy and reported beside it.
- "Reaching the optimum": a seed reaches it if its final batch CVaR is within 10% of ``|optimum|`` of the exact
  optimum (``cvar >= opt - 0.1 |opt|``, i.e. >= 90% of it when it is positive), the optimum from
  :func:`sb3_cvar.exact.optimal_cvar` where it exists. Steps to 90% are the env steps of the first update at
  which the mean of that update's and the two previous updates' batch CVaR crosses the same threshold (one
  lucky batch is not enough).
- 95% confidence intervals over seeds are Student-t intervals: ``mean ± t_{0.975, n-1} s / sqrt(n)``.
- Env steps/s per core: env steps of the run over its wall time (``done.json``; one process, one torch thread,
  start-up included, on a machine shared with other jobs: a lower bound on throughput).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

if __package__ in (None, ""):  # run as a script: make ``benchmarks`` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

# The pieces, by role (re-exported here: ``from benchmarks.metrics import collect, t_interval, ...`` keeps working).
from benchmarks.figures import ALGO_LABELS, CAPPED_ALGOS, MASKED_ALGOS, plot_env
from benchmarks.logs import RunLogs, discover, read_monitor
from benchmarks.report import RESULTS_MD, speed_lines, write_results_md
from benchmarks.run_grid import DEFAULT_RUNS_DIR, REPO_ROOT
from benchmarks.stats import (
    ENV_ALPHA,
    LAST_K,
    SMOOTHING,
    batch_curve,
    exact_optimum,
    guard_route_cvar_bound,
    reach_threshold,
    rollout_ends,
    route_threshold,
    steps_to_threshold,
    t_interval,
    update_index,
)
from benchmarks.summary import (
    CURVE_COLUMNS,
    EXTRA_COLUMNS,
    PAPER_CODE_REFERENCE,
    PAPER_CODE_STEPS_PER_S,
    PAPER_REFERENCE,
    SUMMARY_COLUMNS,
    aggregate,
    analyse_run,
    collect,
)

__all__ = [
    "ALGO_LABELS",
    "CAPPED_ALGOS",
    "CURVE_COLUMNS",
    "ENV_ALPHA",
    "EXTRA_COLUMNS",
    "LAST_K",
    "MASKED_ALGOS",
    "PAPER_CODE_REFERENCE",
    "PAPER_CODE_STEPS_PER_S",
    "PAPER_REFERENCE",
    "RESULTS_DIR",
    "RESULTS_MD",
    "SMOOTHING",
    "SUMMARY_COLUMNS",
    "RunLogs",
    "aggregate",
    "analyse_run",
    "batch_curve",
    "collect",
    "discover",
    "exact_optimum",
    "guard_route_cvar_bound",
    "main",
    "merge_rows",
    "plot_env",
    "reach_threshold",
    "read_committed",
    "read_monitor",
    "rollout_ends",
    "route_threshold",
    "speed_lines",
    "steps_to_threshold",
    "t_interval",
    "update_index",
    "write_results_md",
]

RESULTS_DIR = REPO_ROOT / "benchmarks" / "results"

#: The columns that name a run in ``summary.csv`` and ``curves.csv``.
RUN_KEY = ["env", "algo", "variant", "seed"]


def read_committed(path: Path) -> pd.DataFrame:
    """
    :param path: A committed results CSV.
    :return: Its rows, or an empty frame if the file does not exist yet (for :func:`merge_rows`).
    """
    return pd.read_csv(path) if path.is_file() else pd.DataFrame()


def merge_rows(committed: pd.DataFrame, new: pd.DataFrame, key: Sequence[str] = tuple(RUN_KEY)) -> pd.DataFrame:
    """
    The committed rows with those of re-run runs replaced by the new ones (a run is named by ``key``).

    :param committed: Rows read from the committed CSV (empty: the new rows alone).
    :param new: Rows of the runs on disk.
    :param key: The columns that name a run (``RUN_KEY`` for the grid; the study adds ``arm``).
    :return: The merged rows in the committed CSV's columns, sorted by ``key`` (and ``update`` for curves).
    """
    if new.empty:
        return committed
    if committed.empty:
        committed = pd.DataFrame(columns=new.columns)
    key = list(key)
    new_keys = set(map(tuple, new[key].astype(str).to_numpy()))
    kept = committed[[tuple(row) not in new_keys for row in committed[key].astype(str).to_numpy()]]
    parts = [frame for frame in (kept, new[committed.columns.intersection(new.columns)]) if not frame.empty]
    merged = pd.concat(parts, ignore_index=True)
    order = [*key, "update"] if "update" in merged.columns else key
    return merged.sort_values(order, ignore_index=True)


def main(argv: Sequence[str] | None = None) -> int:
    """
    Command-line entry point: write ``benchmarks/results/*`` and ``benchmarks/RESULTS.md``.

    :param argv: Arguments (``sys.argv[1:]`` when ``None``).
    :return: Exit code.
    """
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs-dir", type=Path, default=DEFAULT_RUNS_DIR)
    parser.add_argument("--results-dir", type=Path, default=RESULTS_DIR)
    parser.add_argument("--results-md", type=Path, default=RESULTS_MD)
    parser.add_argument("--write-results", action="store_true", help="(the default) write CSVs, figures and RESULTS.md")
    parser.add_argument("--include-unfinished", action="store_true", help="also read runs still in progress (peek only)")
    parser.add_argument(
        "--from-results",
        action="store_true",
        help="rebuild aggregates, figures and RESULTS.md from the committed results/summary.csv and curves.csv "
        "(no runs needed, e.g. in a fresh clone)",
    )
    parser.add_argument(
        "--merge",
        action="store_true",
        help="add the runs under --runs-dir to the committed results/summary.csv and curves.csv, replacing the rows "
        "of the same (env, algo, variant, seed): a session with only its own runs on disk keeps the earlier ones",
    )
    args = parser.parse_args(argv)
    args.results_dir.mkdir(parents=True, exist_ok=True)
    if args.merge:
        new_summary, new_curves = collect(args.runs_dir, args.include_unfinished)
        summary = merge_rows(pd.read_csv(args.results_dir / "summary.csv"), new_summary)
        curves = merge_rows(pd.read_csv(args.results_dir / "curves.csv"), new_curves)
        runs = discover(args.runs_dir)
        summary.to_csv(args.results_dir / "summary.csv", index=False)
        curves.to_csv(args.results_dir / "curves.csv", index=False, float_format="%.6g")
    elif args.from_results:
        summary = pd.read_csv(args.results_dir / "summary.csv")
        curves = pd.read_csv(args.results_dir / "curves.csv")
        runs: list[RunLogs] = []
    else:
        summary, curves = collect(args.runs_dir, args.include_unfinished)
        runs = discover(args.runs_dir)
        summary.to_csv(args.results_dir / "summary.csv", index=False)
        curves.to_csv(args.results_dir / "curves.csv", index=False, float_format="%.6g")
    aggregated = aggregate(summary) if not summary.empty else pd.DataFrame()
    aggregated.to_csv(args.results_dir / "aggregate.csv", index=False)
    figures: list[Path] = []
    for env in sorted(curves["env"].unique()) if not curves.empty else []:
        figures += plot_env(env, curves, args.results_dir)
    write_results_md(summary, aggregated, figures, runs, args.results_md)
    print(f"{len(summary)} runs -> {args.results_dir} and {args.results_md}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
