"""The handover from ``sb3_cvar_zoo.pth`` to :mod:`sb3_cvar.zoo.hook`, and what a hook that fails to apply does.

Why this module is not in ``sb3_cvar/zoo/``: the finder that ``sb3_cvar_zoo.pth`` installs at interpreter start
calls it on the first import of ``rl_zoo3`` in *every* interpreter of the environment, also when sb3-cvar is not
wanted or cannot be imported. Importing any ``sb3_cvar.*`` module runs ``sb3_cvar/__init__.py`` (torch, SB3, the
algorithms), so the decisions that must come before that import, or that must still work when it fails, live
here, with the standard library only: the switch ``SB3_CVAR_NO_ZOO_HOOK`` (nothing of sb3-cvar is imported), and
the reporting of a failure (:class:`ZooHookWarning`, an error under ``SB3_CVAR_ZOO_HOOK_STRICT``), whose first
case is that ``sb3_cvar.zoo.hook`` cannot be imported at all. Everything else (the post-import finder, the
registration, the patches) is :mod:`sb3_cvar.zoo.hook`'s, which gets :func:`report_failure` as an argument; no
``sb3_cvar`` module imports this one.

Switches (environment variables, read when ``rl_zoo3`` is first imported; ``1``, ``true``, ``yes``, ``on`` in any
case turn them on, anything else, e.g. ``0``, ``false`` or an empty value, leaves them off):

- ``SB3_CVAR_NO_ZOO_HOOK``: no hook (RL Zoo loads unchanged; call ``sb3_cvar.zoo.register_with_zoo()`` yourself).
- ``SB3_CVAR_ZOO_HOOK_STRICT``: a part of the hook that fails to apply raises :class:`ZooHookWarning` (so
  ``import rl_zoo3`` fails) instead of warning; the test suite sets it (``tests/conftest.py``), also for the zoo
  subprocesses it starts.
"""

from __future__ import annotations

import os
import warnings
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from importlib.machinery import ModuleSpec

#: Values of the switches that turn them on (case-insensitive, surrounding blanks ignored).
TRUE_VALUES = frozenset({"1", "true", "yes", "on"})

NO_HOOK_ENV_VAR = "SB3_CVAR_NO_ZOO_HOOK"
STRICT_ENV_VAR = "SB3_CVAR_ZOO_HOOK_STRICT"


class ZooHookWarning(UserWarning):
    """A part of sb3-cvar's RL Zoo hook failed to apply: RL Zoo runs without it (an error under ``STRICT_ENV_VAR``)."""


def _switch(name: str) -> bool:
    return os.environ.get(name, "").strip().lower() in TRUE_VALUES


def _switched_off() -> bool:
    return _switch(NO_HOOK_ENV_VAR)


def report_failure(what: str, error: BaseException) -> None:
    """
    Say that a part of the hook failed: a :class:`ZooHookWarning`, raised instead under ``SB3_CVAR_ZOO_HOOK_STRICT``.

    :param what: What could not be done, e.g. ``"patch rl_zoo3.exp_manager"``.
    :param error: The exception; a :class:`ZooHookWarning` (already reported, turned into an error) is raised as is.
    :raises ZooHookWarning: Under ``SB3_CVAR_ZOO_HOOK_STRICT``, or where warnings filters turn it into an error.
    """
    if isinstance(error, ZooHookWarning):
        raise error
    message = f"sb3-cvar could not {what}: {error!r}; RL Zoo runs without it"
    if _switch(STRICT_ENV_VAR):
        raise ZooHookWarning(f"{message} ({STRICT_ENV_VAR} is set)") from error
    warnings.warn(message, ZooHookWarning, stacklevel=2)


def find_zoo_spec(name: str, path: Any = None, target: Any = None) -> ModuleSpec | None:
    """
    The spec of ``rl_zoo3`` with a loader that registers sb3-cvar once the zoo is loaded (called by the finder
    that ``sb3_cvar_zoo.pth`` installs, on the first import of ``rl_zoo3``).

    :param name: ``"rl_zoo3"``.
    :param path: As in ``importlib.abc.MetaPathFinder.find_spec``.
    :param target: As in ``importlib.abc.MetaPathFinder.find_spec``.
    :return: The module spec, or ``None`` to let the other finders find it unchanged (hook switched off, or
        ``sb3_cvar.zoo.hook`` failed to import: reported by :func:`report_failure`).
    """
    if _switched_off():
        return None
    try:
        from sb3_cvar.zoo.hook import find_zoo_spec as find_hooked_spec
    except Exception as error:  # a broken sb3_cvar must not break RL Zoo for other algorithms
        report_failure("import sb3_cvar.zoo.hook, its RL Zoo registration", error)
        return None
    return find_hooked_spec(name, path, target, report_failure)
