"""The anchor (issue 41, step 1): the paper's code and ours from scratch on the continuous Guarded Maze, side by side.

Both sides run the paper's appendix row (α 0.05, η 0.2, minimum cap −151 = initial cap, 10,000 env steps per update,
6 epochs of minibatches of 50, lr 1e-3, 1M steps), unmasked as the paper's code is on this maze, on two variants:
the reference code's own guard (present with probability 0.05, fixed cost 64, only the first 32 steps penalised)
and the paper's text's (0.2, Exponential(32), every step penalised). Every update records the batch CVaR_0.05, the
cap applied to that batch and the fraction of the batch's episodes that touched the guard cell (guard present or
not): the guard route. The question it answers: does Return Capping commit to the guard route early in the paper's
code too, or only in ours?

- **ours**: ``python -m rl_zoo3.train --algo capped_ppo --env CappedGuardedMaze-v0 --seed S --conf-file
  benchmarks/anchor_row.yml`` (the paper's row through SB3's PPO update, nothing added, pinned in that file: it was
  the shipped row when the anchor began; the reference guard adds ``--env-kwargs penalty_steps:32 guard_prob:0.05
  fixed_guard_cost:64.0``),
  with :class:`UpdateLog` as its callback (it reads the infos and the cap; training is unchanged).
- **reference**: the paper's code (``HarryMJMead/cvar-return-capping``, a clone outside this repository, run in its
  own venv: ``../shared/notes/reference_code.md``), ``main.py`` with the overrides of :func:`reference_command`; its
  ``logger.debug(wandb_log_dict)`` made ``logger.info`` and two entries added to that dict before it is printed: the
  fraction of the batch's episodes whose final ``info["path"]`` is −1 (its guard cell touched) as
  ``'Guard fraction'`` and the batch's episode count as ``'Episodes'``. Nothing else changes; its torch is seeded
  by ``policy.seed``, its env is not seeded (as in the paper).

Commands::

    python -m benchmarks.anchor run ours --guard reference --seeds 0 1 2 3 4
    python -m benchmarks.anchor run reference --guard paper --seeds 0 1 2 --code ~/refcode --python ~/refvenv/bin/python
    python -m benchmarks.anchor collect      # results/anchor.csv, anchor_curves.csv, anchor.md

Runs live under ``benchmarks/anchor/<side>_<guard>/seed_S`` (not committed), each with ``train.log`` and
``done.json``; ours also ``updates.csv``. An unfinished run is collected too (``status`` says so): how a run starts
is what the anchor is about.
"""

from __future__ import annotations

import argparse
import ast
import csv
import math
import re
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from stable_baselines3.common.callbacks import BaseCallback

from benchmarks.paths import ANCHOR_DIR, REPO_ROOT, RESULTS_DIR
from benchmarks.runner.execute import DONE_MARKER, execute
from sb3_cvar.common.risk import cvar

__all__ = [
    "GUARDS",
    "OUR_ROW",
    "SHIPPED",
    "UpdateLog",
    "collect",
    "main",
    "our_command",
    "parse_reference_log",
    "reference_command",
    "shipped_row",
    "summarise",
]

ENV_ID = "CappedGuardedMaze-v0"
ALPHA = 0.05
#: A run is guard-avoiding when its last-10 batch CVaR is at least this (the maze rows' criterion).
GUARD_AVOIDING = -20.0
#: A run has committed to the guard route from the first update after which every batch sends at least this
#: fraction of its episodes through the guard cell.
COMMIT_FRACTION = 0.5
#: The early phase: the first updates, while the cap climbs from the minimum cap (200k env steps at this row).
EARLY_UPDATES = 20
#: The paper's reward normalisation (the reference code's returns and caps are in /256 units).
REFERENCE_SCALE = 256.0
#: Our side's row: the paper's appendix row through SB3's PPO update (RL Zoo ``--conf-file``).
OUR_ROW = Path(__file__).with_name("anchor_row.yml")
CURVE_COLUMNS = ["update", "env_steps", "n_episodes", "batch_cvar", "cap", "guard_fraction"]

