"""Where Return Capping's betting policies fall short of the exact optimum (issue 9's diagnosis).

For every finished betting run under the given run folders (``benchmarks.runner.grid`` / ``benchmarks.studies.study`` layout),
the final model's exact return distribution (:func:`sb3_cvar.exact.return_distribution`) is computed twice: for
its stochastic policy (what training samples) and for its greedy version (the most likely action in every state).
Beside them: the final cap against the optimal policy's VaR_α, the exact CVaR of the policy that is optimal for the
capped objective at that final cap (:func:`sb3_cvar.exact.capped_optimum`), and the exact optimum. The table says
whether the gap is in the policy's randomness (greedy much better than stochastic), in the cap (optimum minus the
capped optimum's CVaR: even a perfect optimiser of ``E[min(R, C)]`` at the final cap falls short by that much), or
in the policy itself (the capped optimum's CVaR minus the run's).

The cap map (no run folders needed) is the exact capped optimum at fixed caps, for win probabilities 0.8 and 0.88:
its VaR_α, CVaR_α and mean, and VaR_α − cap, the direction in which the cap-tracking rule
``C ← C + η(VaR_α − C)`` moves a cap at which the policy is already capped-optimal. A cap is a fixed point of
that rule where VaR − cap = 0; at the optimal VaR the capped optimum is CVaR-optimal (the paper's result).

    python -m benchmarks.diagnoses.betting_gap benchmarks/runs/study/sb3_default benchmarks/runs/study/reward_scale
    python -m benchmarks.diagnoses.betting_gap          # the cap map alone

The Markdown printed (and written) has the per-seed table, then the cap map. The per-seed table is the committed
``benchmarks/results/betting_gap.csv`` with the given folders' runs added (a run replaces the row of the same folder
name, win probability and seed), so a session with only its own runs on disk extends it. ``--update-results`` writes
``benchmarks/results/betting_gap.{csv,md}`` and ``benchmarks/results/betting_cap_map.csv``; it needs run folders
(the Markdown holds both tables).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from benchmarks.analysis.summary import merge_rows, read_committed
from benchmarks.diagnoses.betting_runs import ENV, finished_models, probability_below
from benchmarks.paths import RESULTS_DIR
from sb3_cvar.exact import OptimalCVaR, capped_optimum, optimal_cvar, return_distribution

#: The columns that name a row of ``results/betting_gap.csv``: a run folder's runs at one win probability and seed.
GAP_KEY = ("runs", "win_prob", "seed")
ALPHA = 0.2
#: The cap map's win probabilities, and its caps (the optimal VaR_α of each win probability is added).
CAP_MAP_WIN_PROBS = (0.8, 0.88)
CAP_MAP_CAPS = (0.0, 5.0, 10.0, 16.0, 20.0, 25.0, 30.0, 40.0, 45.0, 50.0, 55.0, 60.0, 70.0, 80.0, 100.0)

_OPTIMA: dict[tuple, OptimalCVaR] = {}


def optimum_for(**kwargs: Any) -> OptimalCVaR:
    """
    :param kwargs: The betting game's keywords.
    :return: Its exact CVaR_α optimum (computed once per keywords).
    """
    key = tuple(sorted(kwargs.items()))
    if key not in _OPTIMA:
        _OPTIMA[key] = optimal_cvar(ENV, ALPHA, **kwargs)
    return _OPTIMA[key]


def analyse(roots: Sequence[Path]) -> pd.DataFrame:
    """
    :param roots: Run folders (each holding ``CappedBetting-v0/capped_ppo/<variant>/seed_S`` runs).
    :return: One row per finished Return Capping betting run.
    """
    rows = []
    for root, run, kwargs, model in finished_models(roots):
        optimum = optimum_for(**kwargs)
        final_cap = float(model.cap)
        stochastic = return_distribution(ENV, model, **kwargs)
        greedy = return_distribution(ENV, model, deterministic=True, **kwargs)
        capped = capped_optimum(ENV, final_cap, **kwargs)
        rows.append({
            "runs": root.name, "variant": run.variant, "seed": run.seed,
            "win_prob": kwargs.get("win_prob", 0.8),
            "cvar_stochastic": stochastic.cvar(ALPHA), "cvar_greedy": greedy.cvar(ALPHA),
            "var_stochastic": stochastic.var(ALPHA), "mean_stochastic": stochastic.mean,
            "final_cap": final_cap,
            "cvar_capped_optimum": capped.distribution.cvar(ALPHA),
            "capped_value_stochastic": stochastic.capped_mean(final_cap),
            "capped_value_greedy": greedy.capped_mean(final_cap),
            "capped_value_optimum": capped.capped_value,
            "optimal_var": optimum.var, "optimal_cvar": optimum.cvar,
        })  # fmt: skip
    return pd.DataFrame(rows)


def cap_map() -> pd.DataFrame:
    """
    :return: One row per (win probability, cap): the exact capped optimum's VaR_α, CVaR_α, mean and capped value,
        ``var_minus_cap``, ``p_below_cap`` (its P(R < C)) and ``ru_slope`` = 1 − P(R < C)/α (the slope in C of the
        Rockafellar–Uryasev objective C − E[(C − R)^+]/α of that policy, whose maximum over C and the policy is the
        optimal CVaR_α), and the optimum it is compared with.
    """
    rows = []
    for win_prob in CAP_MAP_WIN_PROBS:
        optimum = optimum_for(win_prob=win_prob)
        for cap in sorted({*CAP_MAP_CAPS, optimum.var}):
            result = capped_optimum(ENV, cap, win_prob=win_prob)
            distribution = result.distribution
            var = distribution.var(ALPHA)
            below = probability_below(distribution, cap)
            rows.append({
                "win_prob": win_prob, "cap": cap, "cap_is_optimal_var": cap == optimum.var,
                "var": var, "cvar": distribution.cvar(ALPHA), "mean": distribution.mean,
                "var_minus_cap": var - cap, "capped_value": result.capped_value,
                "p_below_cap": below, "ru_slope": 1.0 - below / ALPHA,
                "optimal_var": optimum.var, "optimal_cvar": optimum.cvar,
            })  # fmt: skip
    return pd.DataFrame(rows)


def markdown(table: pd.DataFrame) -> list[str]:
    """:return: The per-seed table as Markdown lines, with a header that says how it was made."""
    lines = ["# Betting game: the gap to the exact optimum, per seed", "",
             "Generated by `python -m benchmarks.diagnoses.betting_gap ... --update-results`. Exact CVaR_0.2 of each "
             "run's final",
             "model (stochastic policy, and its greedy version), the final cap, the exact CVaR_0.2 of the policy that",
             "maximises E[min(R, final cap)] (`sb3_cvar.exact.capped_optimum`: optimum minus it is the gap due to the",
             "cap, it minus CVaR stochastic the gap due to the policy) and the optimal policy's VaR_0.2. The",
             "capped objective E[min(R, C)] at the final cap C, of the stochastic policy, its greedy version and the",
             "capped optimum, is the quantity training climbs: at VaR_0.2 = C, CVaR_0.2 = C - (C - E[min(R, C)]) / 0.2,",
             "so a gap in it is 5 times larger in CVaR (— : the run was analysed before that column existed).", "",
             "| runs | p | seed | CVaR stochastic | CVaR greedy | VaR stochastic | mean | final cap "
             "| CVaR if optimal for its cap | E[min(R, C)] stochastic / greedy / optimal | optimal VaR | optimum |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for row in table.sort_values(["win_prob", "runs", "seed"]).itertuples():
        capped = " / ".join(
            _number(getattr(row, f"capped_value_{name}", float("nan"))) for name in ("stochastic", "greedy", "optimum")
        )
        lines.append(
            f"| {row.runs} | {row.win_prob:g} | {row.seed} | {row.cvar_stochastic:.2f} | {row.cvar_greedy:.2f} | "
            f"{row.var_stochastic:.2f} | {row.mean_stochastic:.2f} | {row.final_cap:.2f} | "
            f"{row.cvar_capped_optimum:.2f} | {capped} | {row.optimal_var:.2f} | {row.optimal_cvar:.2f} |"
        )
    return lines


def _number(value: float) -> str:
    """:return: ``value`` to 2 decimals, or ``—`` for a missing one."""
    return "—" if pd.isna(value) else f"{value:.2f}"


def cap_map_explanation(caps: pd.DataFrame) -> str:
    """
    :param caps: The :func:`cap_map` table.
    :return: One generated sentence: per win probability, the range of VaR − cap above the optimal VaR, what that
        means for the cap update (by its signs), and the capped optimum's CVaR at the largest cap.
    """
    parts = []
    for win_prob, rows in caps.groupby("win_prob", sort=False):
        above = rows[rows["cap"] > rows["optimal_var"]]
        low, high = above["var_minus_cap"].min(), above["var_minus_cap"].max()
        last = above.iloc[-1]
        if high < 0:
            effect = "so every such cap is pulled back down"
        elif low >= 0:
            effect = "so no such cap is pulled back down"
        else:
            effect = "so the update changes direction there and does not pull an overshot cap back to the optimal VaR"
        parts.append(
            f"at p = {win_prob:g} (optimal VaR {last.optimal_var:.2f}) it lies in [{low:+.2f}, {high:+.2f}], "
            f"{effect}, and the capped optimum's CVaR_0.2 goes from {last.optimal_cvar:.2f} at the optimal VaR to "
            f"{last.cvar:.2f} at cap {last.cap:g}"
        )
    below = []
    for win_prob, rows in caps.groupby("win_prob", sort=False):
        under = rows[(rows["cap"] > 0) & (rows["cap"] < rows["optimal_var"])]
        below.append(
            f"at p = {win_prob:g} VaR − cap is in [{under['var_minus_cap'].min():+.2f}, "
            f"{under['var_minus_cap'].max():+.2f}] while 1 − P(R < C)/0.2 is in [{under['ru_slope'].min():.2f}, "
            f"{under['ru_slope'].max():.2f}]"
        )
    return (
        "The cap update C ← C + η(VaR_0.2 − C) moves a cap by η(VaR − cap); over the caps above the optimal VaR, "
        + "; ".join(parts)
        + ". Below the optimal VaR (caps above 0) the capped optimum puts its returns just above the cap, so the "
        "rule barely moves a cap at which the policy is capped-optimal: "
        + "; ".join(below)
        + ", the slope in C of the Rockafellar–Uryasev objective C − E[(C − R)^+]/0.2 of that policy, whose "
        "maximum over the cap and the policy is the optimal CVaR: it still rises with the cap there."
    )


def cap_map_markdown(caps: pd.DataFrame) -> list[str]:
    """
    :param caps: The :func:`cap_map` table.
    :return: The cap map as Markdown lines (a section of its own), with the generated explanation.
    """
    lines = ["# Betting game: the capped optimum at each cap", "",
             "Exact policy maximising E[min(R, cap)] (`sb3_cvar.exact.capped_optimum`; ties to the higher mean) at",
             "fixed caps: its VaR_0.2, CVaR_0.2 and mean, VaR − cap (the direction the cap update would push), and",
             "P(R < cap) with the slope 1 − P(R < cap)/0.2 of the Rockafellar–Uryasev objective in the cap.",
             "", cap_map_explanation(caps), "",
             "| p | cap | VaR_0.2 | CVaR_0.2 | mean | VaR − cap | P(R < cap) | 1 − P(R < cap)/0.2 |",
             "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for row in caps.itertuples():
        cap = f"{row.cap:.2f} (optimal VaR)" if row.cap_is_optimal_var else f"{row.cap:g}"
        lines.append(
            f"| {row.win_prob:g} | {cap} | {row.var:.2f} | {row.cvar:.2f} | {row.mean:.2f} | {row.var_minus_cap:+.2f} | "
            f"{row.p_below_cap:.3f} | {row.ru_slope:+.2f} |"
        )
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    """
    Command-line entry point.

    :param argv: Arguments (``sys.argv[1:]`` when ``None``).
    :return: 0, or 1 when run folders were given but no run was found in them.
    """
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "roots", nargs="*", type=Path, help="run folders (e.g. benchmarks/runs/study/<arm>); none: the cap map alone"
    )
    parser.add_argument(
        "--update-results",
        action="store_true",
        help="write benchmarks/results/betting_gap.{csv,md} and betting_cap_map.csv (needs run folders)",
    )
    args = parser.parse_args(argv)
    if args.update_results and not args.roots:
        parser.error("--update-results needs run folders (betting_gap.md holds the per-seed table and the cap map)")
    lines: list[str] = []
    table = None
    if args.roots:
        new = analyse(args.roots)
        if new.empty:
            print("no finished CappedPPO betting runs found")
            return 1
        committed = read_committed(RESULTS_DIR / "betting_gap.csv")
        if not committed.empty:  # columns the analysis gained since the CSV was written: blank for its older rows
            committed = committed.reindex(columns=[*committed.columns, *new.columns.difference(committed.columns)])
        table = merge_rows(committed, new, GAP_KEY)
        lines += [*markdown(table), ""]
    caps = cap_map()
    text = "\n".join([*lines, *cap_map_markdown(caps)]) + "\n"
    print(text)
    if args.update_results and table is not None:
        table.to_csv(RESULTS_DIR / "betting_gap.csv", index=False, float_format="%.6g")
        caps.to_csv(RESULTS_DIR / "betting_cap_map.csv", index=False, float_format="%.6g")
        (RESULTS_DIR / "betting_gap.md").write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
