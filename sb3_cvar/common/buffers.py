"""Rollout buffers whose minibatches are drawn from a selected subset of transitions (CVaR-PPO, CVaR-PG).

In the style of sb3-contrib's ``MaskableRolloutBuffer``: a subclass that adds one array and changes ``get()``,
so that SB3's ``PPO.train()`` runs unchanged on the selected transitions only. "Selected" names the *transition
selection* (``set_mask``); "Maskable", as in sb3-contrib, the *invalid-action* masks the ``Maskable...`` versions also
store, for ``MaskablePPO``.
"""

from __future__ import annotations

import warnings
from collections.abc import Generator
from typing import Any

import numpy as np
from gymnasium import spaces
from sb3_contrib.common.maskable.buffers import MaskableDictRolloutBuffer, MaskableRolloutBuffer
from stable_baselines3.common.buffers import DictRolloutBuffer, RolloutBuffer

__all__ = [
    "MaskableSelectedDictRolloutBuffer",
    "MaskableSelectedRolloutBuffer",
    "SelectedDictRolloutBuffer",
    "SelectedRolloutBuffer",
    "check_buffer_class",
    "default_buffer_class",
    "flatten_rollout",
    "record_selection",
]

# Per-transition arrays flattened before sampling; "action_masks" exists in the Maskable... buffers only.
_FLAT_FIELDS = ("actions", "values", "log_probs", "advantages", "returns", "action_masks")


def check_buffer_class(buffer_class: Any, accepted: tuple[type, type], condition: str = "") -> None:
    """
    Refuse a ``rollout_buffer_class`` that is not one of an algorithm's buffers (or a subclass), at construction.

    :param buffer_class: The ``rollout_buffer_class`` argument (``None`` is accepted: the algorithm picks one).
    :param accepted: The algorithm's buffers: (flat observations, ``Dict`` observations).
    :param condition: When the buffer must be one of them, for the error (``" when cvar_ppo_steps > 0 (...)"``);
        empty when always.
    """
    if buffer_class is not None and not (isinstance(buffer_class, type) and issubclass(buffer_class, accepted)):
        names = ", ".join(cls.__name__ for cls in accepted)
        raise ValueError(f"rollout_buffer_class must be {names} or a subclass (or None){condition}, got {buffer_class!r}")


def default_buffer_class(accepted: tuple[type, type], observation_space: spaces.Space) -> type:
    """
    :param accepted: The algorithm's buffers: (flat observations, ``Dict`` observations).
    :param observation_space: The env's observation space.
    :return: The one that fits the observation space.
    """
    flat_buffer, dict_buffer = accepted
    return dict_buffer if isinstance(observation_space, spaces.Dict) else flat_buffer


def flatten_rollout(buffer: Any) -> None:
    """
    Flatten a full rollout buffer's per-transition arrays to ``(n_envs * n_steps, ...)`` (env-major), as SB3's
    ``RolloutBuffer.get()`` does on its first call, so that transitions can be indexed directly; once only.

    :param buffer: An SB3 (or sb3-contrib) rollout buffer.
    """
    if buffer.generator_ready:
        return
    flatten = buffer.swap_and_flatten
    if isinstance(buffer.observations, dict):
        for key, obs in buffer.observations.items():
            buffer.observations[key] = flatten(obs)
    else:
        buffer.observations = flatten(buffer.observations)
    # A subclass's own per-transition arrays (e.g. CVaR-PG's episode weights) are listed in ``extra_flat_fields``.
    for name in (*_FLAT_FIELDS, *getattr(buffer, "extra_flat_fields", ())):
        if hasattr(buffer, name):
            setattr(buffer, name, flatten(getattr(buffer, name)))
    buffer.generator_ready = True