#: Per guard variant: our env's ``--env-kwargs`` and the reference code's ``env.`` overrides of its
#: ``guarded_maze_cesor`` config (its guard cost is ``guard_cost × 16``; ``rand_cost`` draws it exponentially).
GUARDS: dict[str, dict[str, tuple[tuple[str, str], ...]]] = {
    "reference": {
        "ours": (("penalty_steps", "32"), ("guard_prob", "0.05"), ("fixed_guard_cost", "64.0")),
        "reference": (),  # its config's defaults: 0.05, cost 4 × 16, deduction_limit 32
    },
    "paper": {
        "ours": (),  # the env's defaults are the paper's text
        "reference": (("guard_prob", "0.2"), ("rand_cost", "True"), ("guard_cost", "2"), ("deduction_limit", "161")),
    },
}
#: The paper's appendix row for Return Capping on this maze, in the reference code's terms (caps in /256 units).
_REFERENCE_ROW = (
    "policy.frames_per_batch=10000", "policy.epochs_per_batch=6", "policy.sub_batch_size=50", "policy.lr=1e-3",
    "policy.entropy_eps=1e-5", "num_steps=1000000", "cap_return=True", f"cap_alpha={ALPHA}", "cap_tau=0.2",
    f"initial_return_cap={-151 / REFERENCE_SCALE}", f"minimum_return_cap={-151 / REFERENCE_SCALE}",
)  # fmt: skip


class UpdateLog(BaseCallback):
    """
    Write one CSV line per rollout: env steps so far, the episodes that ended in it, their batch CVaR_α (mean of the
    worst ⌈nα⌉ returns, uncapped), the cap applied to the rollout and the fraction of those episodes whose final
    info has ``info_key`` true. It only reads ``infos`` (Monitor's ``episode`` entry) and the model's ``cap``, so
    training is unchanged.

    :param path: The CSV file (overwritten when training starts, one flushed line per update, so an interrupted run
        keeps its updates).
    :param alpha: The CVaR level (``None``: the model's ``cvar_alpha``).
    :param info_key: The info entry counted (the continuous maze's ``guard_visited``).
    """

    def __init__(self, path: str, alpha: float | None = None, info_key: str = "guard_visited") -> None:
        super().__init__()
        self.path = Path(path)
        self.alpha = alpha
        self.info_key = info_key
        self._returns: list[float] = []
        self._flags: list[bool] = []
        self._update = 0

    def _on_training_start(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with self.path.open("w", newline="") as file:
            csv.writer(file).writerow(CURVE_COLUMNS)

    def _on_rollout_start(self) -> None:
        self._returns, self._flags = [], []

    def _on_step(self) -> bool:
        for done, info in zip(self.locals["dones"], self.locals["infos"], strict=True):
            if done and "episode" in info:
                self._returns.append(float(info["episode"]["r"]))
                self._flags.append(bool(info.get(self.info_key, False)))
        return True

    def _on_rollout_end(self) -> None:
        self._update += 1
        alpha = self.alpha if self.alpha is not None else float(getattr(self.model, "cvar_alpha", ALPHA))
        row = [
            self._update,
            self.num_timesteps,
            len(self._returns),
            cvar(self._returns, alpha) if self._returns else math.nan,
            float(getattr(self.model, "cap", math.nan)),
            float(np.mean(self._flags)) if self._flags else math.nan,
        ]
        with self.path.open("a", newline="") as file:
            csv.writer(file).writerow(row)


def run_dir(side: str, guard: str, seed: int, root: Path | None = None) -> Path:
    """
    The folder of one anchor run.

    :param side: ``ours`` or ``reference``.
    :param guard: A key of :data:`GUARDS`.
    :param seed: The seed.
    :param root: Root of the anchor's runs (default ``benchmarks/anchor``).
    """
    return (ANCHOR_DIR if root is None else root) / f"{side}_{guard}" / f"seed_{seed}"


def our_command(guard: str, seed: int, directory: Path) -> list[str]:
    """
    RL Zoo's command for our side: the paper's row (:data:`OUR_ROW`), unmasked, with :class:`UpdateLog`.

    :param guard: A key of :data:`GUARDS`.
    :param seed: The seed.
    :param directory: The run's folder.
    """
    callback = f"callback:[{{'benchmarks.anchor.UpdateLog': {{'path': {str(directory / 'updates.csv')!r}}}}}]"
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "capped_ppo", "--env", ENV_ID, "--seed", str(seed)]
    cmd += ["-f", str(directory), "--eval-freq", "-1", "--vec-env", "dummy", "--num-threads", "1"]
    cmd += ["--conf-file", str(OUR_ROW.relative_to(REPO_ROOT))]  # run from the repository's root
    env_kwargs = GUARDS[guard]["ours"]
    if env_kwargs:
        cmd += ["--env-kwargs", *(f"{key}:{value}" for key, value in env_kwargs)]
    return [*cmd, "-params", callback]


