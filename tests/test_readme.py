"""The README's generated content matches what the code computes today."""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

from sb3_cvar import exact

README = Path(__file__).resolve().parents[1] / "README.md"


def test_exact_optima_table_is_the_output_of_the_documented_command() -> None:
    output = io.StringIO()
    with contextlib.redirect_stdout(output):
        exact.main([])
    printed = [line for line in output.getvalue().splitlines() if line.startswith("| Capped")]
    in_readme = [line for line in README.read_text().splitlines() if line.startswith("| Capped") and line.count("|") == 7]
    assert printed and in_readme == printed, "rerun `python -m sb3_cvar.exact` and paste its rows into the README"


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
