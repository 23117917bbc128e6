"""RL Zoo integration, run as a user runs it: subprocesses, a temporary working directory, no extra flags."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from zoo_cli import SMALL, run, train_args

from benchmarks.runner.run import yaml_rows
from sb3_cvar import CappedPPO, MaskableCappedPPO, MaskableCVaRPPO
from sb3_cvar.common.training import TrainingOptions

pytestmark = pytest.mark.slow


def train(algo: str, cwd: Path, *extra: str, params: list[str] = SMALL) -> Path:
    run(train_args(algo, "CappedBetting-v0", 256, params, *extra), cwd)
    (run_dir,) = (cwd / "logs" / algo).iterdir()
    return run_dir


def saved_config(run_dir: Path) -> dict:
    with open(run_dir / "CappedBetting-v0" / "config.yml") as file:
        return dict(yaml.load(file, Loader=yaml.UnsafeLoader))


@pytest.fixture(scope="module")
def capped_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    cwd = tmp_path_factory.mktemp("zoo")
    return train("capped_ppo", cwd, params=[*SMALL, "min_cap:-16"])


def test_capped_ppo_trains_with_shipped_hyperparameters_and_params_override(capped_run: Path) -> None:
    config = saved_config(capped_run)
    # From hyperparams/capped_ppo.yml (the zoo has no such file) ...
    row = yaml_rows("capped_ppo")["CappedBetting-v0"]
    assert config["cvar_alpha"] == 0.2
    assert config["learning_rate"] == row["learning_rate"] == "lin_1e-3"  # the study's decay (the paper's is constant)
    assert config["cap_eta"] == row["cap_eta"] == 1.0  # the study's η (the paper's is 0.2)
    assert config["max_grad_norm"] == 1.0 and config["ent_coef"] == 1e-5
    # The study's entropy penalty from 400k, a callback of the row (a YAML mapping, so integer keys), in config.yml.
    schedule = [{"sb3_cvar.callbacks.EntropyCoefficientSchedule": {"schedule": {400_000: -0.03}}}]
    assert config["callback"] == row["callback"] == schedule
    # ... and -params overrides as usual.
    assert config["min_cap"] == -16
    from sb3_cvar import CappedPPO

    model = CappedPPO.load(capped_run / "CappedBetting-v0.zip", device="cpu")
    assert model.min_cap == -16.0 and model.cap >= -16.0
    # The callback ran (it keeps the coefficient it started from on the model); before 400k steps it is unchanged.
    assert model.ent_coef_before_schedule == model.ent_coef == 1e-5
    # The zoo turned "lin_1e-3" into a linear schedule from 1e-3 to 0.
    assert model.lr_schedule(1.0) == pytest.approx(1e-3) and model.lr_schedule(0.25) == pytest.approx(2.5e-4)
    assert len(list(capped_run.glob("*.monitor.csv"))) == 2


def test_enjoy_replays_the_trained_model(capped_run: Path) -> None:
    result = run(
        ["-m", "rl_zoo3.enjoy", "--algo", "capped_ppo", "--env", "CappedBetting-v0", "-f", "logs", "--no-render", "-n", "60"],
        capped_run.parent.parent.parent,
    )
    # run() raises on a non-zero exit; what the replay must show is that it loaded the run's final model and played
    # episodes with it (the risk report printed when enjoy closes its env needs at least one finished episode).
    final_model = Path("logs") / "capped_ppo" / "CappedBetting-v0_1" / "CappedBetting-v0.zip"
    assert f"Loading {final_model}" in result.stdout, result.stdout[-3000:]
    assert "CVaR_0.2: " in result.stdout and "VaR_0.2: " in result.stdout, result.stdout[-3000:]


def test_cvar_ppo_trains_with_shipped_hyperparameters(tmp_path: Path) -> None:
    config = saved_config(train("cvar_ppo", tmp_path))
    row = yaml_rows("cvar_ppo")["CappedBetting-v0"]
    assert config["cvar_alpha"] == 0.2
    # Return Capping's betting training (the study's arm lin_lr_ep_10; the paper's is 5 epochs at a constant 1e-3).
    assert config["learning_rate"] == row["learning_rate"] == "lin_1e-3"
    assert row["n_epochs"] == 10  # (this test's -params train 1 epoch)
    # ... and its 20,000-step rollouts with the entropy penalty from 400k (study arm lin_lr_ep_10_20k_sharpen_0.03).
    assert row["n_steps"] == 2000
    schedule = [{"sb3_cvar.callbacks.EntropyCoefficientSchedule": {"schedule": {400_000: -0.03}}}]
    assert config["callback"] == row["callback"] == schedule
    assert "min_cap" not in config


def test_ppo_finds_the_expected_value_row(tmp_path: Path) -> None:
    config = saved_config(train("ppo", tmp_path, params=["n_envs:2", "n_steps:64", "batch_size:64"]))
    # Only this package's ppo.yml has a CappedBetting-v0 row (n_epochs 5, lr 1e-3, ent_coef 1e-5).
    assert config["n_epochs"] == 5 and config["learning_rate"] == 0.001 and config["ent_coef"] == 1e-5
    assert "cvar_alpha" not in config


def test_optimize_without_a_cvar_search_space_fails_with_a_clear_message(tmp_path: Path) -> None:
    # capped_ppo, cvar_ppo, cvar_pg and their masked variants tune for CVaR (tests/test_tuning.py); MIX has no space.
    args = train_args("mix_cvar_pg", "CappedBetting-v0", 256, [], "-optimize", "--n-trials", "1")
    result = run(args, tmp_path, check=False)
    assert result.returncode != 0
    assert "-optimize has no CVaR search space for --algo mix_cvar_pg" in result.stderr


def test_zoo_algos_are_available_from_the_console_script_module(tmp_path: Path) -> None:
    code = "import rl_zoo3; from rl_zoo3.utils import ALGOS; print(ALGOS['capped_ppo'].__name__, ALGOS['cvar_ppo'].__name__)"
    assert run(["-c", code], tmp_path).stdout.split() == ["CappedPPO", "CVaRPPO"]


HEAVY = ("torch", "numpy", "stable_baselines3", "sb3_cvar", "sb3_cvar_zoo_hook", "rl_zoo3", "gymnasium", "yaml")


def test_pth_hook_imports_nothing_at_interpreter_start(tmp_path: Path) -> None:
    code = (
        "import sys, json; "
        "print(json.dumps({'finders': [type(f).__name__ for f in sys.meta_path].count('_Sb3CvarZooFinder'), "
        f"'imported': [m for m in {HEAVY!r} if m in sys.modules]}}))"
    )
    import json

    assert json.loads(run(["-c", code], tmp_path).stdout) == {"finders": 1, "imported": []}
    # -X importtime lists every module imported at start-up: none of this package's (setuptools' own editable-install
    # finder, ``__editable___sb3_cvar_*_finder``, is not ours and shows up only for ``pip install -e``).
    lines = run(["-X", "importtime", "-c", "pass"], tmp_path).stderr.splitlines()
    modules = {line.split("|")[-1].strip() for line in lines if line.startswith("import time:")}
    assert not {m for m in modules if m.split(".")[0] in ("sb3_cvar", "sb3_cvar_zoo_hook")}


def test_pth_line_is_idempotent_and_defers_to_the_hook_module() -> None:
    import importlib.util
    import sys as system

    spec = importlib.util.spec_from_file_location(
        "backend", Path(__file__).resolve().parents[1] / "_build" / "sb3_cvar_build.py"
    )
    assert spec is not None and spec.loader is not None
    backend = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(backend)
    line = backend.PTH_TEXT.decode()
    assert line.startswith("import ") and line.count("\n") == 1  # site.py executes one-line "import" entries
    saved = list(system.meta_path)
    try:
        system.meta_path[:] = [f for f in saved if type(f).__name__ != "_Sb3CvarZooFinder"]
        exec(line)
        exec(line)
        finders = [f for f in system.meta_path if type(f).__name__ == "_Sb3CvarZooFinder"]
        assert len(finders) == 1
        assert finders[0].find_spec("json") is None  # only rl_zoo3 concerns it
    finally:
        system.meta_path[:] = saved


def test_hook_can_be_switched_off(tmp_path: Path) -> None:
    code = "import rl_zoo3.utils as u; print('capped_ppo' in u.ALGOS)"
    result = run(["-c", code], tmp_path, env={"SB3_CVAR_NO_ZOO_HOOK": "1"})
    assert result.stdout.strip() == "False"


def test_a_failing_hook_fails_strict_and_warns_otherwise(tmp_path: Path) -> None:
    # Through the .pth hook in a fresh interpreter, with this checkout's code first on the path (run() drops the
    # caller's PYTHONPATH, so the other tests here run the installed sb3-cvar): the patch of rl_zoo3.enjoy's utils
    # is made to fail before rl_zoo3 is imported.
    code = (
        "import sb3_cvar.zoo.enjoy as enjoy\n"
        "def missing(*args): raise AttributeError('get_model_path')\n"
        "enjoy.patch_enjoy = missing\n"
        "import rl_zoo3.utils as u; print('capped_ppo' in u.ALGOS)"
    )
    this_checkout = {"PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    # SB3_CVAR_ZOO_HOOK_STRICT=1 from tests/conftest.py, inherited: import rl_zoo3 fails.
    strict = run(["-c", code], tmp_path, check=False, env=this_checkout)
    assert strict.returncode != 0 and not strict.stdout
    assert "ZooHookWarning: sb3-cvar could not register its algorithms with RL Zoo: AttributeError" in strict.stderr
    # Otherwise a warning, and the zoo runs with what applied (here the --algo names).
    lenient = run(["-c", code], tmp_path, env={**this_checkout, "SB3_CVAR_ZOO_HOOK_STRICT": "0"})
    assert lenient.stdout.strip() == "True"
    assert "ZooHookWarning: sb3-cvar could not register its algorithms with RL Zoo: AttributeError" in lenient.stderr


@pytest.mark.parametrize(
    "env_id", ["CappedAutonomousVehicle-v0", "CappedGuardedMaze-v0", "CappedGuardedMazeDiscrete-v0", "CappedLunarLander-v0"]
)
def test_capped_ppo_trains_on_every_env_with_its_shipped_row(env_id: str, tmp_path: Path) -> None:
    run(train_args("capped_ppo", env_id, 128, SMALL), tmp_path)
    (run_dir,) = (tmp_path / "logs" / "capped_ppo").iterdir()
    with open(run_dir / env_id / "config.yml") as file:
        config = dict(yaml.load(file, Loader=yaml.UnsafeLoader))
    expected = yaml.safe_load((Path(__file__).resolve().parents[1] / "hyperparams" / "capped_ppo.yml").read_text())[env_id]
    for key in ("cvar_alpha", "cap_eta", "min_cap", "gamma", "learning_rate"):
        assert config[key] == expected[key], key


MASKED = {"maskable_cvar_ppo": "MaskableCVaRPPO", "maskable_cvar_pg": "MaskableCVaRPG", "ppo_mask": "MaskablePPO"}
MASKED_ENV = "CappedGuardedMazeDiscrete-v0"


@pytest.fixture(scope="module")
def masked_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One short zoo run per masked baseline, shared by the tests below: ``{algo: its run folder}``."""
    runs = {}
    for algo in MASKED:
        cwd = tmp_path_factory.mktemp(algo)
        run(train_args(algo, MASKED_ENV, 256, ["n_envs:2", "n_steps:64", "batch_size:64"]), cwd)
        (runs[algo],) = (cwd / "logs" / algo).iterdir()
    return runs


