from sb3_cvar.cvar_pg.cvar_pg import (
    CVaRPG,
    CVaRPGDictRolloutBuffer,
    CVaRPGRolloutBuffer,
    MaskableCVaRPGDictRolloutBuffer,
    MaskableCVaRPGRolloutBuffer,
    cvar_pg_episode_weights,
    equation_6_loss,
)
from sb3_cvar.cvar_pg.maskable import MaskableCVaRPG

__all__ = [
    "CVaRPG",
    "CVaRPGDictRolloutBuffer",
    "CVaRPGRolloutBuffer",
    "MaskableCVaRPG",
    "MaskableCVaRPGDictRolloutBuffer",
    "MaskableCVaRPGRolloutBuffer",
    "cvar_pg_episode_weights",
    "equation_6_loss",
]
