"""benchmarks.studies.arms: one Arm type for the study's, the screens' and the variant studies' registries."""

from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path

import pandas as pd
import pytest
from rl_zoo3.utils import StoreDict

from benchmarks.evaluation.rows import ROWS
from benchmarks.paths import RESULTS_DIR
from benchmarks.studies import screen, study_arms, variants
from benchmarks.studies.arms import Arm, WarmStart, by_name

#: Every arm of every registry, by registry.
REGISTRIES: dict[str, list[Arm]] = {
    "study": list(study_arms.ARMS.values()),
    "screen": list(screen.ARMS.values()),
    "variants": [arm for _, _, arms in variants.STUDIES.values() for arm in arms],
}
ALL_ARMS = [(registry, arm) for registry, arms in REGISTRIES.items() for arm in arms]


def _zoo_params(items: tuple[str, ...]) -> dict:
    """The items as RL Zoo's ``-params`` option parses them (``StoreDict``: ``key:value``, values evaluated)."""
    parser = argparse.ArgumentParser()
    parser.add_argument("-params", nargs="+", action=StoreDict, default={})
    return parser.parse_args(["-params", *items]).params if items else {}


@pytest.mark.parametrize(("registry", "arm"), ALL_ARMS, ids=[f"{registry}:{arm.name}" for registry, arm in ALL_ARMS])
def test_every_arm_is_an_arm_whose_params_round_trip_through_rl_zoo(registry: str, arm: Arm) -> None:
    assert isinstance(arm, Arm) and arm.purpose.strip()
    params = _zoo_params(arm.params)
    # One key per item (a later item of the same key overrides an earlier one, as RL Zoo does), every value parsed.
    assert set(params) == {item.partition(":")[0] for item in arm.params}
    if arm.warm_start is not None:
        assert set(_zoo_params(arm.warm_start.params)) == {item.partition(":")[0] for item in arm.warm_start.params}


def test_each_registry_names_its_arms_by_their_own_name_and_carries_the_fields_it_needs() -> None:
    assert all(name == arm.name for registry in (study_arms.ARMS, screen.ARMS) for name, arm in registry.items())
    assert all(arm.row is None and arm.warm_start is None for arm in REGISTRIES["study"])
    assert all(arm.row in ROWS and arm.algo is None and arm.retired is None for arm in REGISTRIES["screen"])
    assert all(arm.algo is not None and arm.row is None for arm in REGISTRIES["variants"])
    for _, _, arms in variants.STUDIES.values():  # a variant's runs are under the slug of its name
        assert len({variants.slug(arm.name) for arm in arms}) == len(arms)


#: SHA-256 of the first 32 screen arms (name, row, purpose, ``-params``, warm start) as JSON, as they were before
#: they were :class:`~benchmarks.studies.arms.Arm`: arms are added at the end, the recorded ones never change.
SCREEN_ARMS_SHA256 = "8419964c1e1f6e88e6f9c3c10ce9e149a00b13e088c427a4f0adca464094fdf3"
#: The same for the variant studies (study -> env, alpha, each arm's name, algorithm and ``-params``).
VARIANTS_SHA256 = "8cca974018cca42e382dbbce1cf1cdb0b90fbbe0eb23efebbfccd9edae7c79f8"


def test_the_screen_and_variant_arms_are_unchanged() -> None:
    def record(arm: Arm) -> list:
        start = arm.warm_start
        return [arm.name, arm.row, arm.purpose, list(arm.params),
                None if start is None else [start.algo, start.n_timesteps, list(start.params)]]  # fmt: skip

    first = [record(arm) for arm in REGISTRIES["screen"][:32]]
    assert hashlib.sha256(json.dumps(first, ensure_ascii=False).encode()).hexdigest() == SCREEN_ARMS_SHA256
    studies = {name: [env, alpha, [[arm.name, arm.algo, list(arm.params)] for arm in arms]]
               for name, (env, alpha, arms) in variants.STUDIES.items()}  # fmt: skip
    assert hashlib.sha256(json.dumps(studies).encode()).hexdigest() == VARIANTS_SHA256


def test_the_screen_record_names_each_arms_row_and_runs() -> None:
    # results/screens.csv was written from the arms: every recorded run is a run of its arm's row (or of its warm
    # start's first stage), with the variant the arm's runs have now.
    recorded = pd.read_csv(RESULTS_DIR / "screens.csv")
    assert not recorded.empty
    for (name, row, algo, seed), _ in recorded.groupby(["arm", "row", "algo", "seed"]):
        arm = screen.ARMS[name]
        assert arm.row == row, name
        source, run = arm.runs(int(seed))
        staged = run if algo == run.algo else source
        assert staged is not None and staged.algo == algo, (name, algo)
        variants_recorded = set(recorded.loc[(recorded["arm"] == name) & (recorded["algo"] == algo), "variant"])
        assert variants_recorded == {staged.variant}, name


def test_a_screen_arm_passes_its_params_to_its_rows_run(tmp_path: Path) -> None:
    arm = screen.ARMS["eta_1_nomask"]
    source, run = arm.runs(301)
    assert source is None and (run.env, run.algo, run.seed) == (ROWS["discrete_maze"].env, "capped_ppo", 301)
    command = run.command(tmp_path, extra_params=arm.params)
    assert "cap_eta:1.0" in command[command.index("-params") + 1 :]


def test_an_arm_refuses_the_old_positional_shape_and_what_it_cannot_run() -> None:
    # The screens' old Arm(name, row, purpose, params): the row is keyword-only now, so the old order fails loudly.
    with pytest.raises(TypeError):
        Arm("x", "discrete_maze", "purpose", ("cap_eta:1.0",))  # type: ignore[misc, arg-type]
    with pytest.raises(TypeError, match="params must be a tuple"):
        Arm("x", "purpose", "cap_eta:1.0")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="has no row"):
        Arm("x", "purpose", warm_start=WarmStart("cvar_ppo", 50_000))
    with pytest.raises(ValueError, match="modifies no evaluation row"):
        Arm("x", "purpose").runs(300)
    with pytest.raises(ValueError, match="two arms are named 'x'"):
        by_name(Arm("x", "one"), Arm("x", "two"))
    with pytest.raises(ValueError, match="names no algorithm"):
        variants.train(Path("unused"), "av_masking", Arm("x", "purpose"), 0)
