"""Return Capping with invalid-action masking: Return Capping on top of sb3-contrib's ``MaskablePPO``."""

from __future__ import annotations

from sb3_contrib import MaskablePPO

from sb3_cvar.capped_ppo.capped_ppo import ReturnCappingMixin
from sb3_cvar.common.training import TrainingOptionsMixin

__all__ = ["MaskableCappedPPO"]


class MaskableCappedPPO(ReturnCappingMixin, TrainingOptionsMixin, MaskablePPO):  # type: ignore[misc]  # learn() takes use_masking via **kwargs
    """
    :class:`~sb3_cvar.CappedPPO` whose policy never takes an action the env's ``action_masks()`` forbids.

    The paper's reference code masks invalid moves on its grid environments; this package's envs let the agent
    stay in place instead and expose ``action_masks()`` (sb3-contrib's convention). Without masking, a move off the
    autonomous-vehicle grid is a free way to wait out the 32 steps, a local optimum that plain CappedPPO and CVaRPPO
    can settle in; with masking the agent must keep driving, as in the reference code. Everything else (arguments,
    logged keys, save/load, warm start) is :class:`~sb3_cvar.CappedPPO`'s, with MaskablePPO's policies (``MlpPolicy``
    is ``MaskableActorCriticPolicy``) and ``learn(use_masking=True)``. Evaluate with
    ``model.predict(obs, action_masks=...)`` (or sb3-contrib's ``evaluate_policy``).

    :param policy: The policy model (``MlpPolicy``, ``CnnPolicy``, ``MultiInputPolicy``).
    :param env: The environment; it must expose ``action_masks()``.
    :param cvar_alpha: See :class:`~sb3_cvar.CappedPPO`.
    :param cap_eta: See :class:`~sb3_cvar.CappedPPO`.
    :param min_cap: See :class:`~sb3_cvar.CappedPPO`.
    :param initial_cap: See :class:`~sb3_cvar.CappedPPO`.
    :param min_cap_policy: See :class:`~sb3_cvar.CappedPPO`.
    :param min_cap_episodes: See :class:`~sb3_cvar.CappedPPO`.
    :param min_cap_episode_step_limit: See :class:`~sb3_cvar.CappedPPO`.
    :param uncapped_weight: See :class:`~sb3_cvar.CappedPPO`.
    :param cap_eta_down: See :class:`~sb3_cvar.CappedPPO`.
    :param cap_eta_down_steps: See :class:`~sb3_cvar.CappedPPO`.
    :param cap_eta_schedule: See :class:`~sb3_cvar.CappedPPO`.
    :param ppo_kwargs: Every other argument of :class:`sb3_contrib.MaskablePPO`, with its defaults.
    """