class _SelectedTransitionsMixin:
    """``get()`` that permutes only the transitions with ``sample_mask[step, env] == True``."""

    buffer_size: int
    n_envs: int
    full: bool
    generator_ready: bool
    observations: Any
    sample_mask: np.ndarray

    def reset(self) -> None:
        super().reset()  # type: ignore[misc]
        # Every transition is selected unless set_mask() says otherwise (an unmasked buffer behaves as SB3's).
        self.sample_mask = np.ones((self.buffer_size, self.n_envs), dtype=bool)

    def set_mask(self, mask: np.ndarray) -> None:
        """
        Select the transitions that minibatches are drawn from.

        :param mask: Boolean array of shape ``(buffer_size, n_envs)``, indexed like ``rewards``.
        """
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != (self.buffer_size, self.n_envs):
            raise ValueError(f"mask must have shape {(self.buffer_size, self.n_envs)}, got {mask.shape}")
        self.sample_mask = mask

    @property
    def n_selected(self) -> int:
        """Number of selected transitions."""
        return int(self.sample_mask.sum())

    def selected_indices(self) -> np.ndarray:
        """:return: Flat (env-major, as after ``swap_and_flatten``) indices of the selected transitions."""
        return np.flatnonzero(self.sample_mask.swapaxes(0, 1).ravel())

    def get(self, batch_size: int | None = None) -> Generator[Any, None, None]:
        assert self.full, "the rollout buffer must be full before sampling"
        flatten_rollout(self)
        indices = np.random.permutation(self.selected_indices())
        if batch_size is None:
            batch_size = max(len(indices), 1)
        starts = list(range(0, len(indices), batch_size))
        if len(starts) > 1 and len(indices) - starts[-1] == 1:
            # A trailing one-transition minibatch joins the one before: the number of selected transitions is
            # arbitrary, and one advantage has no standard deviation (MaskablePPO would divide by NaN).
            starts.pop()
        for start, stop in zip(starts, [*starts[1:], len(indices)], strict=True):
            yield self._get_samples(indices[start:stop])  # type: ignore[attr-defined]


class SelectedRolloutBuffer(_SelectedTransitionsMixin, RolloutBuffer):
    """
    ``RolloutBuffer`` whose ``get()`` yields minibatches of the selected transitions only.

    Takes ``RolloutBuffer``'s arguments; call :meth:`set_mask` after the rollout.
    """


class SelectedDictRolloutBuffer(_SelectedTransitionsMixin, DictRolloutBuffer):
    """
    ``DictRolloutBuffer`` whose ``get()`` yields minibatches of the selected transitions only.

    Takes ``DictRolloutBuffer``'s arguments; call :meth:`set_mask` after the rollout.
    """


class MaskableSelectedRolloutBuffer(_SelectedTransitionsMixin, MaskableRolloutBuffer):
    """
    sb3-contrib's ``MaskableRolloutBuffer`` (it stores invalid-action masks) whose ``get()`` yields minibatches of
    the selected transitions only, for :class:`~sb3_cvar.MaskableCVaRPPO`.

    Takes ``MaskableRolloutBuffer``'s arguments; call :meth:`set_mask` after the rollout.
    """


class MaskableSelectedDictRolloutBuffer(_SelectedTransitionsMixin, MaskableDictRolloutBuffer):
    """The ``Dict``-observation version of :class:`MaskableSelectedRolloutBuffer`."""


def record_selection(model: Any, stacklevel: int) -> bool:
    """
    Log how many transitions a rollout's selection kept (``train/n_selected_transitions``) and whether there are any.

    With none (no episode finished in the rollout) a ``RuntimeWarning`` says so and that the update is skipped.

    :param model: The algorithm, in its ``train()``: a selection buffer as ``rollout_buffer`` and a ``logger``.
    :param stacklevel: The warning's ``stacklevel``, counted from the caller of this function.
    :return: Whether any transition was selected.
    """
    n_selected = model.rollout_buffer.n_selected
    model.logger.record("train/n_selected_transitions", n_selected)
    if n_selected == 0:
        warnings.warn(
            f"{type(model).__name__}: no episode finished in this rollout, so no transition was selected; skipping "
            "the update (increase n_steps so that rollouts contain complete episodes)",
            RuntimeWarning,
            stacklevel=stacklevel + 1,
        )
    return n_selected > 0
