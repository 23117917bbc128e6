"""sb3-cvar's RL Zoo hook: a part that fails to apply raises under ``SB3_CVAR_ZOO_HOOK_STRICT`` and warns otherwise.

In this process, on the zoo it has already imported (the hook's steps are idempotent); the same through the
``.pth`` hook in a fresh interpreter is ``tests/test_zoo.py``'s ``test_a_failing_hook_fails_strict_and_warns_otherwise``.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator

import pytest
import rl_zoo3
import rl_zoo3.exp_manager
import rl_zoo3.utils

import sb3_cvar.zoo.hook as zoo_hook
import sb3_cvar_zoo_hook
from sb3_cvar_zoo_hook import NO_HOOK_ENV_VAR, STRICT_ENV_VAR, ZooHookWarning, report_failure


def test_the_suite_applies_the_hook_strictly() -> None:
    # tests/conftest.py, in os.environ so that the zoo subprocesses the tests start inherit it.
    assert os.environ[STRICT_ENV_VAR] == "1"
    assert "capped_ppo" in rl_zoo3.utils.ALGOS
    assert getattr(rl_zoo3.exp_manager.ExperimentManager.__init__, "_sb3_cvar_patched", False)


@pytest.fixture(params=[True, False], ids=["strict", "lenient"])
def strict(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> bool:
    """``SB3_CVAR_ZOO_HOOK_STRICT`` on (``1``) or off (``0``) for one test."""
    monkeypatch.setenv(STRICT_ENV_VAR, "1" if request.param else "0")
    return bool(request.param)


@contextlib.contextmanager
def fails_to_apply(strict: bool, match: str) -> Iterator[None]:
    """
    Expect a :class:`ZooHookWarning` matching ``match``: raised under strict, a warning otherwise.

    :param strict: Whether ``SB3_CVAR_ZOO_HOOK_STRICT`` is on.
    :param match: Regular expression the message must match.
    """
    with pytest.raises(ZooHookWarning, match=match) if strict else pytest.warns(ZooHookWarning, match=match):
        yield


def test_a_missing_patch_target_raises_under_strict_and_warns_otherwise(strict: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    # rl_zoo3.exp_manager without ExperimentManager: the (here immediate) patch of the zoo's manager cannot apply.
    monkeypatch.delattr(rl_zoo3.exp_manager, "ExperimentManager")
    with fails_to_apply(strict, r"could not patch rl_zoo3\.exp_manager: AttributeError.*ExperimentManager"):
        zoo_hook.register_on_import(rl_zoo3, report_failure)
    assert "capped_ppo" in rl_zoo3.utils.ALGOS  # what applied before the failure stays


def test_a_failing_registration_raises_under_strict_and_warns_otherwise(strict: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    def broken(when_imported: object = None) -> None:
        raise RuntimeError("zoo changed")

    monkeypatch.setattr(zoo_hook, "register_with_zoo", broken)
    with fails_to_apply(strict, r"could not register its algorithms with RL Zoo: RuntimeError\('zoo changed'\)"):
        zoo_hook.register_on_import(rl_zoo3, report_failure)


def test_without_a_report_function_failures_propagate(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delattr(rl_zoo3.exp_manager, "ExperimentManager")
    with pytest.raises(AttributeError, match="ExperimentManager"):
        zoo_hook.register_on_import(rl_zoo3)


def test_an_unimportable_hook_module_raises_under_strict_and_warns_otherwise(
    strict: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The handover's own failure: sb3_cvar.zoo.hook cannot be imported (a None entry in sys.modules stops an import).
    monkeypatch.setitem(sys.modules, "sb3_cvar.zoo.hook", None)
    monkeypatch.delenv(NO_HOOK_ENV_VAR, raising=False)
    with fails_to_apply(
        strict, r"could not import sb3_cvar\.zoo\.hook, its RL Zoo registration: (ModuleNotFound|Import)Error"
    ):
        assert sb3_cvar_zoo_hook.find_zoo_spec("rl_zoo3") is None  # (lenient) the zoo then loads unchanged


def test_the_switched_off_hook_imports_nothing(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "sb3_cvar.zoo.hook", None)  # an import would fail, and strict mode raise
    monkeypatch.setenv(NO_HOOK_ENV_VAR, "1")
    assert sb3_cvar_zoo_hook.find_zoo_spec("rl_zoo3") is None


def test_a_failure_already_reported_is_raised_as_is(monkeypatch: pytest.MonkeyPatch) -> None:
    # A deferred patch's failure raised under strict passes through the registration's guard unchanged.
    monkeypatch.setenv(STRICT_ENV_VAR, "0")
    reported = ZooHookWarning("sb3-cvar could not patch rl_zoo3.exp_manager")
    with pytest.raises(ZooHookWarning) as raised:
        report_failure("register its algorithms with RL Zoo", reported)
    assert raised.value is reported
