"""CVaR-PPO with invalid-action masking: CVaR-PPO on top of sb3-contrib's ``MaskablePPO``."""

from __future__ import annotations

from sb3_contrib import MaskablePPO

from sb3_cvar.common.buffers import MaskableMaskedDictRolloutBuffer, MaskableMaskedRolloutBuffer
from sb3_cvar.common.training import TrainingOptionsMixin
from sb3_cvar.cvar_ppo.cvar_ppo import CVaRPPOMixin

__all__ = ["MaskableCVaRPPO"]


class MaskableCVaRPPO(CVaRPPOMixin, TrainingOptionsMixin, MaskablePPO):  # type: ignore[misc]  # learn() takes use_masking via **kwargs
    """
    :class:`~sb3_cvar.CVaRPPO` whose policy never takes an action the env's ``action_masks()`` forbids: the
    like-for-like CVaR-PPO baseline for :class:`~sb3_cvar.MaskableCappedPPO` on the grid envs (the paper's reference
    code masks invalid moves). Minibatches come from the worst-α episodes' transitions of a
    :class:`~sb3_cvar.common.buffers.MaskableMaskedRolloutBuffer`, which also keeps the action masks that
    ``MaskablePPO.train()`` needs. Everything else is :class:`~sb3_cvar.CVaRPPO`'s (arguments, logged keys), with
    MaskablePPO's policies and ``learn(use_masking=True)``; evaluate with ``model.predict(obs, action_masks=...)``.

    :param policy: The policy model (``MlpPolicy``, ``CnnPolicy``, ``MultiInputPolicy``).
    :param env: The environment; it must expose ``action_masks()``. Rewards must be raw.
    :param cvar_alpha: CVaR level ``α``, ``0 < α <= 1``.
    :param ppo_kwargs: Every other argument of :class:`sb3_contrib.MaskablePPO`, with its defaults.
        ``rollout_buffer_class`` must be a ``MaskableMasked...`` buffer if given (defaults to the right one).
    """

    selection_buffer_classes = (MaskableMaskedRolloutBuffer, MaskableMaskedDictRolloutBuffer)