def reference_command(guard: str, seed: int, directory: Path, python: str = "python") -> list[str]:
    """
    The paper's code's command (run in its clone's folder): its continuous maze (``env=guarded_maze_cesor``) with
    the appendix row, its torch seeded by ``policy.seed``.

    :param guard: A key of :data:`GUARDS`.
    :param seed: The seed.
    :param directory: The run's folder (Hydra's run dir).
    :param python: The interpreter of the paper's code's venv.
    """
    env = [f"env.{key}={value}" for key, value in GUARDS[guard]["reference"]]
    return [python, "main.py", "env=guarded_maze_cesor", *env, *_REFERENCE_ROW, f"policy.seed={seed}",
            f"hydra.run.dir={directory / 'hydra'}"]  # fmt: skip


_NUMPY_SCALAR = re.compile(r"np\.\w+\(([^()]*)\)")
_ANSI = re.compile(r"\x1b\[[0-9;]*m")


def parse_reference_log(text: str, initial_cap: float = -151.0) -> pd.DataFrame:
    """
    The reference code's per-update records (the dicts it prints) as :data:`CURVE_COLUMNS`, in raw return units.

    Its batch CVaR is its own: the mean of the worst ``max(int(n·α), 1)`` returns. It prints the cap *after* each
    update; ``cap`` here is the cap applied to the update's batch (the previous update's, ``initial_cap`` first).

    :param text: Its output (``train.log``).
    :param initial_cap: Its initial cap in raw units.
    """
    rows = []
    for line in _ANSI.sub("", text).splitlines():
        start = line.find("{'num_env_steps'")
        if start < 0:
            continue
        record: dict[str, Any] = ast.literal_eval(_NUMPY_SCALAR.sub(r"\1", line[start:].strip()))
        rows.append(record)
    caps = [initial_cap] + [float(r["Policy/Return Cap"]) for r in rows[:-1]]
    return pd.DataFrame(
        {
            "update": [int(r["num_updates"]) for r in rows],
            "env_steps": [int(r["num_env_steps"]) for r in rows],
            "n_episodes": [int(r["Episodes"]) for r in rows],
            "batch_cvar": [float(r[f"CVaR/CVaR: {ALPHA}"]) for r in rows],
            "cap": caps[: len(rows)],
            "guard_fraction": [float(r["Guard fraction"]) for r in rows],
        },
        columns=CURVE_COLUMNS,
    )


def commit_update(guard_fraction: Sequence[float], threshold: float = COMMIT_FRACTION) -> int | None:
    """
    The first update (1-based) from which every batch's guard fraction is at least ``threshold`` to the end, or
    ``None`` if the last one's is below it.

    :param guard_fraction: Per-update fractions, in order.
    :param threshold: The fraction.
    """
    fractions = np.asarray(guard_fraction, dtype=float)
    if len(fractions) == 0 or not fractions[-1] >= threshold:
        return None
    below = np.flatnonzero(~(fractions >= threshold))
    return int(below[-1]) + 2 if len(below) else 1


