"""The README's and the docs' generated content matches what the code and the committed results give today."""

from __future__ import annotations

import contextlib
import io
import itertools
from pathlib import Path

from benchmarks.evaluation.plan import budget
from benchmarks.evaluation.rows import ROWS
from sb3_cvar import exact

README = Path(__file__).resolve().parents[1] / "README.md"
DOCS = README.parent / "docs"


def test_exact_optima_table_is_the_output_of_the_documented_command() -> None:
    output = io.StringIO()
    with contextlib.redirect_stdout(output):
        exact.main([])
    printed = [line for line in output.getvalue().splitlines() if line.startswith("| Capped")]
    page = DOCS / "guide" / "exact.md"
    in_docs = [line for line in page.read_text().splitlines() if line.startswith("| Capped") and line.count("|") == 7]
    assert printed and in_docs == printed, f"rerun `python -m sb3_cvar.exact` and paste its rows into {page}"


def _readme_command(text: str, marker: str) -> str:
    after = text.split(f"<!-- {marker} -->", 1)[1].lstrip().splitlines()
    assert after[0].startswith("```") and after[1].strip(), marker
    return after[1].strip()


def test_ci_reads_its_commands_from_the_readme() -> None:
    text = README.read_text()
    setup = _readme_command(text, "setup-command")
    assert setup.startswith("pip install torch==2.13.0 && ") and " && python -m rl_zoo3.train --algo capped_ppo" in setup
    # The fast suite and the slow set are complements: together, .ci/run runs every test.
    assert _readme_command(text, "test-command") == 'python -m pytest -m "not slow"'
    assert _readme_command(text, "slow-test-command").startswith("python -m pytest -m slow")
    ci = (README.parent / ".ci" / "run").read_text()
    assert "readme_command test-command" in ci and "readme_command slow-test-command" in ci


def test_the_training_options_table_lists_every_field_at_its_default() -> None:
    import dataclasses

    from sb3_cvar import TrainingOptions

    text = (DOCS / "guide" / "python.md").read_text()
    table = text[text.index("| field | default (SB3) | alternative |") :].split("\n\n")[0].splitlines()[2:]
    rows = {line.split("|")[1].strip().strip("`"): line.split("|")[2].strip() for line in table}
    fields = {field.name: field.default for field in dataclasses.fields(TrainingOptions)}
    assert list(rows) == list(fields)
    for name, default in fields.items():
        assert rows[name].startswith(f"`{default!r}`".replace("'", '"')), (name, rows[name])


def _argument_table(text: str) -> dict[str, str]:
    table = text[text.index("| argument | default | what it is |") :].split("\n\n")[0].splitlines()[2:]
    return {line.split("|")[1].strip().strip("`"): line.split("|")[2].strip().strip("`") for line in table}


def test_the_capped_ppo_argument_table_is_its_signature_beyond_ppos() -> None:
    import inspect

    from stable_baselines3 import PPO

    from sb3_cvar import CappedPPO

    ppo = set(inspect.signature(PPO.__init__).parameters)
    extras = {
        name: parameter.default
        for name, parameter in inspect.signature(CappedPPO.__init__).parameters.items()
        if name not in ppo
    }
    table = _argument_table((DOCS / "guide" / "python.md").read_text())
    assert list(table) == list(extras)
    assert {name: table[name] for name in extras} == {name: repr(default) for name, default in extras.items()}


def _train_commands(text: str) -> list[str]:
    """The README's ``rl_zoo3.train`` commands, continuation lines joined."""
    joined = text.replace("\\\n", " ")
    return [line.split("#")[0].strip() for line in joined.splitlines() if line.startswith("python -m rl_zoo3.train")]


def _option(command: str, flag: str) -> str | None:
    words = command.split()
    return words[words.index(flag) + 1] if flag in words else None


def test_the_docs_two_stage_recipes_are_evaluation_rows() -> None:
    # A recipe the docs give (one algorithm, then another continuing its model with -i) is what a block measured:
    # an evaluation row with the same algorithms, env and budgets, and the -i path is where the first command saves.
    commands = _train_commands((DOCS / "guide" / "zoo.md").read_text())
    recipes = [(first, then) for first, then in itertools.pairwise(commands) if _option(then, "-i")]
    assert len(recipes) >= 2
    for first, then in recipes:
        algo, env, steps = _option(first, "--algo"), _option(first, "--env"), int(_option(first, "-n"))
        assert _option(then, "-i") == f"logs/{algo}/{env}_1/{env}.zip"
        assert _option(then, "--env") == env
        matching = [
            row for row in ROWS.values()
            if row.start_from is not None and (row.start_from.algo, row.algo, row.env) == (algo, _option(then, "--algo"), env)
            and (budget(row.start_from), budget(row)) == (steps, int(_option(then, "-n")))
        ]  # fmt: skip
        assert matching, f"no evaluation row runs {first!r} then {then!r}"


def _results_table_module():  # docs/_ext is not a package: loaded by path, as Sphinx loads it
    import importlib.util

    spec = importlib.util.spec_from_file_location("results_table", DOCS / "_ext" / "results_table.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_readmes_results_table_is_generated_from_the_evaluation_blocks() -> None:
    text = README.read_text()
    in_readme = text.split("<!-- results-table -->\n", 1)[1].split("\n<!-- /results-table -->", 1)[0]
    assert in_readme == _results_table_module().short_table(), "rerun `python docs/_ext/results_table.py`"


def test_the_results_table_agrees_with_the_headline_table_of_results_md() -> None:
    # Two views of the same blocks: the CSV's per-run lines and RESULTS.md's headline table (seeds meeting, mean).
    results = _results_table_module()
    blocks, criteria = results.latest_blocks(), results.headline_criteria()
    assert set(results.HEADLINE_ROWS) <= set(criteria)
    for name in results.HEADLINE_ROWS:
        row = criteria[name]
        assert row["seeds meeting it"] == f"{blocks.loc[name, 'successes']}/{blocks.loc[name, 'done']}", name
        mean = blocks.loc[name, "mean"]  # NaN while a new block has no finished run: RESULTS.md leaves it blank
        assert row["mean"].split(" ± ")[0] == ("" if mean != mean else f"{mean:.2f}"), name
        assert row["target"] != "comparison", f"{name} is a figure's line, not a shipped row"


def test_the_quick_starts_numbers_are_the_betting_blocks() -> None:
    import pandas as pd

    runs = pd.read_csv(README.parent / "benchmarks" / "results" / "evaluation.csv")
    betting = runs[(runs["row"] == "betting") & (runs["block"] == runs.loc[runs["row"] == "betting", "block"].max())]
    quickstart = (DOCS / "guide" / "quickstart.md").read_text()
    assert f"averaged {betting['exact_cvar_final'].mean():.2f}" in quickstart
    cpu = betting["cpu_time_s"]
    for text in (README.read_text(), quickstart):
        assert f"{cpu.min():,.0f}-{cpu.max():,.0f} s (median {cpu.median():.0f} s)" in text
