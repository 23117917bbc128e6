"""CVaR-PG with invalid-action masking (sb3-contrib's masked policies and rollout loop)."""

from __future__ import annotations

from typing import Any, ClassVar

from sb3_contrib.common.maskable.policies import (
    MaskableActorCriticCnnPolicy,
    MaskableActorCriticPolicy,
    MaskableMultiInputActorCriticPolicy,
)
from stable_baselines3.common.policies import BasePolicy

from sb3_cvar.common.masking import ActionMaskedRollouts
from sb3_cvar.cvar_pg.cvar_pg import CVaRPG, CVaRPGSamples, MaskableCVaRPGDictRolloutBuffer, MaskableCVaRPGRolloutBuffer

__all__ = ["MaskableCVaRPG"]


class MaskableCVaRPG(CVaRPG, ActionMaskedRollouts):  # type: ignore[misc]
    """
    :class:`~sb3_cvar.CVaRPG` (Equation 6) whose policy never takes an action the env's ``action_masks()``
    forbids: the like-for-like CVaR-PG baseline for :class:`~sb3_cvar.MaskableCappedPPO` on the grid envs (the
    paper's reference code masks invalid moves). Rollouts store the masks (a :class:`MaskableCVaRPGRolloutBuffer`)
    and the Equation 6 log-probabilities are those of the masked distribution, the one that acted. Arguments and
    logged keys are :class:`~sb3_cvar.CVaRPG`'s; policies are sb3-contrib's ``MaskableActorCriticPolicy`` family;
    ``learn(use_masking=True)``; evaluate with ``model.predict(obs, action_masks=...)``.

    The constructor is :class:`~sb3_cvar.CVaRPG`'s (same arguments and defaults); ``policy`` names one of the masked
    policies, ``env`` must expose ``action_masks()``, and ``rollout_buffer_class``, if given, must be a
    :class:`MaskableCVaRPGRolloutBuffer` (or the Dict version, or a subclass).
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MaskableActorCriticPolicy,
        "CnnPolicy": MaskableActorCriticCnnPolicy,
        "MultiInputPolicy": MaskableMultiInputActorCriticPolicy,
    }
    weight_buffer_classes = (MaskableCVaRPGRolloutBuffer, MaskableCVaRPGDictRolloutBuffer)

    def _policy_distribution(self, batch: CVaRPGSamples) -> Any:
        return self.policy.get_distribution(batch.observations, action_masks=batch.action_masks)  # type: ignore[call-arg]