def summarise(curve: pd.DataFrame) -> dict[str, Any]:
    """
    One run's summary: its updates, last-10 batch CVaR, whether it is guard-avoiding, the highest guard fraction of
    its first :data:`EARLY_UPDATES` updates and the update it came at (how far it went onto the guard route early),
    the guard fraction of its last 10 updates, and the update and env steps from which it stayed on the guard route
    (``None``: it did not).

    :param curve: The run's per-update records (:data:`CURVE_COLUMNS`).
    """
    last = curve.tail(10)
    committed = commit_update(curve["guard_fraction"].tolist())
    last10 = float(last["batch_cvar"].mean()) if len(last) else math.nan
    early = curve["guard_fraction"].head(EARLY_UPDATES).to_numpy(dtype=float)
    return {
        "n_updates": len(curve),
        "env_steps": int(curve["env_steps"].iloc[-1]) if len(curve) else 0,
        "last10_batch_cvar": last10,
        "guard_avoiding": bool(last10 >= GUARD_AVOIDING),
        "early_peak_guard_fraction": float(early.max()) if len(early) else math.nan,
        "early_peak_update": int(early.argmax()) + 1 if len(early) else None,
        "last10_guard_fraction": float(last["guard_fraction"].mean()) if len(last) else math.nan,
        "committed_update": committed,
        "committed_env_steps": None if committed is None else int(curve["env_steps"].iloc[committed - 1]),
        "final_cap": float(curve["cap"].iloc[-1]) if len(curve) else math.nan,
    }


def _read_curve(side: str, directory: Path) -> pd.DataFrame:
    if side == "ours":
        path = directory / "updates.csv"
        return pd.read_csv(path) if path.is_file() else pd.DataFrame(columns=CURVE_COLUMNS)
    log = directory / "train.log"
    return parse_reference_log(log.read_text()) if log.is_file() else pd.DataFrame(columns=CURVE_COLUMNS)