@pytest.mark.parametrize("algo", list(MASKED))
def test_masked_baselines_train_with_their_shipped_rows(algo: str, masked_runs: dict[str, Path]) -> None:
    with open(masked_runs[algo] / MASKED_ENV / "config.yml") as file:
        config = dict(yaml.load(file, Loader=yaml.UnsafeLoader))
    expected = yaml.safe_load((Path(__file__).resolve().parents[1] / "hyperparams" / f"{algo}.yml").read_text())[MASKED_ENV]
    for key in ("n_epochs", "learning_rate", "max_grad_norm"):
        assert config[key] == expected[key], key
    assert ("cvar_alpha" in config) == (algo != "ppo_mask")


def test_masked_baselines_load_through_the_zoos_algos(masked_runs: dict[str, Path], tmp_path: Path) -> None:
    # One fresh interpreter loads all three saved models through rl_zoo3's ALGOS, as rl_zoo3.enjoy would.
    code = (
        "import rl_zoo3, sys; from rl_zoo3.utils import ALGOS\n"
        "for algo, path in zip(sys.argv[1::2], sys.argv[2::2]):\n"
        "    print(type(ALGOS[algo].load(path, device='cpu')).__name__)"
    )
    args = [str(arg) for algo, run_dir in masked_runs.items() for arg in (algo, run_dir / f"{MASKED_ENV}.zip")]
    assert run(["-c", code, *args], tmp_path).stdout.split()[-len(MASKED) :] == list(MASKED.values())


