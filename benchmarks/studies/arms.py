"""What an experiment arm is: :class:`Arm`, the one type of every selection registry, and its :class:`WarmStart`.

An arm is data: a name, one line of what it changes and why, and the RL Zoo ``-params`` items it adds, with the
optional fields some registries need: the evaluation row a screen modifies, the algorithm a variant study runs, a
first training stage under another algorithm, and why an arm cannot be run again. The registries stay with their
experiments (they are different experiments, run by different commands), each a collection of :class:`Arm`:

- :data:`benchmarks.studies.study_arms.ARMS`: the training study's arms (items on top of SB3's training, any env);
- :data:`benchmarks.studies.screen.ARMS`: screens of one evaluation row (``row``, optionally ``warm_start``);
- :data:`benchmarks.studies.variants.STUDIES`: the small variant studies (``algo``).
"""

from __future__ import annotations

from dataclasses import KW_ONLY, dataclass

from benchmarks.evaluation.plan import budget
from benchmarks.evaluation.rows import ROWS, EvalRow, continued
from benchmarks.runner.run import Run

__all__ = ["Arm", "WarmStart", "by_name"]


@dataclass(frozen=True)
class WarmStart:
    """
    A first training stage under another algorithm, whose final model an arm's runs continue (RL Zoo's ``-i``) for
    the rest of the row's budget: the two stages together take the row's ``n_timesteps``.

    :param algo: RL Zoo algorithm of the first stage (its YAML row for the same env).
    :param n_timesteps: Env steps of the first stage.
    :param params: RL Zoo ``-params`` items of the first stage (e.g. the second stage's ``policy_kwargs``, which a
        model loaded with ``-i`` must match).
    """

    algo: str
    n_timesteps: int
    params: tuple[str, ...] = ()

    def runs(self, row: EvalRow, seed: int) -> tuple[Run, Run]:
        """
        The first stage's run and the continued one, for the row's run of a seed.

        :param row: The evaluation row the arm modifies.
        :param seed: The seed.
        :raises ValueError: If the first stage takes the row's whole budget.
        """
        total = budget(row)
        if not 0 < self.n_timesteps < total:
            raise ValueError(f"WarmStart n_timesteps must be in (0, {total}) for {row.env}, got {self.n_timesteps}")
        staged = continued(row, self.algo, self.n_timesteps, total - self.n_timesteps)
        assert staged.start_from is not None  # continued() always names the row it starts from
        return staged.start_from.run(seed), staged.run(seed)


@dataclass(frozen=True)
class Arm:
    """
    One arm of a selection experiment: a candidate setting, run on selection seeds (below 1000).

    :param name: The arm's name: its key in its registry and its run folder (a variant's folder is its slug).
    :param purpose: One line: what it changes and why.
    :param params: RL Zoo ``-params key:value`` items the arm adds (to the study's SB3 training, a screen's row or
        a variant's YAML row). The fields after it are keyword-only.
    :param row: The evaluation row a screen arm modifies (``benchmarks.evaluation.rows.ROWS``; ``None``: the arm is
        not tied to one row).
    :param algo: The RL Zoo algorithm a variant arm runs (``None``: its row's, or the one its command is given).
    :param warm_start: A first stage under another algorithm that the row's algorithm continues (``None``: none).
    :param retired: Why the arm cannot be run again (its items name a setting the package no longer has; the arm is
        kept as the record); ``None``: it can be run.
    """

    name: str
    purpose: str
    params: tuple[str, ...] = ()
    _: KW_ONLY
    row: str | None = None
    algo: str | None = None
    warm_start: WarmStart | None = None
    retired: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.params, tuple) or not all(isinstance(item, str) and ":" in item for item in self.params):
            raise TypeError(f"arm {self.name}: params must be a tuple of 'key:value' strings, got {self.params!r}")
        if self.warm_start is not None and self.row is None:
            raise ValueError(f"arm {self.name}: a warm start continues into a row's algorithm, but the arm has no row")

    @property
    def evaluation_row(self) -> EvalRow:
        """
        The evaluation row a screen arm modifies.

        :raises ValueError: For an arm without a :attr:`row`.
        """
        if self.row is None:
            raise ValueError(f"arm {self.name} modifies no evaluation row")
        return ROWS[self.row]

    def runs(self, seed: int) -> tuple[Run | None, Run]:
        """
        A screen arm's run of a seed and the first-stage run it continues (``None`` without :attr:`warm_start`).

        :param seed: The seed.
        :raises ValueError: For an arm without a :attr:`row`.
        """
        row = self.evaluation_row
        return (None, row.run(seed)) if self.warm_start is None else self.warm_start.runs(row, seed)


def by_name(*arms: Arm) -> dict[str, Arm]:
    """
    A registry: the arms by name, in the order given.

    :param arms: The arms.
    :raises ValueError: If two arms share a name.
    """
    registry: dict[str, Arm] = {}
    for arm in arms:
        if arm.name in registry:
            raise ValueError(f"two arms are named {arm.name!r}")
        registry[arm.name] = arm
    return registry
