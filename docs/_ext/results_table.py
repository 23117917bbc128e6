"""The results tables of the docs and the README, computed from the committed benchmark results.

Read as data, never imported from ``benchmarks/``: ``benchmarks/results/evaluation.csv`` (one line per run of every
fresh-seed block) gives each row's latest block, its seeds, how many met the row's criterion, their mean and the
exact optimum; the headline table of ``benchmarks/RESULTS.md`` gives each row's criterion and target; the paper's
value (read from its figures) comes from ``benchmarks/results/paper_figures.md``. As a Sphinx extension it writes
``docs/_generated/results_*.md`` when the build starts; ``python docs/_ext/results_table.py`` prints the README's
short table (``tests/test_readme.py`` checks that the README holds exactly that).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pandas as pd

REPO = Path(__file__).resolve().parents[2]
EVALUATION_CSV = REPO / "benchmarks" / "results" / "evaluation.csv"
RESULTS_MD = REPO / "benchmarks" / "RESULTS.md"
PAPER_FIGURES_MD = REPO / "benchmarks" / "results" / "paper_figures.md"

_BETTING = (
    "5 settings differ from the paper's: `n_steps` 2000 (500), `n_epochs` 10 (5), learning rate decayed to 0 "
    "(constant 1e-3), entropy coefficient −0.03 from 400k steps (1e-5), η = 1 (0.2)"
)
_REFERENCE_UPDATE = "the reference code's PPO update (`training_options`) with the advantages' std floored at 1"
_MAZE = (
    "masked (the paper's code does not mask this maze); η = 1 (0.2), the cap starting at 0 (at C^M), an entropy "
    f"penalty from 700k steps once the batch CVaR reaches −20 (1e-5 throughout), {_REFERENCE_UPDATE} and KL early stopping"
)

_MAZE_TODAY = "masked (the paper's code does not mask this maze); otherwise as `maze_paper_guard`'s block 1000"
_MAZE_UNMASKED = ("unmasked, as the paper's code; the reference code's PPO update (`training_options`, without the std "
                  "floor) and PyTorch's default initialisation")
_MAZE_MASKED_IC = "masked (the paper's code does not mask this maze); otherwise as `maze_paper_guard`'s block 2000"
_CAP_16 = "the cap starting at 16, above every return (at C^M)"
_VEHICLE = f"masked, as the paper's code; {_REFERENCE_UPDATE} and KL early stopping"
_REFERENCE_GUARD = "the reference code's guard (`guard_prob=0.05`, `fixed_guard_cost=64`, `penalty_steps=32`)"

#: The README's short table: the shipped rows with a target, in this order, with how each differs from the paper
#: (for a row revised since an earlier block: per block, the row as that block ran it).
HEADLINE_ROWS: dict[str, str | dict[int, str]] = {
    "betting": _BETTING,
    "betting_088": "the reference code's `win_prob=0.88`; otherwise as `betting`",
    "vehicle_masked": {1000: _VEHICLE, 2000: f"{_VEHICLE}; the cap starting at 80, above every return, and coming "
                       "down by 0.2 (up by the row's 0.6)"},
    "discrete_maze_masked": f"masked, as the paper's code; {_REFERENCE_UPDATE}; Adam ε 1e-5",
    "discrete_maze": "unmasked; otherwise as `discrete_maze_masked`",
    "discrete_maze_from_cvar_ppo": "not in the paper: CVaR-PPO for 50k steps, then `discrete_maze` for 50k",
    "maze_paper_guard": {1000: _MAZE_UNMASKED, 2000: f"{_MAZE_UNMASKED}; {_CAP_16}",
                         3000: f"{_MAZE_UNMASKED}; {_CAP_16}; Adam ε 1e-5",
                         4000: f"{_MAZE_UNMASKED}; {_CAP_16}; Adam ε 1e-5; learning rate decayed to 0 (constant 1e-3)",
                         5000: f"{_MAZE_UNMASKED}; {_CAP_16}; Adam ε 1e-5 (block 3000's row again)"},
    "maze_reference_guard": {1000: f"{_REFERENCE_GUARD}; otherwise as `maze_paper_guard`'s block 1000",
                             2000: f"{_REFERENCE_GUARD}; otherwise as `maze_paper_guard`'s block 2000",
                             3000: f"{_REFERENCE_GUARD}; otherwise as `maze_paper_guard`'s block 3000",
                             4000: f"{_REFERENCE_GUARD}; otherwise as `maze_paper_guard`'s block 4000",
                             5000: f"{_REFERENCE_GUARD}; otherwise as `maze_paper_guard`'s block 5000"},
    "maze_paper_guard_masked": {1000: _MAZE, 2000: _MAZE_TODAY, 3000: _MAZE_MASKED_IC},
    "maze_paper_guard_masked_from_cvar_ppo": "not in the paper: masked CVaR-PPO for 400k steps, then the masked row "
    "of `maze_paper_guard_masked`'s block 1000 for 600k",
    "maze_reference_guard_masked": {1000: f"{_REFERENCE_GUARD}; otherwise as `maze_paper_guard_masked`'s block 1000",
                                    2000: f"{_REFERENCE_GUARD}; otherwise as `maze_paper_guard_masked`'s block 2000",
                                    3000: f"{_REFERENCE_GUARD}; otherwise as `maze_paper_guard_masked`'s block 3000"},
    "maze_reference_guard_masked_from_cvar_ppo": "not in the paper: masked CVaR-PPO for 400k steps, then the row "
    "of `maze_reference_guard_masked`'s block 1000 for 600k",
    "lunar_lander": "the reference code's `fixed_reset_seed=4`; learning rate decayed to 0 (constant 1e-3)",
}


def latest_blocks(csv_path: Path = EVALUATION_CSV) -> pd.DataFrame:
    """
    Each row's latest fresh-seed block, summarised.

    :param csv_path: ``evaluation.csv``.
    :return: One line per row (index: the row's name, in the CSV's order): ``env``, ``algo``, ``block``, ``runs``,
        ``done``, ``successes``, ``mean`` (of the last-10-updates batch CVaR over the finished runs), ``optimum``.
    """
    runs = pd.read_csv(csv_path)
    latest = runs[runs["block"] == runs.groupby("row")["block"].transform("max")]
    finished = latest[latest["status"] == "done"]
    summary = latest.groupby("row", sort=False).agg(
        env=("env", "first"), algo=("algo", "first"), block=("block", "first"), runs=("seed", "size"),
        optimum=("optimum", "first"),
    )  # fmt: skip
    summary["done"] = finished.groupby("row")["seed"].size().reindex(summary.index, fill_value=0)
    summary["successes"] = finished.groupby("row")["success"].sum().reindex(summary.index, fill_value=0).astype(int)
    summary["mean"] = finished.groupby("row")["last10_batch_cvar"].mean().reindex(summary.index)
    return summary


def _markdown_rows(text: str, header_start: str) -> list[dict[str, str]]:
    """The lines of every Markdown table in ``text`` whose header starts with ``header_start``, as dicts."""
    rows: list[dict[str, str]] = []
    lines = text.splitlines()
    for index, line in enumerate(lines):
        if not line.startswith(header_start):
            continue
        header = [cell.strip() for cell in line.strip("|").split("|")]
        for body in lines[index + 2 :]:
            if not body.startswith("|"):
                break
            rows.append(dict(zip(header, (cell.strip() for cell in body.strip("|").split("|")), strict=False)))
    return rows


def headline_criteria(results_md: Path = RESULTS_MD) -> dict[str, dict[str, str]]:
    """
    :param results_md: ``benchmarks/RESULTS.md``.
    :return: Its headline table (the fresh-seed blocks) by row name: ``criterion``, ``seeds meeting it``, ``mean``,
        ``target``, ``met``, ...
    """
    text = results_md.read_text()
    headline = text.split("## Headline", 1)[1].split("\n## ", 1)[0]
    return {row["row"]: row for row in _markdown_rows(headline, "| row | env |")}


def paper_values(paper_figures_md: Path = PAPER_FIGURES_MD) -> dict[str, str]:
    """
    :param paper_figures_md: ``benchmarks/results/paper_figures.md``.
    :return: The paper's final value (read from its figures) by row name, where a figure gives one.
    """
    values: dict[str, str] = {}
    for row in _markdown_rows(paper_figures_md.read_text(), "| line | row |"):
        if row.get("paper"):
            values.setdefault(row["row"], row["paper"])
    return values


def _number(value: Any) -> str:
    return "—" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.2f}"


def short_table() -> str:
    """
    :return: The README's results table (Markdown): :data:`HEADLINE_ROWS`, each row's latest block.
    """
    blocks, criteria, paper = latest_blocks(), headline_criteria(), paper_values()
    lines = [
        "| env | row | seeds meeting its criterion | mean | paper | exact optimum | differs from the paper's settings |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, notes in HEADLINE_ROWS.items():
        block = blocks.loc[name]
        note = notes[int(block["block"])] if isinstance(notes, dict) else notes
        criterion = criteria[name]["criterion"]
        lines.append(
            f"| {block['env'].removeprefix('Capped').removesuffix('-v0')} | `{name}` | {block['successes']}/{block['done']} "
            f"({criterion}) | {_number(block['mean'])} | {paper.get(name, '—')} | {_number(block['optimum'])} | {note} |"
        )
    return "\n".join(lines)


def full_table() -> str:
    """
    :return: Every row's latest block (Markdown), in ``evaluation.csv``'s order, with the criterion and target.
    """
    blocks, criteria, paper = latest_blocks(), headline_criteria(), paper_values()
    lines = [
        "| row | env | algorithm | block | criterion | seeds meeting it | mean | paper | exact optimum | target | met |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, block in blocks.iterrows():
        row = criteria.get(str(name), {})
        lines.append(
            f"| `{name}` | {block['env']} | `{block['algo']}` | {block['block']} | {row.get('criterion', '—')} | "
            f"{block['successes']}/{block['done']} | {_number(block['mean'])} | {paper.get(str(name), '—')} | "
            f"{_number(block['optimum'])} | {row.get('target', '—')} | {row.get('met', '—')} |"
        )
    return "\n".join(lines)


def write_generated(out_dir: Path) -> None:
    """
    Write ``results_short.md`` and ``results_full.md`` (included by ``docs/results.md``).

    :param out_dir: ``docs/_generated``.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    for name, table in (("results_short.md", short_table()), ("results_full.md", full_table())):
        path = out_dir / name
        if not path.is_file() or path.read_text() != table + "\n":  # unchanged files keep Sphinx's cache valid
            path.write_text(table + "\n")


def setup(app: Any) -> dict[str, Any]:
    """
    Sphinx extension: generate the tables when the build starts.

    :param app: The Sphinx application.
    :return: Extension metadata.
    """
    app.connect("builder-inited", lambda app: write_generated(Path(app.srcdir) / "_generated"))
    return {"parallel_read_safe": True, "parallel_write_safe": True}


if __name__ == "__main__":
    print(short_table())
