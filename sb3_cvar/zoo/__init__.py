"""RL Zoo integration: ``python -m rl_zoo3.train --algo capped_ppo ...`` with no extra flags.

One role per module: :mod:`~sb3_cvar.zoo.hook` (what runs when ``rl_zoo3`` is first imported; the top-level
``sb3_cvar_zoo_hook`` hands over to it), :mod:`~sb3_cvar.zoo.registration` (the ``--algo`` names, the default
hyperparameter files, :func:`register_with_zoo`), :mod:`~sb3_cvar.zoo.rows` (``cap_eta: lin_0.5``, the keys
of earlier versions), :mod:`~sb3_cvar.zoo.evaluation` (evaluation during training by
CVaR: the best model is the best CVaR_α), :mod:`~sb3_cvar.zoo.enjoy` (``rl_zoo3.enjoy`` reports CVaR and loads a
stopped run's latest model), :mod:`~sb3_cvar.zoo.search_spaces` (``-optimize``'s search spaces and samplers) and
:mod:`~sb3_cvar.zoo.tuning` (``-optimize`` with the CVaR objective). This package re-exports the registration's
public API; the other modules are imported by the registration only once the zoo's module they patch is loaded.
"""

from sb3_cvar.zoo.registration import (
    CONTRIB_ZOO_ALGOS,
    HYPERPARAMS_DIR,
    ZOO_ALGOS,
    check_default_config,
    default_config,
    register_with_zoo,
)

__all__ = ["CONTRIB_ZOO_ALGOS", "HYPERPARAMS_DIR", "ZOO_ALGOS", "check_default_config", "default_config", "register_with_zoo"]
