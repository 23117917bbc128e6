"""Every shipped YAML row trains as it did at commit 0e965c9 (``tests/behaviour_reference.py``).

The reference was recorded on this kind of machine (CPU torch, one thread). Bit-exact equality does not survive
every machine of the kind: on an AVX-512 CPU the betting rows' losses come out ~5e-7 apart (relative) from the
recorded ones, and run to run at the 1e-8 level (the float32 kernels' summation order depends on the CPU, and there
on the buffers' alignment). So every logged number and the sums of the final weights are compared within a relative
``TOLERANCE`` of 1e-5, far below what any change of computation moves them (a different minibatch, seed, setting or
formula moves them by percent); the SHA-256 of the weights, recorded too, is equal on the machine that recorded it.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from tests.behaviour_reference import cases, run_case

#: Relative tolerance of every comparison (absolute 1e-9 near zero).
TOLERANCE = 1e-5
REFERENCE = json.loads((Path(__file__).parent / "data" / "behaviour_reference.json").read_text())
#: A few cases in the fast suite: SB3's train(), the reference-code update with a CVaR-latched entropy callback and a
#: linear cap step, a step-keyed entropy callback, CVaR-PPO's selection with options; the rest are slow.
FAST = (
    "capped_ppo/CappedGuardedMazeDiscrete-v0",
    "maskable_capped_ppo/CappedGuardedMaze-v0+linear_cap_steps",
    "capped_ppo/CappedBetting-v0",
    "maskable_cvar_ppo/CappedGuardedMaze-v0",
    "cvar_pg/CappedGuardedMazeDiscrete-v0",
)


def test_every_shipped_row_has_a_reference() -> None:
    assert set(cases()) == set(REFERENCE)


@pytest.mark.parametrize(
    "name", [name if name in FAST else pytest.param(name, marks=pytest.mark.slow) for name in sorted(REFERENCE)]
)
def test_short_run_is_bit_identical(name: str, tmp_path: Path) -> None:
    algo, env_id, overrides = cases()[name]
    record = run_case(algo, env_id, overrides, tmp_path)
    expected = REFERENCE[name]
    assert {key: repr(value) for key, value in overrides.items()} == expected["overrides"], f"{name}: other settings"
    assert len(record["dumps"]) == len(expected["dumps"])
    for update, (got, want) in enumerate(zip(record["dumps"], expected["dumps"], strict=True)):
        assert set(got) == set(want), f"{name}: update {update} logs other keys"
        differ = [key for key in sorted(want) if not _close(got[key], want[key])]
        assert not differ, f"{name}: update {update} differs: " + ", ".join(
            f"{key} {got[key]} != {want[key]}" for key in differ
        )
    sums = record["weight_sums"]
    assert len(sums) == len(expected["weight_sums"]), f"{name}: other weights"
    assert all(map(_close, sums, expected["weight_sums"])), f"{name}: same logs, different final weights"


def _close(got: float, want: float) -> bool:
    return math.isclose(got, want, rel_tol=TOLERANCE, abs_tol=1e-9)


def test_the_comparison_catches_a_change_of_setting(tmp_path: Path) -> None:
    """One setting of the first fast case changed (the learning rate by 1%): the logged losses leave the tolerance."""
    algo, env_id, overrides = cases()[FAST[0]]
    record = run_case(algo, env_id, {**overrides, "learning_rate": 0.99e-3}, tmp_path)
    expected = REFERENCE[FAST[0]]
    assert not all(
        _close(got[key], want[key]) for got, want in zip(record["dumps"], expected["dumps"], strict=True) for key in want
    )
    assert not all(map(_close, record["weight_sums"], expected["weight_sums"]))
