"""The package's and the benchmarks' modules stay small enough to read (issue 27: none over 400 lines)."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
MODULES = sorted(path for folder in ("sb3_cvar", "envs", "benchmarks") for path in (REPO / folder).rglob("*.py"))
MAX_LINES = 400


def test_the_modules_are_found() -> None:
    assert REPO / "sb3_cvar" / "capped_ppo" / "capped_ppo.py" in MODULES
    assert REPO / "benchmarks" / "evaluate.py" in MODULES


@pytest.mark.parametrize("path", MODULES, ids=lambda path: str(path.relative_to(REPO)))
def test_no_module_is_over_400_lines(path: Path) -> None:
    lines = len(path.read_text().splitlines())
    assert lines <= MAX_LINES, f"{path.relative_to(REPO)} has {lines} lines; split it by role"