def collect(
    root: Path | None = None, recorded: tuple[pd.DataFrame, pd.DataFrame] | None = None
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """
    Every anchor run found (finished or not): one summary row per run and the per-update curves.

    :param root: Root of the anchor's runs (default ``benchmarks/anchor``).
    :param recorded: ``(summary, curves)`` committed before (``results/anchor.csv``, ``anchor_curves.csv``): their
        runs whose folders are not here (another session's) are kept; ``None``: none.
    """
    summaries, curves = [], []
    base = ANCHOR_DIR if root is None else root
    for folder in sorted(base.glob("*_*/seed_*")):
        side, guard = folder.parent.name.split("_", 1)
        if side not in ("ours", "reference") or guard not in GUARDS:
            continue
        seed = int(folder.name.removeprefix("seed_"))
        curve = _read_curve(side, folder)
        if curve.empty:
            continue
        status = "done" if (folder / DONE_MARKER).is_file() else "unfinished"
        cpu = pd.read_json(folder / DONE_MARKER, typ="series")["cpu_time_s"] if status == "done" else math.nan
        summaries.append({"side": side, "guard": guard, "seed": seed, "status": status, **summarise(curve),
                          "cpu_time_s": cpu})  # fmt: skip
        curves.append(curve.assign(side=side, guard=guard, seed=seed))
    summary = pd.DataFrame(summaries)
    all_curves = pd.concat(curves, ignore_index=True) if curves else pd.DataFrame()
    old, old_curves = recorded if recorded is not None else (pd.DataFrame(), pd.DataFrame())
    if not old.empty:
        keys = ["side", "guard", "seed"]
        here = set(map(tuple, summary[keys].to_numpy().tolist())) if len(summary) else set()
        summary = pd.concat([old[[tuple(k) not in here for k in old[keys].to_numpy().tolist()]], summary])
        if not old_curves.empty:
            kept = old_curves[[tuple(k) not in here for k in old_curves[keys].to_numpy().tolist()]]
            all_curves = pd.concat([kept, all_curves], ignore_index=True)
    if not summary.empty:  # guards in GUARDS' order, the paper's code first (as in the table)
        order = {name: i for i, name in enumerate(GUARDS)} | {"reference": 0, "ours": 1}
        summary = summary.sort_values(["guard", "side", "seed"], key=lambda c: c.map(order) if c.name != "seed" else c)
        summary = summary.reset_index(drop=True)
    if not all_curves.empty:
        all_curves = all_curves[["side", "guard", "seed", *CURVE_COLUMNS]]
        all_curves = all_curves.sort_values(["guard", "side", "seed", "update"]).reset_index(drop=True)
    return summary, all_curves


def table(summary: pd.DataFrame) -> str:
    """
    The side-by-side Markdown table: per guard and side, the runs, how many are guard-avoiding and how many
    committed to the guard route (and when), with every run's last-10 batch CVaR.

    :param summary: :func:`collect`'s summary.
    """
    lines = [
        "| guard | code | runs (done) | early on the guard route (≥ 0.9 of a batch in the first 20 updates; peak at "
        "update) | guard-avoiding (last-10 CVaR ≥ −20) | on the guard route at the end (from update: env steps) "
        "| last-10 batch CVaR_0.05 per seed | mean |",
        "|---|---|---|---|---|---|---|---|",
    ]
    names = {"ours": "ours (`capped_ppo`)", "reference": "paper's code"}
    for guard in GUARDS:
        for side in ("reference", "ours"):
            rows = summary[(summary["side"] == side) & (summary["guard"] == guard)] if len(summary) else summary
            if rows.empty:
                continue
            done = int((rows["status"] == "done").sum())
            committed = rows[rows["committed_update"].notna()]
            when = ", ".join(f"{int(u)}: {int(s) // 1000}k" for u, s in
                             zip(committed["committed_update"], committed["committed_env_steps"], strict=True))  # fmt: skip
            values = " ".join(
                f"{v:.1f}" + ("" if status == "done" else f" (at {steps // 1000}k)")
                for v, status, steps in zip(rows["last10_batch_cvar"], rows["status"], rows["env_steps"], strict=True)
            )
            early = rows[rows["early_peak_guard_fraction"] >= 0.9]
            peaks = ", ".join(str(int(u)) for u in early["early_peak_update"])
            lines.append(
                f"| {guard} | {names[side]} | {len(rows)} ({done}) | {len(early)}/{len(rows)}{f' ({peaks})' if peaks else ''} "
                f"| {int(rows['guard_avoiding'].sum())}/{len(rows)} "
                f"| {len(committed)}/{len(rows)}{f' ({when})' if when else ''} | {values} "
                f"| {rows['last10_batch_cvar'].mean():.2f} |"
            )
    return "\n".join(lines) + "\n"


#: Per guard: the screen arm that ran our row with the reference code's PPO update, and the evaluation row that ships it.
SHIPPED: dict[str, tuple[str, str]] = {
    "paper": ("reference_update_maze_unmasked", "maze_paper_guard"),
    "reference": ("reference_update_reference_unmasked", "maze_reference_guard"),
}


def shipped_row(screens: pd.DataFrame, evaluation: pd.DataFrame) -> list[str]:
    """
    The lines of ``results/anchor.md`` on our row with the reference code's PPO update (the shipped ``capped_ppo``
    row since the anchor): per guard, its screen's seeds (the anchor's seeds) and its evaluation row's latest block.

    :param screens: ``results/screens.csv`` (``arm, seed, last10_batch_cvar, success, ...``).
    :param evaluation: ``results/evaluation.csv`` (``row, block, status, last10_batch_cvar, success, ...``).
    """
    lines = [
        "Our row with the reference code's PPO update instead of SB3's (rewards / 256, advantages standardised over "
        "the rollout and recomputed every epoch, a Huber value loss with weight 1, PyTorch's default initialisation; "
        "the shipped `capped_ppo` row since the anchor), same settings otherwise:",
        "",
        "| guard | runs | seeds | guard-avoiding (last-10 CVaR ≥ −20) | last-10 batch CVaR_0.05 per seed | mean |",
        "|---|---|---|---|---|---|",
    ]
    for guard, (arm, row) in SHIPPED.items():
        screen = screens[screens["arm"] == arm] if len(screens) else screens
        blocks = evaluation[(evaluation["row"] == row) & (evaluation["status"] == "done")] if len(evaluation) else evaluation
        latest = blocks[blocks["block"] == blocks["block"].max()] if len(blocks) else blocks
        for name, runs in ((f"screen `{arm}` (selection)", screen),
                           (f"block {int(latest['block'].iloc[0]) if len(latest) else ''} of `{row}`", latest)):  # fmt: skip
            if runs.empty:
                continue
            values = runs["last10_batch_cvar"]
            avoiding = int(runs["success"].astype(bool).sum())  # the row's criterion, as screens and blocks record it
            seeds = f"{int(runs['seed'].min())}-{int(runs['seed'].max())}"
            lines.append(f"| {guard} | {name} | {seeds} | {avoiding}/{len(runs)} | "
                         f"{' '.join(f'{v:.1f}' for v in values)} | {values.mean():.2f} |")  # fmt: skip
    return [*lines, ""] if len(lines) > 4 else []


def report(summary: pd.DataFrame, shipped: Sequence[str] = ()) -> str:
    """
    ``results/anchor.md``: what was run and how to run it again, the side-by-side table and every run.

    :param summary: :func:`collect`'s summary.
    :param shipped: :func:`shipped_row`'s lines (placed after the side-by-side table).
    """
    ours = " ".join(["python", *our_command("paper", 0, Path("DIR"))[1:-2]])
    theirs = " ".join(reference_command("paper", 0, Path("DIR"))[1:])
    lines = [
        "# The anchor: the paper's code and ours, same settings, same seeds",
        "",
        "Return Capping from scratch on the continuous Guarded Maze at the paper's appendix row (α 0.05, η 0.2, minimum",
        "and initial cap −151, 10,000 env steps per update, 6 epochs of minibatches of 50, lr 1e-3, 1M steps),",
        "**unmasked** on both sides, as the paper's code is on this maze, on two guards: the reference code's own",
        "(present with probability 0.05, cost 64, only the first 32 steps penalised) and the paper's text's (0.2,",
        "Exponential(32), every step penalised). Seeds below 1000 (selection seeds). Per update: the batch CVaR_0.05 of",
        "the update's own episodes (each side's own estimator), the cap applied to it and the fraction of its episodes",
        "that touched the guard cell (guard present or not). A run is *guard-avoiding* when its last-10 batch CVaR is at",
        f"least {GUARD_AVOIDING:g}; it is *on the guard route at the end* from the first update after which every batch",
        f"sends at least {COMMIT_FRACTION:g} of its episodes through the guard cell (the update and its env steps in",
        "brackets). An unfinished run (stopped for compute) is shown at the steps it reached.",
        "",
        f"- ours: `{ours} -params callback:[...UpdateLog...]` (`python -m benchmarks.anchor run ours --guard paper",
        "  --seeds ...`; the reference guard adds `--env-kwargs penalty_steps:32 guard_prob:0.05 fixed_guard_cost:64.0`).",
        "- the paper's code (`HarryMJMead/cvar-return-capping` at 29efde3, its own venv with torchrl 0.7.2), in its",
        f"  folder: `{theirs}` (`python -m benchmarks.anchor run reference --guard paper --seeds ... --code CLONE",
        "  --python VENV_PYTHON`; the reference guard drops the four `env.` overrides). Its `main.py` prints each",
        "  update's dict with `logger.info` instead of `logger.debug`, with two entries added to it: the fraction of",
        "  the batch's episodes whose final `info['path']` is −1, and their number. Nothing else is changed.",
        "",
        table(summary).rstrip("\n"),
        "",
        *shipped,
        "Every run:",
        "",
        "| guard | code | seed | status | updates | early peak guard fraction (update) | last-10 batch CVaR "
        "| last-10 guard fraction | on the guard route from update | final cap | CPU s |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    names = {"ours": "ours", "reference": "paper's code"}
    for row in summary.itertuples():
        committed = "—" if pd.isna(row.committed_update) else f"{int(row.committed_update)}"
        cpu = "—" if pd.isna(row.cpu_time_s) else f"{row.cpu_time_s:.0f}"
        early = f"{row.early_peak_guard_fraction:.2f} ({row.early_peak_update})"
        lines.append(f"| {row.guard} | {names[str(row.side)]} | {row.seed} | {row.status} | {row.n_updates} "
                     f"| {early} | {row.last10_batch_cvar:.2f} | {row.last10_guard_fraction:.2f} | {committed} "
                     f"| {row.final_cap:.1f} | {cpu} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def run(side: str, guard: str, seeds: Sequence[int], code: Path | None = None, python: str = "python",
        root: Path | None = None) -> int:  # fmt: skip
    """
    Run one side's seeds in turn (a finished run is skipped; an unfinished one starts again).

    :param side: ``ours`` or ``reference``.
    :param guard: A key of :data:`GUARDS`.
    :param seeds: Selection seeds (below 1000).
    :param code: The paper's code's clone (``reference`` only).
    :param python: The interpreter of its venv (``reference`` only).
    :param root: Root of the anchor's runs.
    :return: The number of failed runs.
    """
    if any(not 0 <= seed < 1000 for seed in seeds):
        raise ValueError(f"the anchor uses selection seeds in [0, 1000); got {list(seeds)}")
    if side == "reference" and (code is None or not (code / "main.py").is_file()):
        raise ValueError(f"--code must be a clone of the paper's code (a folder with main.py), got {code}")
    failures = 0
    for seed in seeds:
        directory = run_dir(side, guard, seed, root)
        if (directory / DONE_MARKER).is_file():
            continue
        if side == "ours":
            cmd, cwd = our_command(guard, seed, directory), REPO_ROOT
        else:
            assert code is not None
            cmd, cwd = reference_command(guard, seed, directory, python), code
        record = execute(cmd, directory, cwd, {"side": side, "guard": guard, "seed": seed})
        failures += record["returncode"] != 0
    return failures


def main(argv: Sequence[str] | None = None) -> int:
    """
    Command-line entry point (see the module docstring).

    :param argv: Arguments (``sys.argv[1:]`` when ``None``).
    """
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    run_parser = commands.add_parser("run", help="run one side's seeds on one guard, one after another")
    run_parser.add_argument("side", choices=["ours", "reference"])
    run_parser.add_argument("--guard", choices=sorted(GUARDS), required=True)
    run_parser.add_argument("--seeds", nargs="+", type=int, required=True)
    run_parser.add_argument("--code", type=Path, help="the paper's code's clone (reference only)")
    run_parser.add_argument("--python", default="python", help="its venv's interpreter (reference only)")
    commands.add_parser("collect", help="write results/anchor.csv, anchor_curves.csv and anchor.md")
    args = parser.parse_args(argv)
    if args.command == "run":
        return 1 if run(args.side, args.guard, args.seeds, args.code, args.python) else 0
    paths = RESULTS_DIR / "anchor.csv", RESULTS_DIR / "anchor_curves.csv"
    recorded = tuple(pd.read_csv(path) if path.is_file() else pd.DataFrame() for path in paths)
    summary, curves = collect(recorded=(recorded[0], recorded[1]))
    summary.to_csv(RESULTS_DIR / "anchor.csv", index=False)
    curves.to_csv(RESULTS_DIR / "anchor_curves.csv", index=False, float_format="%.4f")
    screens, evaluation = (pd.read_csv(RESULTS_DIR / name) for name in ("screens.csv", "evaluation.csv"))
    (RESULTS_DIR / "anchor.md").write_text(report(summary, shipped_row(screens, evaluation)))
    print(table(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
