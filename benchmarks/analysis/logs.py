"""Reading the grid's runs from disk: SB3 Monitor files and the run folders ``benchmarks.runner.grid`` writes.

Part of the benchmark metrics (``python -m benchmarks.analysis.metrics``); nothing here computes a statistic.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import pandas as pd
import yaml
from gymnasium.envs.registration import registry

from benchmarks.runner.execute import DONE_MARKER

__all__ = ["RunLogs", "discover", "read_monitor", "sb3_log_rows"]


def sb3_log_rows(path: Path | str) -> list[dict[str, float]]:
    """
    The SB3 logger tables a run printed (RL Zoo's ``verbose=1`` stdout, kept by ``benchmarks.runner`` as ``train.log``).

    Keys are the logger's own, ``section/key`` (``rollout/cvar``, ``exact/cvar``, ``time/total_timesteps``): a table
    prints each section's name on a line of its own, then its keys indented. Values are as printed (SB3 rounds them to
    about 3 significant digits).

    :param path: The ``train.log`` file.
    :return: One dict per printed table (key -> value), in order; only tables with ``time/total_timesteps``.
    """
    rows: list[dict[str, float]] = []
    current: dict[str, float] = {}
    section = ""
    for line in Path(path).read_text().splitlines():
        if line.startswith("---"):  # a table's border: the end of one table (or the start of the next)
            if "time/total_timesteps" in current:
                rows.append(current)
            current, section = {}, ""
            continue
        cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
        if len(cells) != 2:
            continue
        if cells[0].endswith("/") and not cells[1]:  # a section's name
            section = cells[0]
            continue
        try:
            current[section + cells[0]] = float(cells[1])
        except ValueError:
            continue
    return rows


def read_monitor(path: Path | str) -> pd.DataFrame:
    """
    Read an SB3 Monitor CSV (``#{json}`` header line, then ``r,l,t``).

    :param path: The ``*.monitor.csv`` file.
    :return: Its episodes, with columns ``r`` (raw return), ``l`` (length), ``t`` (wall time since start).
    """
    return pd.read_csv(path, skiprows=1)


@dataclass
class RunLogs:
    """
    One run of the grid, as found on disk.

    :param root: The run's folder (``runs/env/algo/variant/seed_S``).
    :param env: Env id.
    :param algo: RL Zoo algorithm name.
    :param variant: ``default`` or ``min_cap_<X>``.
    :param seed: Seed.
    :param done: Its ``done.json`` content, or ``None`` while unfinished.
    """

    root: Path
    env: str
    algo: str
    variant: str
    seed: int
    done: dict | None

    @property
    def zoo_dir(self) -> Path | None:
        """RL Zoo's save folder (``{root}/{algo}/{env}_{N}``), or ``None`` if not created yet."""
        candidates = sorted((self.root / self.algo).glob(f"{self.env}_*"))
        return candidates[-1] if candidates else None

    def env_kwargs(self) -> dict:
        """The run's env keyword arguments (RL Zoo's ``--env-kwargs``, from its ``args.yml``; ``{}`` if none)."""
        assert self.zoo_dir is not None
        path = self.zoo_dir / self.env / "args.yml"
        if not path.is_file():
            return {}
        with path.open() as file:
            args = dict(yaml.load(file, Loader=yaml.UnsafeLoader))
        return dict(args.get("env_kwargs") or {})

    def config(self) -> dict:
        """The run's ``config.yml`` (RL Zoo writes an OrderedDict; read with the zoo's own loader)."""
        assert self.zoo_dir is not None
        with (self.zoo_dir / self.env / "config.yml").open() as file:
            return dict(yaml.load(file, Loader=yaml.UnsafeLoader))  # our own files, as rl_zoo3 reads them


def discover(runs_dir: Path) -> list[RunLogs]:
    """
    Every run folder under ``runs_dir``, finished or not.

    :param runs_dir: Root of the grid's runs.
    """
    found = []
    for root in sorted(runs_dir.glob("*/*/*/seed_*")):
        if not root.is_dir() or not root.name.removeprefix("seed_").isdigit():  # e.g. run_grid's seed_S.lock files
            continue
        marker = root / DONE_MARKER
        done = json.loads(marker.read_text()) if marker.is_file() else None
        env, algo, variant = root.parts[-4:-1]
        if env not in registry:  # another tool's folder under runs/ (e.g. runs/variants/...), not a grid run
            continue
        found.append(RunLogs(root, env, algo, variant, int(root.name.removeprefix("seed_")), done))
    return found
