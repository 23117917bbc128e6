"""What runs when ``rl_zoo3`` is first imported: sb3-cvar's registration, applied once the zoo has loaded.

RL Zoo has no plugin mechanism: ``--algo`` choices come from the dict ``rl_zoo3.utils.ALGOS`` and the default
hyperparameter file is ``rl_zoo3/hyperparams/{algo}.yml`` inside the installed zoo. So ``sb3_cvar_zoo.pth``
(installed at the root of site-packages by the build backend in ``_build/``) puts a finder on ``sys.meta_path`` at
interpreter start, without importing anything. The first time ``rl_zoo3`` is imported, that finder calls the
top-level ``sb3_cvar_zoo_hook.find_zoo_spec`` (standard library only; its docstring says why it is not in this
package), which imports this module and calls :func:`find_zoo_spec`. That returns the zoo's own spec with a loader
that, right after ``rl_zoo3`` has run, calls :func:`register_on_import`: :func:`sb3_cvar.zoo.register_with_zoo`,
given :func:`when_imported` for the patch of ``rl_zoo3.exp_manager`` (applied when the zoo imports it).

Every step is guarded by the ``report`` function the handover passes (``sb3_cvar_zoo_hook.report_failure``): a step
that fails to apply is reported (a ``ZooHookWarning``, or an error under ``SB3_CVAR_ZOO_HOOK_STRICT=1``, as in the
test suite) instead of breaking ``import rl_zoo3`` for other algorithms. Without ``report``, failures propagate.
The imports go one way: ``sb3_cvar_zoo_hook`` -> this module -> :mod:`sb3_cvar.zoo.registration`.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from importlib.machinery import ModuleSpec
from types import ModuleType
from typing import Any

from sb3_cvar.zoo.registration import register_with_zoo

__all__ = ["Report", "find_zoo_spec", "register_on_import", "when_imported"]

#: ``report(what, error)``: say that the step ``what`` (e.g. ``"patch rl_zoo3.exp_manager"``) failed with ``error``.
Report = Callable[[str, BaseException], None]

_CALLBACKS: dict[str, list[Callable[[ModuleType], None]]] = {}


class _PostImportFinder:
    """A meta-path finder that finds nothing itself: it wraps the real loader of watched modules."""

    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> ModuleSpec | None:
        if fullname not in _CALLBACKS:
            return None
        spec = None
        for finder in sys.meta_path:
            if finder is self or not hasattr(finder, "find_spec"):
                continue
            spec = finder.find_spec(fullname, path, target)
            if spec is not None:
                break
        loader = getattr(spec, "loader", None)
        if loader is None or not hasattr(loader, "exec_module"):
            return spec
        exec_module = loader.exec_module

        def exec_module_then_notify(module: ModuleType) -> None:
            exec_module(module)
            for callback in _CALLBACKS.pop(fullname, ()):
                callback(module)

        loader.exec_module = exec_module_then_notify  # type: ignore[method-assign]
        return spec


def when_imported(name: str, callback: Callable[[ModuleType], None]) -> None:
    """
    Call ``callback(module)`` right after module ``name`` has been imported (now, if it already has been).

    :param name: Fully qualified module name.
    :param callback: Function of the module object.
    """
    module = sys.modules.get(name)
    if module is not None:
        callback(module)
        return
    _CALLBACKS.setdefault(name, []).append(callback)
    if not any(isinstance(finder, _PostImportFinder) for finder in sys.meta_path):
        sys.meta_path.insert(0, _PostImportFinder())


def _guarded(what: str, callback: Callable[[ModuleType], None], report: Report | None) -> Callable[[ModuleType], None]:
    def apply(module: ModuleType) -> None:
        try:
            callback(module)
        except Exception as error:
            if report is None:
                raise
            report(what, error)

    return apply


def register_on_import(zoo: ModuleType, report: Report | None = None) -> None:
    """
    Register sb3-cvar with the zoo just imported: :func:`sb3_cvar.zoo.register_with_zoo`, with the patches of zoo
    modules not imported yet deferred to their import (:func:`when_imported`).

    :param zoo: The ``rl_zoo3`` module.
    :param report: Called with what failed and the error if the registration, or a deferred patch, raises;
        ``None``: the error propagates.
    """

    def deferred(name: str, callback: Callable[[ModuleType], None]) -> None:
        when_imported(name, _guarded(f"patch {name}", callback, report))

    _guarded("register its algorithms with RL Zoo", lambda _: register_with_zoo(deferred), report)(zoo)


def find_zoo_spec(name: str, path: Any = None, target: Any = None, report: Report | None = None) -> ModuleSpec | None:
    """
    The spec of ``rl_zoo3`` with a loader that calls :func:`register_on_import` once the zoo has run.

    :param name: ``"rl_zoo3"``.
    :param path: As in ``importlib.abc.MetaPathFinder.find_spec``.
    :param target: As in ``importlib.abc.MetaPathFinder.find_spec``.
    :param report: Passed to :func:`register_on_import`.
    :return: The module spec (``None`` if no other finder finds ``name``).
    """
    _CALLBACKS.setdefault(name, []).append(lambda module: register_on_import(module, report))
    return _PostImportFinder().find_spec(name, path, target)
