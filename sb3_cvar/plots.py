"""CVaR learning curves of RL Zoo runs, in the spirit of the zoo's ``plot_train``: batch CVaR and eval CVaR over env steps.

    python -m sb3_cvar.plots -f logs --algo capped_ppo --env CappedBetting-v0              # to the screen
    python -m sb3_cvar.plots -f logs --algo capped_ppo cvar_ppo --env CappedBetting-v0 -o curve.png

For each run folder ``{folder}/{algo}/{env}_{N}`` (all of them, or ``--exp-id N ...``):

- **batch CVaR** (the paper's training metric, ``rollout/cvar``): the CVaR_α of the raw returns of the episodes that
  ended in each rollout, from the run's Monitor files (``{i}.monitor.csv``, one per env copy) and its
  ``n_envs`` × ``n_steps`` from ``config.yml``; drawn at the env step where the rollout ends;
- **eval CVaR**: from ``evaluations.npz`` (the CVaR the zoo's evaluation records for this package's algorithms, or
  the CVaR of its ``results`` otherwise) or else ``cvar_evaluations.npz`` (:class:`~sb3_cvar.callbacks.CVaREvalCallback`);
- the **exact optimum** CVaR_α as a horizontal black line where :mod:`sb3_cvar.exact` has it (for the env keywords
  of the run).

α is ``--alpha``, else the run's ``cvar_alpha`` (its row). Needs matplotlib: ``pip install "sb3-cvar[plots]"`` (the
extra also has seaborn, for the zoo's own ``python -m rl_zoo3.cli plot_train``).
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from sb3_cvar.common.risk import check_alpha, cvar

__all__ = ["OPTIMUM_COLOR", "RunCurves", "batch_cvar", "eval_cvar", "find_runs", "load_run", "main", "plot_runs"]

#: Colour of the exact-optimum line (no run's curve uses it).
OPTIMUM_COLOR = "#000000"

#: SB3 PPO's default ``n_steps``, for a run whose ``config.yml`` does not set it.
SB3_DEFAULT_N_STEPS = 2048


@dataclass
class RunCurves:
    """
    The CVaR curves of one run.

    :param name: Label (``algo/folder``).
    :param alpha: CVaR level of the curves.
    :param batch_steps: Env steps at the end of each rollout with a finished episode.
    :param batch_cvar: CVaR_α of the episodes that ended in that rollout.
    :param eval_steps: Env steps of each evaluation.
    :param eval_cvar: CVaR_α of that evaluation's episodes.
    :param env_kwargs: The run's env keywords (for the exact optimum).
    """

    name: str
    alpha: float
    batch_steps: np.ndarray
    batch_cvar: np.ndarray
    eval_steps: np.ndarray
    eval_cvar: np.ndarray
    env_kwargs: dict[str, Any] = field(default_factory=dict)


def find_runs(folder: str | os.PathLike, algo: str, env_id: str, exp_ids: Sequence[int] | None = None) -> list[Path]:
    """
    The run folders of ``algo`` on ``env_id`` under an RL Zoo log folder, in run-id order.

    :param folder: The zoo's ``-f`` folder (e.g. ``logs``).
    :param algo: RL Zoo algorithm name.
    :param env_id: Env id (as in the folder names, e.g. ``CappedBetting-v0``).
    :param exp_ids: Run ids to keep (``None``: all).
    :return: The folders ``{folder}/{algo}/{env_id}_{N}`` (with the zoo's optional ``_{uuid}`` suffix).
    """
    root = Path(folder) / algo
    pattern = re.compile(rf"^{re.escape(env_id)}_(\d+)(_.*)?$")
    runs = []
    for path in root.iterdir() if root.is_dir() else ():
        match = pattern.match(path.name)
        if path.is_dir() and match and (exp_ids is None or int(match.group(1)) in exp_ids):
            runs.append((int(match.group(1)), path))
    return [path for _, path in sorted(runs)]


def _read_yaml(path: Path) -> dict[str, Any]:
    if not path.is_file():
        return {}
    with path.open() as file:
        return dict(yaml.load(file, Loader=yaml.UnsafeLoader) or {})  # the zoo writes OrderedDicts with python tags


def _monitor_episodes(path: Path) -> tuple[np.ndarray, np.ndarray]:
    returns, lengths = [], []
    with path.open() as file:
        next(file)  # the '#{json}' line
        for row in csv.DictReader(file):
            returns.append(float(row["r"]))
            lengths.append(int(row["l"]))
    return np.array(returns, dtype=np.float64), np.array(lengths, dtype=np.int64)


def batch_cvar(run_dir: str | os.PathLike, alpha: float, n_envs: int, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """
    CVaR_α of the raw returns of the episodes that ended in each rollout (``rollout/cvar``), from Monitor files.

    Env copy ``i`` runs in lockstep with the others, so its episode that ends on its ``c``-th step ends in rollout
    ``(c - 1) // n_steps``, which ends at env step ``(rollout + 1) * n_steps * n_envs``.

    :param run_dir: The run folder with ``*.monitor.csv`` files (one per env copy).
    :param alpha: CVaR level in ``(0, 1]``.
    :param n_envs: Env copies of the run (positive).
    :param n_steps: Steps per env copy per rollout (positive).
    :return: ``(env_steps, cvars)`` for the rollouts in which at least one episode ended.
    """
    alpha = check_alpha(alpha, "alpha")
    for name, value in (("n_envs", n_envs), ("n_steps", n_steps)):
        if int(value) != value or value < 1:
            raise ValueError(f"{name} must be a positive integer, got {value!r}")
    by_rollout: dict[int, list[np.ndarray]] = {}
    for path in sorted(Path(run_dir).glob("*.monitor.csv")):
        returns, lengths = _monitor_episodes(path)
        rollouts = (np.cumsum(lengths) - 1) // n_steps
        for rollout in np.unique(rollouts):
            by_rollout.setdefault(int(rollout), []).append(returns[rollouts == rollout])
    keys = sorted(by_rollout)
    steps = np.array([(key + 1) * n_steps * n_envs for key in keys], dtype=np.int64)
    values = np.array([cvar(np.concatenate(by_rollout[key]), alpha) for key in keys], dtype=np.float64)
    return steps, values


def eval_cvar(run_dir: str | os.PathLike, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """
    CVaR_α of each evaluation of a run: ``evaluations.npz`` (its ``cvar`` if recorded at this α, else the CVaR of
    its ``results``), else ``cvar_evaluations.npz`` (:class:`~sb3_cvar.callbacks.CVaREvalCallback`'s).

    :param run_dir: The run folder.
    :param alpha: CVaR level in ``(0, 1]``.
    :return: ``(env_steps, cvars)``; empty arrays if the run has no evaluations.
    """
    alpha = check_alpha(alpha, "alpha")
    run_dir = Path(run_dir)
    zoo, ours = run_dir / "evaluations.npz", run_dir / "cvar_evaluations.npz"
    if zoo.is_file():
        with np.load(zoo) as data:
            steps = data["timesteps"].astype(np.int64)
            if "cvar" in data and "alpha" in data and math.isclose(float(data["alpha"]), alpha, rel_tol=1e-9):
                return steps, data["cvar"].astype(np.float64)
            return steps, np.array([cvar(row, alpha) for row in data["results"]], dtype=np.float64)
    if ours.is_file():
        with np.load(ours) as data:
            steps = data["timesteps"].astype(np.int64)
            matches = np.flatnonzero(np.isclose(data["alphas"], alpha, rtol=1e-9, atol=0.0))
            if matches.size:
                return steps, data["cvar"][:, matches[0]].astype(np.float64)
            return steps, np.array([cvar(row, alpha) for row in data["returns"]], dtype=np.float64)
    return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.float64)


def load_run(run_dir: str | os.PathLike, env_id: str, alpha: float | None = None, name: str | None = None) -> RunCurves:
    """
    Read one run's batch and eval CVaR curves.

    :param run_dir: The run folder ``{folder}/{algo}/{env_id}_{N}``.
    :param env_id: The env id (for ``{run_dir}/{env_id}/config.yml`` and ``args.yml``).
    :param alpha: CVaR level in ``(0, 1]``; ``None``: the run's ``cvar_alpha`` (``config.yml``).
    :param name: Label (``None``: ``{algo}/{run folder name}``).
    :return: The curves.
    :raises ValueError: If ``alpha`` is ``None`` and the run has no ``cvar_alpha`` (e.g. a ``ppo`` run).
    """
    run_dir = Path(run_dir)
    config = _read_yaml(run_dir / env_id / "config.yml")
    args = _read_yaml(run_dir / env_id / "args.yml")
    if alpha is None:
        if config.get("cvar_alpha") is None:
            raise ValueError(f"{run_dir} has no cvar_alpha in its config.yml (not an sb3-cvar run?): pass --alpha in (0, 1]")
        alpha = config["cvar_alpha"]
    alpha = check_alpha(alpha, "alpha")
    n_monitors = len(list(run_dir.glob("*.monitor.csv")))
    n_envs = int(config.get("n_envs", max(n_monitors, 1)))
    n_steps = int(config.get("n_steps", SB3_DEFAULT_N_STEPS))
    batch_steps, batch_values = batch_cvar(run_dir, alpha, n_envs, n_steps)
    eval_steps, eval_values = eval_cvar(run_dir, alpha)
    env_kwargs = dict(config.get("env_kwargs") or {})
    if args.get("env_kwargs"):
        env_kwargs = dict(args["env_kwargs"])  # the zoo's rule: --env-kwargs replace the row's
    return RunCurves(
        name or f"{run_dir.parent.name}/{run_dir.name}", alpha, batch_steps, batch_values, eval_steps, eval_values, env_kwargs
    )


def plot_runs(runs: Sequence[RunCurves], env_id: str, optimum: bool = True, fig: Any = None, title: str | None = None) -> Any:
    """
    Draw batch CVaR (thin) and eval CVaR (thick, with markers) over env steps, one colour per run, and the exact
    optimum as a black horizontal line (one per distinct optimum of the runs' α and env keywords).

    :param runs: The runs (non-empty; all at the same α).
    :param env_id: The env id (title, exact optimum).
    :param optimum: Draw the exact optimum where :mod:`sb3_cvar.exact` has it.
    :param fig: A matplotlib figure to draw in (``None``: a new ``matplotlib.figure.Figure``, no pyplot).
    :param title: Title (``None``: the env id).
    :return: The figure. Its axes' lines carry ``gid`` ``"batch"``, ``"eval"`` and ``"optimum"``.
    """
    from matplotlib.figure import Figure

    from sb3_cvar.zoo.enjoy import exact_optimum

    if not runs:
        raise ValueError("runs must name at least one run")
    alphas = {run.alpha for run in runs}
    if len(alphas) != 1:
        raise ValueError(f"runs must share one CVaR level, got {sorted(alphas)}: pass --alpha")
    (alpha,) = alphas
    fig = fig if fig is not None else Figure(figsize=(8, 5), dpi=100)
    ax = fig.add_subplot(1, 1, 1)
    colors = [f"C{i % 10}" for i in range(len(runs))]
    for run, color in zip(runs, colors, strict=True):
        if run.batch_steps.size:
            ax.plot(run.batch_steps, run.batch_cvar, color=color, linewidth=0.8, alpha=0.6,
                    label=f"{run.name} batch", gid="batch")  # fmt: skip
        if run.eval_steps.size:
            ax.plot(run.eval_steps, run.eval_cvar, color=color, linewidth=2.0, marker="o", markersize=3,
                    label=f"{run.name} eval", gid="eval")  # fmt: skip
    if optimum:
        seen: set[float] = set()
        for run in runs:
            exact = exact_optimum(env_id, alpha, run.env_kwargs)
            if exact is None or round(exact.cvar, 9) in seen:
                continue
            seen.add(round(exact.cvar, 9))
            ax.axhline(exact.cvar, color=OPTIMUM_COLOR, linewidth=1.5, zorder=5, gid="optimum",
                       label=f"exact optimum CVaR_{alpha:g} = {exact.cvar:.3f}")  # fmt: skip
    ax.set_xlabel("env steps")
    ax.set_ylabel(f"CVaR_{alpha:g} of episode returns")
    ax.set_title(title or f"{env_id}: batch (training rollouts) and evaluation CVaR_{alpha:g}")
    ax.grid(True, alpha=0.3)
    if ax.get_lines():
        ax.legend(fontsize="small", loc="best")
    return fig


def _parse(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("-f", "--folder", default="logs", help="RL Zoo log folder (train's -f)")
    parser.add_argument("--algo", nargs="+", required=True, help="RL Zoo algorithm name(s)")
    parser.add_argument("--env", required=True, help="env id")
    parser.add_argument("--exp-id", type=int, nargs="+", default=None, help="run ids (default: every run)")
    parser.add_argument("--alpha", type=float, default=None, help="CVaR level in (0, 1] (default: the runs' cvar_alpha)")
    parser.add_argument("--no-optimum", action="store_true", help="do not draw the exact optimum")
    parser.add_argument("-o", "--output", default=None, help="write the figure to this file (PNG, ...) instead of showing it")
    args = parser.parse_args(argv)
    if args.alpha is not None and not 0.0 < args.alpha <= 1.0:
        parser.error(f"--alpha must be in (0, 1], got {args.alpha}")
    return args


def main(argv: Sequence[str] | None = None) -> None:
    """
    Command line: see the module docstring (``python -m sb3_cvar.plots --help``).

    :param argv: Arguments (``None``: ``sys.argv[1:]``).
    """
    args = _parse(argv)
    try:
        import matplotlib
    except ImportError:
        raise SystemExit('python -m sb3_cvar.plots needs matplotlib: pip install "sb3-cvar[plots]"') from None
    runs = []
    for algo in args.algo:
        found = find_runs(args.folder, algo, args.env, args.exp_id)
        if not found:
            ids = "" if args.exp_id is None else f" with id {' '.join(map(str, args.exp_id))}"
            raise SystemExit(f"no run of {algo} on {args.env}{ids} in {Path(args.folder) / algo} (folders {args.env}_<N>)")
        try:
            runs += [load_run(path, args.env, args.alpha, name=f"{algo}/{path.name}") for path in found]
        except ValueError as error:
            raise SystemExit(str(error)) from None
    if args.output is not None:
        fig = plot_runs(runs, args.env, optimum=not args.no_optimum)
        fig.savefig(args.output)
        print(f"wrote {args.output}")
        return
    import matplotlib.pyplot as plt

    plot_runs(runs, args.env, optimum=not args.no_optimum, fig=plt.figure(figsize=(8, 5)))
    if matplotlib.get_backend().lower() == "agg":
        print("no display (matplotlib backend agg): pass -o FILE.png to save the figure")
    plt.show()


if __name__ == "__main__":
    main()
