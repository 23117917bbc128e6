"""The code in the documentation runs: the README's and every ``docs/`` page's examples, so that none can drift.

Fast: every Python block compiles and its imports resolve; every YAML block parses; every RL Zoo command names an
algorithm the zoo knows, a registered env and only flags the zoo's script defines. Slow: each page's Python blocks
run in order, as one script (later blocks may use earlier ones' names), in a fresh interpreter in a temporary folder.
"""

from __future__ import annotations

import ast
import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
PAGES = [REPO / "README.md", *sorted((REPO / "docs").rglob("*.md"))]
PAGES = [page for page in PAGES if "_build" not in page.parts and "_generated" not in page.parts]
FENCE = re.compile(r"^```(\w+)\n(.*?)^```", re.MULTILINE | re.DOTALL)


def _blocks(page: Path, language: str) -> list[str]:
    return [code for lang, code in FENCE.findall(page.read_text()) if lang == language]


def _id(page: Path) -> str:
    return str(page.relative_to(REPO))


PYTHON_PAGES = [page for page in PAGES if _blocks(page, "python")]


def test_the_docs_have_examples_to_run() -> None:
    names = {_id(page) for page in PYTHON_PAGES}
    assert {"README.md", "docs/guide/quickstart.md", "docs/guide/python.md", "docs/modules/capped_ppo.md"} <= names


@pytest.mark.parametrize("page", PYTHON_PAGES, ids=_id)
def test_python_blocks_compile_and_their_imports_resolve(page: Path) -> None:
    for code in _blocks(page, "python"):
        tree = ast.parse(code, filename=_id(page))
        statements = [node for node in tree.body if isinstance(node, ast.Import | ast.ImportFrom)]
        imports = ast.Module(body=statements, type_ignores=[])
        exec(compile(imports, _id(page), "exec"), {})


@pytest.mark.parametrize("page", [page for page in PAGES if _blocks(page, "yaml")], ids=_id)
def test_yaml_blocks_parse(page: Path) -> None:
    for code in _blocks(page, "yaml"):
        assert yaml.safe_load(code)


def _zoo_commands() -> list[tuple[Path, str, list[str]]]:
    commands = []
    for page in PAGES:
        for code in _blocks(page, "bash"):
            for line in code.replace("\\\n", " ").splitlines():
                for command in line.split("#")[0].split("&&"):
                    words = command.split()
                    if words[:2] == ["python", "-m"] and len(words) > 2 and words[2] in ("rl_zoo3.train", "rl_zoo3.enjoy"):
                        commands.append((page, words[2], words[3:]))
    return commands


def test_zoo_commands_name_known_algorithms_envs_and_flags() -> None:
    import gymnasium as gym
    import rl_zoo3.utils

    import sb3_cvar  # noqa: F401  (registers the envs)

    commands = _zoo_commands()
    assert len(commands) >= 10
    for page, module, args in commands:
        spec = importlib.util.find_spec(module)  # the script's source, read, not run (importing it would train)
        assert spec is not None and spec.origin is not None
        script = Path(spec.origin).read_text()
        where = f"{_id(page)}: python -m {module} {' '.join(args)}"
        for flag in (word.split("=")[0] for word in args if re.match(r"^--?[A-Za-z]", word)):
            assert f'"{flag}"' in script, f"{where}: {flag} is not a flag of {module}"
        algo = args[args.index("--algo") + 1]
        env_id = args[args.index("--env") + 1]
        assert algo in rl_zoo3.utils.ALGOS, where
        assert env_id in gym.registry, where


@pytest.mark.slow
@pytest.mark.parametrize("page", PYTHON_PAGES, ids=_id)
def test_python_blocks_run(page: Path, tmp_path: Path) -> None:
    script = tmp_path / "page.py"
    script.write_text("\n\n".join(_blocks(page, "python")))
    environment = {**os.environ, "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    result = subprocess.run([sys.executable, script], cwd=tmp_path, env=environment, capture_output=True, text=True,
                            timeout=900)  # fmt: skip
    assert result.returncode == 0, f"{_id(page)}'s examples failed:\n{result.stdout[-2000:]}\n{result.stderr[-4000:]}"


@pytest.mark.parametrize("page", PAGES, ids=_id)
def test_every_code_fence_is_closed_before_the_next_opens(page: Path) -> None:
    """An unclosed fence turns the rest of the page into code (the headings after it vanish from the docs)."""
    inside = None
    for number, line in enumerate(page.read_text().splitlines(), 1):
        if not line.startswith("```"):
            continue
        if inside is None:
            inside = number
        elif line.strip() == "```":
            inside = None
        else:
            pytest.fail(f"{_id(page)}:{number}: {line!r} opens a block inside the one opened at line {inside}")
    assert inside is None, f"{_id(page)}: the block opened at line {inside} is never closed"
