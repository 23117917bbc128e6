"""benchmarks.study: arms are valid RL Zoo -params, and the table counts the seeds at the env's target."""

from __future__ import annotations

import pandas as pd

from benchmarks.study import ARMS, TARGETS, markdown
from sb3_cvar.common.training import TRAINING_OPTION_DEFAULTS


def test_table_counts_seeds_at_target_and_ranks_arms_by_them() -> None:
    env = "CappedGuardedMazeDiscrete-v0"
    rows = [("sb3_default", s, v) for s, v in enumerate([-4.0, -40.0, -38.0])]
    rows += [("reference_floor_kl", s, v) for s, v in enumerate([-4.0, -4.3, -39.0])]
    summary = pd.DataFrame(
        [{"arm": arm, "env": env, "variant": "default", "algo": "capped_ppo", "seed": seed, "last10_batch_cvar": value}
         for arm, seed, value in rows]
    )
    lines = [line for line in markdown(summary) if line.startswith("| ") and "arm" not in line]
    assert lines[0].startswith("| reference_floor_kl |") and "| 2/3 |" in lines[0]
    assert lines[1].startswith("| sb3_default |") and "| 1/3 |" in lines[1]
    assert TARGETS[env][0] == -4.4


def test_arm_params_name_real_constructor_arguments() -> None:
    known = {*TRAINING_OPTION_DEFAULTS, "vf_coef", "policy_kwargs", "learning_rate", "target_kl", "ent_coef", "cap_eta"}
    for _, params in ARMS.values():
        for item in params:
            assert item.split(":", 1)[0] in known, item
