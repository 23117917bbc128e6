"""What an RL Zoo row (or ``-params``) of this package's algorithms may say beyond the constructor's arguments.

- ``cap_eta: lin_0.5`` / ``cap_eta_down: lin_0.5``: a cap step that decays linearly to 0 over training
  (:class:`~sb3_cvar.common.capping.LinearCapStep`), the zoo's own ``lin_`` notation for ``learning_rate``.
- ``learning_rate: lin_1e-3_after_0.6``: the rate held at 1e-3 for the first 60% of training, then decayed linearly
  to 0 (:class:`~sb3_cvar.common.schedules.HoldThenLinearSchedule`). The zoo's own ``lin_1e-3`` and numbers are left
  to the zoo.

Any other key is handed on to the algorithm's constructor, which refuses a key it does not take.

Applied by :func:`sb3_cvar.zoo.registration.register_with_zoo`'s patch of ``ExperimentManager._preprocess_hyperparams``,
before the zoo's own conversion of schedule strings, and only for this package's algorithms.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from sb3_cvar.common.capping import LinearCapStep
from sb3_cvar.common.schedules import HoldThenLinearSchedule

__all__ = ["CAP_STEP_KEYS", "convert_row", "patch_preprocess_hyperparams"]

#: Row keys that take a cap step size: a number, or ``lin_<initial>`` for a linear decay to 0.
CAP_STEP_KEYS = ("cap_eta", "cap_eta_down")


def _cap_step(key: str, value: Any, algo: str) -> Any:
    if not isinstance(value, str):
        return value  # numbers (and callables from a Python config) are checked by the constructor
    kind, _, initial = value.partition("_")
    try:
        if kind != "lin":
            raise ValueError
        return LinearCapStep(float(initial))
    except ValueError:
        raise ValueError(
            f"--algo {algo}: {key} must be a number in (0, 1] or lin_<initial> with initial in (0, 1], got {value!r}"
        ) from None


def _learning_rate(value: Any, algo: str) -> Any:
    if not isinstance(value, str) or "_after_" not in value:
        return value  # numbers, the zoo's lin_<initial> and callables: the zoo's and the constructor's to check
    kind, _, rest = value.partition("_")
    initial, _, hold = rest.partition("_after_")
    try:
        if kind != "lin":
            raise ValueError
        return HoldThenLinearSchedule(float(initial), float(hold))
    except ValueError:
        raise ValueError(
            f"--algo {algo}: learning_rate must be a number, lin_<initial> or lin_<initial>_after_<fraction> with "
            f"initial > 0 and fraction in [0, 1), got {value!r}"
        ) from None


def convert_row(hyperparams: dict[str, Any], algo: str) -> dict[str, Any]:
    """
    A row of one of this package's algorithms, ready for the zoo: ``lin_`` cap steps and ``lin_<x>_after_<f>``
    learning rates made into schedules.

    :param hyperparams: The row after ``-params`` (not modified).
    :param algo: The ``--algo`` name, for the error messages.
    :return: The row, converted.
    :raises ValueError: For a bad ``lin_`` value.
    """
    converted = {key: _cap_step(key, value, algo) if key in CAP_STEP_KEYS else value for key, value in hyperparams.items()}
    if "learning_rate" in converted:
        converted["learning_rate"] = _learning_rate(converted["learning_rate"], algo)
    return converted


def patch_preprocess_hyperparams(manager: type, algos: Callable[[str], bool]) -> None:
    """
    Make ``manager._preprocess_hyperparams`` apply :func:`convert_row` first, for the algorithms ``algos`` accepts.

    :param manager: ``rl_zoo3.exp_manager.ExperimentManager``.
    :param algos: Whether an ``--algo`` name is one of this package's.
    """
    original = manager._preprocess_hyperparams  # type: ignore[attr-defined]
    if getattr(original, "_sb3_cvar_patched", False):
        return

    def _preprocess_hyperparams(self: Any, hyperparams: dict[str, Any]) -> Any:
        schedule = None
        if algos(self.algo):
            hyperparams = convert_row(hyperparams, self.algo)
            if isinstance(hyperparams.get("learning_rate"), HoldThenLinearSchedule):
                # The zoo's own schedule conversion takes strings and numbers only: ours goes back in after it.
                schedule = hyperparams.pop("learning_rate")
        processed = original(self, hyperparams)
        if schedule is not None:
            processed[0]["learning_rate"] = schedule
        return processed

    _preprocess_hyperparams._sb3_cvar_patched = True  # type: ignore[attr-defined]
    manager._preprocess_hyperparams = _preprocess_hyperparams  # type: ignore[attr-defined]
