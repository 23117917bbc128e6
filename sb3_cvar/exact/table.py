"""The table of optimal values on the paper's settings, printed by ``python -m sb3_cvar.exact``."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any

from sb3_cvar.exact.solve import optimal_cvar

__all__ = ["PAPER_SETTINGS", "main"]

#: The table printed by ``python -m sb3_cvar.exact``: (env id, alpha, env keywords).
PAPER_SETTINGS: tuple[tuple[str, float, dict[str, Any]], ...] = (
    ("CappedBetting-v0", 0.2, {"win_prob": 0.8}),
    ("CappedBetting-v0", 0.2, {"win_prob": 0.88}),
    ("CappedAutonomousVehicle-v0", 0.05, {}),
    ("CappedAutonomousVehicle-v0", 0.2, {}),
    ("CappedGuardedMazeDiscrete-v0", 0.2, {}),
)


def main(argv: Sequence[str] | None = None) -> None:
    """Print the optimal static-CVaR values of the paper's finite benchmarks as a Markdown table."""
    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.parse_args(argv)
    print("| environment | keywords | α | optimal CVaR_α | VaR_α | mean |")
    print("|---|---|---|---|---|---|")
    for env_id, alpha, kwargs in PAPER_SETTINGS:
        result = optimal_cvar(env_id, alpha, **kwargs)
        keywords = ", ".join(f"{k}={v}" for k, v in kwargs.items()) or "defaults"
        print(f"| {env_id} | {keywords} | {alpha:g} | {result.cvar:.4f} | {result.var:.4f} | {result.mean:.4f} |")
