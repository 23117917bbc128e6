"""Learning-rate schedules beyond RL Zoo's ``lin_``: :class:`HoldThenLinearSchedule`.

SB3 takes a schedule as any function of the progress remaining (1 at the start of ``learn()``, 0 at its end); RL
Zoo's rows write a linear decay to 0 as ``learning_rate: lin_1e-3``. A row of this package's algorithms may also
write ``learning_rate: lin_1e-3_after_0.6`` (:mod:`sb3_cvar.zoo.rows`): the rate held at 1e-3 for the first 60% of
training, then decayed linearly to 0 at its end.
"""

from __future__ import annotations

from sb3_cvar.common.validation import check_number

__all__ = ["HoldThenLinearSchedule"]


class HoldThenLinearSchedule:
    """
    A learning rate held at ``initial`` for the first ``hold`` of ``learn()``'s steps, then decayed linearly to 0 at
    the end: ``initial * min(1, progress_remaining / (1 - hold))``. ``hold = 0`` is RL Zoo's ``lin_<initial>``.
    A class rather than a closure so that a model saved with it loads.

    :param initial: The learning rate at the start, a finite number > 0.
    :param hold: The fraction of training before the decay starts, in ``[0, 1)``.
    """

    def __init__(self, initial: float, hold: float) -> None:
        self.initial = check_number(initial, "HoldThenLinearSchedule's initial", 0.0, open_low=True)
        self.hold = check_number(hold, "HoldThenLinearSchedule's hold", 0.0, 1.0, open_high=True)

    def __call__(self, progress_remaining: float) -> float:
        return self.initial * min(1.0, progress_remaining / (1.0 - self.hold))

    def __repr__(self) -> str:
        return f"HoldThenLinearSchedule({self.initial!r}, {self.hold!r})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, HoldThenLinearSchedule) and (other.initial, other.hold) == (self.initial, self.hold)

    def __hash__(self) -> int:
        return hash(("HoldThenLinearSchedule", self.initial, self.hold))