def test_masked_return_capping_maze_row_is_the_papers_with_the_reference_update(tmp_path: Path) -> None:
    # Since issue 41 the masked row is capped_ppo's (the paper's settings and the reference code's update), masked:
    # no entropy schedule, no KL stop, the paper's eta; its training options reach config.yml and the model.
    run(train_args("maskable_capped_ppo", "CappedGuardedMaze-v0", 256, SMALL), tmp_path)
    (run_dir,) = (tmp_path / "logs" / "maskable_capped_ppo").iterdir()
    with open(run_dir / "CappedGuardedMaze-v0" / "config.yml") as file:
        config = dict(yaml.load(file, Loader=yaml.UnsafeLoader))
    row = yaml_rows("maskable_capped_ppo")["CappedGuardedMaze-v0"]
    unmasked = dict(yaml_rows("capped_ppo")["CappedGuardedMaze-v0"])
    # The one difference: the unmasked row took SB3's Adam eps 1e-5 in session 28 (screened unmasked only); the masked
    # row keeps PyTorch's 1e-8 (its own screen, eps_ic_16_paper_masked, stopped in session 32: 5/6, mean -11.67).
    assert unmasked["policy_kwargs"].endswith("optimizer_kwargs=dict(fused=True, eps=1e-5))")
    unmasked["policy_kwargs"] = unmasked["policy_kwargs"].replace(", eps=1e-5))", "))")
    assert "callback" not in config and "callback" not in row and row == unmasked
    model = MaskableCappedPPO.load(run_dir / "CappedGuardedMaze-v0.zip", device="cpu")
    assert model.training_options == TrainingOptions(**row["training_options"])
    assert model.cap_eta == 0.2 and model.target_kl is None and model.cap_eta_down is None


