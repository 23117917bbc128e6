"""One training run (:class:`Run`): which RL Zoo command it is, where it writes, and running it here (:func:`run_one`).

``benchmarks.runner.grid`` runs grids of them (locally, resumably, one process per core),
``benchmarks.runner.ray_runner`` on a Ray cluster, ``benchmarks.evaluation.blocks`` the fresh-seed blocks,
``benchmarks.studies`` the screens and studies. A run may start from another run's final model (the paper's Lunar
Lander lines that need the risk-neutral policy: Return Capping (offset) continues training it, MIX mixes it in);
that run must be done first, on this machine.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import yaml

from benchmarks.paths import HYPERPARAMS_DIR, REPO_ROOT
from benchmarks.runner.execute import DONE_MARKER, execute

__all__ = [
    "CAPPED_ALGOS",
    "MIN_CAPS",
    "MIXING_ALGOS",
    "Run",
    "is_done",
    "repo_relative",
    "run_one",
    "yaml_entry",
    "yaml_rows",
]

#: The paper's three minimum caps per env (raw return units): C^M = VaR_α(π*), CVaR_α(expected-value policy),
#: and the conservative / random policy's CVaR (hyperparameters.md, Return Capping table).
MIN_CAPS: dict[str, tuple[float, ...]] = {
    "CappedBetting-v0": (16.0, -16.0, 0.0),
    "CappedAutonomousVehicle-v0": (27.0, 6.0, -256.0),
    "CappedGuardedMaze-v0": (-3.7, -54.0, -151.0),
    "CappedGuardedMazeDiscrete-v0": (-4.0, -40.0, -90.0),
    "CappedLunarLander-v0": (270.0, 200.0, -128.0),
}

#: Algorithms that take a ``min_cap`` (only these get minimum-cap variants).
CAPPED_ALGOS = ("capped_ppo", "maskable_capped_ppo")
#: Algorithms that take another run's model as the frozen policy they mix in (``-params risk_neutral_model:``),
#: not as the policy to continue training (RL Zoo's ``-i``).
MIXING_ALGOS = ("mix_cvar_pg",)


@dataclass(frozen=True)
class Run:
    """
    One training run of the grid.

    :param env: Gymnasium env id.
    :param algo: RL Zoo algorithm name.
    :param seed: Random seed.
    :param min_cap: Minimum cap passed as ``-params min_cap:X``; ``None`` keeps the YAML's (the ``default`` variant).
    :param env_kwargs: Env keyword arguments passed as RL Zoo's ``--env-kwargs key:value`` (values as typed there,
        e.g. ``(("win_prob", "0.88"),)``); empty for the paper's env.
    :param n_timesteps: The run's own budget (RL Zoo's ``-n``); ``None`` keeps the YAML's ``n_timesteps``.
    :param start_from: A run whose final model this one starts from: for most algorithms the policy it continues to
        train (RL Zoo's ``-i``), for :data:`MIXING_ALGOS` the frozen policy it mixes in. It must be done first.
    """

    env: str
    algo: str
    seed: int
    min_cap: float | None = None
    env_kwargs: tuple[tuple[str, str], ...] = ()
    n_timesteps: int | None = None
    start_from: Run | None = None

    @property
    def variant(self) -> str:
        """
        Directory name of the variant: ``default``, or its parts joined by ``_``: ``offset_<algo>_<steps>`` (or
        ``mixing_<algo>_<steps>``) for a run started from another, ``steps_<N>`` for its own budget, ``min_cap_<X>``,
        and ``<key>_<value>`` per env keyword argument (e.g. ``win_prob_0.88``, ``min_cap_16_win_prob_0.88``).
        """
        parts = []
        if self.start_from is not None:
            source = self.start_from
            how = "mixing" if self.algo in MIXING_ALGOS else "offset"
            parts.append(f"{how}_{source.algo}_{source.n_timesteps if source.n_timesteps is not None else 'full'}")
        if self.n_timesteps is not None:
            parts.append(f"steps_{self.n_timesteps}")
        if self.min_cap is not None:
            parts.append(f"min_cap_{self.min_cap:g}")
        parts += [f"{key}_{value}" for key, value in self.env_kwargs]
        return "_".join(parts) or "default"

    def record(self) -> dict:
        """The fields that name the run in its ``done.json`` / ``failed.json``."""
        return {"env": self.env, "algo": self.algo, "seed": self.seed, "variant": self.variant, "min_cap": self.min_cap}

    def directory(self, runs_dir: Path) -> Path:
        """
        The run's own folder (RL Zoo's ``-f``): ``runs_dir/env/algo/variant/seed_S``.

        :param runs_dir: Root of all runs.
        """
        return runs_dir / self.env / self.algo / self.variant / f"seed_{self.seed}"

    def final_model(self, runs_dir: Path) -> Path:
        """
        The run's final model, as RL Zoo saves it (``{folder}/{algo}/{env}_{N}/{env}.zip``, the newest ``N``).

        :param runs_dir: Root of all runs.
        :raises FileNotFoundError: If the run has not saved it (not run yet, or on another machine).
        """
        found = sorted((self.directory(runs_dir) / self.algo).glob(f"{self.env}_*/{self.env}.zip"))
        if not found:
            raise FileNotFoundError(
                f"{self.directory(runs_dir)} holds no final model ({self.algo}/{self.env}_N/{self.env}.zip): the run "
                "must finish on this machine before a run that starts from it"
            )
        return found[-1]

    def command(
        self, runs_dir: Path, n_timesteps: int | None = None, extra_params: Sequence[str] = (), eval_freq: int = -1
    ) -> list[str]:
        """
        The RL Zoo command line of the run.

        :param runs_dir: Root of all runs.
        :param n_timesteps: Override of the run's budget (``-n``), e.g. for smoke tests.
        :param extra_params: Further ``-params key:value`` items.
        :param eval_freq: RL Zoo's ``--eval-freq`` (``-1``: no evaluation during training, the grid's default).
        """
        cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", self.algo, "--env", self.env, "--seed", str(self.seed)]
        cmd += ["-f", repo_relative(self.directory(runs_dir)), "--eval-freq", str(eval_freq), "--vec-env", "dummy"]
        cmd += ["--num-threads", "1"]
        budget = n_timesteps if n_timesteps is not None else self.n_timesteps
        if budget is not None:
            cmd += ["-n", str(budget)]
        params = ([f"min_cap:{self.min_cap!r}"] if self.min_cap is not None else []) + list(extra_params)
        if self.start_from is not None:
            model = repo_relative(self.start_from.final_model(runs_dir))
            if self.algo in MIXING_ALGOS:
                params.append(f"risk_neutral_model:{model!r}")
            else:
                cmd += ["-i", model]
        if self.env_kwargs:
            cmd += ["--env-kwargs", *(f"{key}:{value}" for key, value in self.env_kwargs)]
        if params:
            cmd += ["-params", *params]
        return cmd


def repo_relative(path: Path) -> str:
    """
    A path relative to the repository root where it lies inside it (runs start there: ``command.txt`` stays
    portable), else as given.

    :param path: The path.
    """
    return str(path.relative_to(REPO_ROOT) if path.is_relative_to(REPO_ROOT) else path)


def yaml_rows(algo: str, hyperparams_dir: Path = HYPERPARAMS_DIR) -> dict:
    """
    The rows of this package's ``hyperparams/{algo}.yml`` (empty if the file does not exist yet).

    :param algo: RL Zoo algorithm name.
    :param hyperparams_dir: Folder of the YAML files.
    """
    path = hyperparams_dir / f"{algo}.yml"
    if not path.is_file():
        return {}
    with path.open() as file:
        return yaml.safe_load(file) or {}


def yaml_entry(algo: str, env: str, hyperparams_dir: Path = HYPERPARAMS_DIR) -> dict:
    """
    The row an env trains with in ``hyperparams/{algo}.yml``: its own, else the file's ``default`` one.

    :param algo: RL Zoo algorithm name.
    :param env: Env id.
    :param hyperparams_dir: Folder of the YAML files.
    """
    entries = yaml_rows(algo, hyperparams_dir)
    return entries.get(env) or entries["default"]


def policy_kwargs_of(entry: dict) -> dict:
    """
    A YAML row's ``policy_kwargs`` as the dict RL Zoo passes to the algorithm (the zoo evaluates the string with
    ``nn`` in scope, as here).

    :param entry: The row (:func:`yaml_entry`).
    :return: The policy's keyword arguments (empty if the row has none).
    """
    from torch import nn  # here: the runner's other functions do not need torch

    kwargs = entry.get("policy_kwargs", {})
    return dict(eval(kwargs, {"dict": dict, "nn": nn})) if isinstance(kwargs, str) else dict(kwargs)


def is_done(run: Run, runs_dir: Path) -> bool:
    """
    Whether the run finished successfully (its ``done.json`` exists with return code 0).

    :param run: The run.
    :param runs_dir: Root of all runs.
    """
    marker = run.directory(runs_dir) / DONE_MARKER
    if not marker.is_file():
        return False
    try:
        return json.loads(marker.read_text()).get("returncode") == 0
    except json.JSONDecodeError:
        return False


def run_one(
    run: Run, runs_dir: Path, n_timesteps: int | None = None, extra_params: Sequence[str] = (), eval_freq: int = -1
) -> dict:
    """
    Train one run from scratch (deleting any unfinished attempt) and write its ``done.json`` if it succeeds.

    :param run: The run.
    :param runs_dir: Root of all runs.
    :param n_timesteps: Override of the YAML's ``n_timesteps``.
    :param extra_params: Further ``-params key:value`` items.
    :param eval_freq: RL Zoo's ``--eval-freq`` (``-1``: none).
    :return: The marker's content (``returncode`` non-zero on failure; then ``failed.json`` is written instead), or
        ``{"skipped": ...}`` if another grid process is running this very run (``{run folder}.lock``).
    """
    directory = run.directory(runs_dir)
    lock = _acquire_lock(directory)
    if lock is None:
        return {"returncode": None, "wall_time_s": 0.0, "skipped": "running in another grid process"}
    try:
        # Checked again under the lock: another grid process may have finished this run since this grid listed it
        # as to do (two grids over overlapping runs), and training would delete its results.
        if is_done(run, runs_dir):
            return {"returncode": None, "wall_time_s": 0.0, "skipped": "finished by another grid process"}
        return _train(run, directory, runs_dir, n_timesteps, extra_params, eval_freq)
    finally:
        lock.unlink(missing_ok=True)


def _acquire_lock(directory: Path) -> Path | None:
    """Take ``{run folder}.lock`` (holding this process's pid), or ``None`` if a live grid process holds it."""
    lock = directory.with_name(directory.name + ".lock")
    lock.parent.mkdir(parents=True, exist_ok=True)
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            try:
                os.kill(int(lock.read_text() or "0"), 0)
                return None  # its owner is alive
            except (ProcessLookupError, ValueError):
                lock.unlink(missing_ok=True)  # a stale lock of a stopped grid
                continue
            except PermissionError:
                return None
        with os.fdopen(fd, "w") as file:
            file.write(str(os.getpid()))
        return lock
    return None


def _train(
    run: Run, directory: Path, runs_dir: Path, n_timesteps: int | None, extra_params: Sequence[str], eval_freq: int = -1
) -> dict:
    """
    Train one run into ``directory`` (deleting what is there) and write its ``done.json``, or ``failed.json``.

    :param run: The run.
    :param directory: Its folder (``run.directory(runs_dir)``).
    :param runs_dir: Root of the runs.
    :param n_timesteps: Override of the YAML's ``n_timesteps``.
    :param extra_params: Further ``-params key:value`` items.
    :param eval_freq: RL Zoo's ``--eval-freq``.
    :return: The record written.
    """
    cmd = run.command(runs_dir, n_timesteps, extra_params, eval_freq)
    return execute(cmd, directory, REPO_ROOT, run.record())
