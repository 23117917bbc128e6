"""sb3-cvar: static-CVaR policy gradients for Stable-Baselines3, built around Return Capping (Mead et al., 2025)."""

from sb3_cvar import envs  # noqa: F401  (registers the environments with Gymnasium)
from sb3_cvar.capped_ppo import CappedPPO, MaskableCappedPPO
from sb3_cvar.common.capping import LinearCapStep
from sb3_cvar.common.risk import cvar, var
from sb3_cvar.common.training import TrainingOptions
from sb3_cvar.common.wrappers import CumulativeReturnObservation
from sb3_cvar.cvar_pg import CVaRPG, MaskableCVaRPG
from sb3_cvar.cvar_ppo import CVaRPPO, MaskableCVaRPPO
from sb3_cvar.mix import MixCVaRPG

__version__ = "0.1.0"

__all__ = [
    "CVaRPG",
    "CVaRPPO",
    "CappedPPO",
    "CumulativeReturnObservation",
    "LinearCapStep",
    "MaskableCVaRPG",
    "MaskableCVaRPPO",
    "MaskableCappedPPO",
    "MixCVaRPG",
    "TrainingOptions",
    "__version__",
    "cvar",
    "var",
]
