"""What an RL Zoo row (or ``-params``) of this package's algorithms may say beyond the constructor's arguments.

- ``cap_eta: lin_0.5`` / ``cap_eta_down: lin_0.5``: a cap step that decays linearly to 0 over training
  (:class:`~sb3_cvar.common.capping.LinearCapStep`), the zoo's own ``lin_`` notation for ``learning_rate``.
- Keys of earlier versions of the package are refused with the key that replaced them (a flat training option
  such as ``reward_scale: 0.1`` goes under ``training_options:``; the entropy schedules are callbacks).

Applied by :func:`sb3_cvar.zoo.registration.register_with_zoo`'s patch of ``ExperimentManager._preprocess_hyperparams``,
before the zoo's own conversion of schedule strings, and only for this package's algorithms.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

from sb3_cvar.common.capping import LinearCapStep
from sb3_cvar.common.training import TrainingOptions

__all__ = ["CAP_STEP_KEYS", "REMOVED_ROW_KEYS", "convert_row", "patch_preprocess_hyperparams"]

#: Row keys that take a cap step size: a number, or ``lin_<initial>`` for a linear decay to 0.
CAP_STEP_KEYS = ("cap_eta", "cap_eta_down")

_ENTROPY_SCHEDULE = "callback: [{sb3_cvar.callbacks.EntropyCoefficientSchedule: {schedule: {<env steps>: <ent_coef>}}}]"
_ENTROPY_ON_CVAR = (
    "callback: [{sb3_cvar.callbacks.EntropyCoefficientOnCVaR: {levels: {<batch CVaR>: <ent_coef>}, start: <env steps>}}]"
)
#: Keys that earlier versions took, and what to write instead.
REMOVED_ROW_KEYS: dict[str, str] = {
    "cap_eta_schedule": "cap_eta: lin_<eta> (and cap_eta_down: lin_<eta_down>) for a linear decay",
    "cap_eta_down_steps": "cap_eta_down: lin_<eta_down>, or a fixed cap_eta_down",
    "n_steps_schedule": "a fixed n_steps (the schedule was removed)",
    "ent_coef_schedule": _ENTROPY_SCHEDULE,
    "ent_coef_cvar_schedule": _ENTROPY_ON_CVAR,
    "ent_coef_cvar_start": _ENTROPY_ON_CVAR,
    **{
        field.name: f"training_options: {{{field.name}: <value>}}"
        for field in dataclasses.fields(TrainingOptions)
    },
}


def _cap_step(key: str, value: Any) -> Any:
    if not isinstance(value, str):
        return value  # numbers (and callables from a Python config) are checked by the constructor
    kind, _, initial = value.partition("_")
    try:
        if kind != "lin":
            raise ValueError
        return LinearCapStep(float(initial))
    except ValueError:
        raise ValueError(f"{key} must be a number in (0, 1] or lin_<initial> with initial in (0, 1], got {value!r}") from None


def convert_row(hyperparams: dict[str, Any], algo: str) -> dict[str, Any]:
    """
    A row of one of this package's algorithms, ready for the zoo: ``lin_`` cap steps made into schedules.

    :param hyperparams: The row after ``-params`` (not modified).
    :param algo: The ``--algo`` name, for the error messages.
    :return: The row, converted.
    :raises ValueError: For a key an earlier version took (naming what replaced it) or a bad ``lin_`` value.
    """
    for key, replacement in REMOVED_ROW_KEYS.items():
        if key in hyperparams:
            raise ValueError(f"--algo {algo}: the row key {key} was removed; write {replacement}")
    return {key: _cap_step(key, value) if key in CAP_STEP_KEYS else value for key, value in hyperparams.items()}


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
        if algos(self.algo):
            hyperparams = convert_row(hyperparams, self.algo)
        return original(self, hyperparams)

    _preprocess_hyperparams._sb3_cvar_patched = True  # type: ignore[attr-defined]
    manager._preprocess_hyperparams = _preprocess_hyperparams  # type: ignore[attr-defined]
