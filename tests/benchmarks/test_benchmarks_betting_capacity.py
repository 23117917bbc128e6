"""``benchmarks.diagnoses.betting_capacity``: the rows' policy network fitted to the CVaR-optimal betting policy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks.diagnoses import betting_capacity
from sb3_cvar.exact import optimal_cvar, return_distribution


def test_fit_starts_uniform_and_climbs_towards_the_optimum() -> None:
    table = betting_capacity.fit(0.8, steps=600, every=300, net_arch={"pi": [64, 64], "vf": [8]})
    assert table["step"].tolist() == [0, 300, 600]
    optimum = optimal_cvar("CappedBetting-v0", 0.2)
    assert (table["optimum"] == optimum.cvar).all() and (table["states"] == len(optimum.policy.table)).all()
    # SB3 initialises the action head near zero: the first policy is uniform over the 9 bets, and its exact CVaR is
    # the uniform policy's (an independent computation, from a function of the observation).
    first = table.iloc[0]
    assert first["entropy"] == pytest.approx(math.log(9), abs=1e-3)
    uniform = return_distribution("CappedBetting-v0", lambda obs: np.full(9, 1 / 9)).cvar(0.2)
    assert first["cvar"] == pytest.approx(uniform, abs=0.05)
    assert table["loss"].is_monotonic_decreasing and table["entropy"].iloc[-1] < 1.0
    assert table["cvar"].iloc[-1] > first["cvar"] + 10 and table["cvar_greedy"].iloc[-1] <= optimum.cvar + 1e-9
    lines = betting_capacity.markdown(table)
    assert lines[-1].startswith("| 0.8 | ") and lines[-1].endswith(f"{table['cvar'].iloc[-1] / optimum.cvar:.0%} |")