@pytest.mark.parametrize(("algo", "algo_class"), [("maskable_cvar_ppo", MaskableCVaRPPO)])
def test_masked_maze_rows_carry_their_per_run_entropy_penalty(algo: str, algo_class: type, tmp_path: Path) -> None:
    # Masked CVaR-PPO's continuous-maze row: the entropy penalty keyed on the batch CVaR reaches config.yml and the
    # model.
    run(train_args(algo, "CappedGuardedMaze-v0", 256, SMALL), tmp_path)
    (run_dir,) = (tmp_path / "logs" / algo).iterdir()
    with open(run_dir / "CappedGuardedMaze-v0" / "config.yml") as file:
        config = dict(yaml.load(file, Loader=yaml.UnsafeLoader))
    row = yaml_rows(algo)["CappedGuardedMaze-v0"]
    penalty = [{"sb3_cvar.callbacks.EntropyCoefficientOnCVaR": {"levels": {-20: -0.02}, "start": 700000}}]
    assert config["callback"] == row["callback"] == penalty
    model = algo_class.load(run_dir / "CappedGuardedMaze-v0.zip", device="cpu")
    # The row's training options, a mapping in the YAML, are the model's (saved and loaded with it).
    assert model.training_options == TrainingOptions(**row["training_options"])
    # Two updates of an unseeded, untrained policy: a batch reached -20 in one CI run and not in others, so the run's
    # level (kept on the model by the callback) is either none or the row's only one.
    assert model.ent_coef_cvar_level in (None, -20.0)


@pytest.mark.parametrize("algo", ["capped_ppo", "maskable_capped_ppo"])
def test_discrete_maze_rows_train_with_sb3s_adam_eps(algo: str, tmp_path: Path) -> None:
    # SB3 gives PPO's Adam eps=1e-5 only when policy_kwargs has no optimizer_kwargs; the rows set fused=True, so they
    # must name eps themselves (PyTorch's 1e-8 turns the near-zero gradients at the maze's optimum into full steps).
    run(train_args(algo, "CappedGuardedMazeDiscrete-v0", 128, ["n_envs:2", "n_steps:64", "batch_size:64", "n_epochs:1"]),
        tmp_path)  # fmt: skip
    (run_dir,) = (tmp_path / "logs" / algo).iterdir()
    cls = {"capped_ppo": CappedPPO, "maskable_capped_ppo": MaskableCappedPPO}[algo]
    model = cls.load(run_dir / "CappedGuardedMazeDiscrete-v0.zip", device="cpu")
    (group,) = model.policy.optimizer.param_groups
    assert group["eps"] == 1e-5 and group["fused"]
    assert model.cap_eta == 0.2 and model.target_kl is None and model.training_options.minibatch_sampling == "permutation"
