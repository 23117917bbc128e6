"""Make RL Zoo see sb3-cvar's algorithms and hyperparameters, with no extra flags.

RL Zoo has no plugin mechanism: ``--algo`` choices come from the dict ``rl_zoo3.utils.ALGOS`` and the default
hyperparameter file is ``rl_zoo3/hyperparams/{algo}.yml`` inside the installed zoo. So ``sb3_cvar_zoo.pth``
(installed at the root of site-packages by the build backend in ``_build/``) puts a six-line finder on
``sys.meta_path`` at interpreter start, without importing anything. The first time ``rl_zoo3`` is imported, that
finder imports this module and calls :func:`find_zoo_spec`, which lets ``rl_zoo3`` load as usual and then runs
``sb3_cvar.zoo.register_with_zoo(when_imported)``.

This module owns the handover: it imports ``sb3_cvar.zoo`` (lazily, once ``rl_zoo3`` is loaded) and gives it
:func:`when_imported` for the deferred ``ExperimentManager`` patch; ``sb3_cvar.zoo`` never imports this module.

Standard library only. Set ``SB3_CVAR_NO_ZOO_HOOK=1`` (or ``true``, ``yes``, ``on``) to switch the hook off;
``0``, ``false`` or an empty value leave it on.
"""

import sys

_CALLBACKS: dict = {}


class _PostImportFinder:
    """A meta-path finder that finds nothing itself: it wraps the real loader of watched modules."""

    def find_spec(self, fullname, path=None, target=None):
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

        def exec_module_then_notify(module):
            exec_module(module)
            for callback in _CALLBACKS.pop(fullname, ()):
                callback(module)

        loader.exec_module = exec_module_then_notify
        return spec


def when_imported(name, callback):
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


def _register_with_zoo(_module):
    try:
        from sb3_cvar.zoo import register_with_zoo
    except Exception as error:  # a broken sb3_cvar must not break RL Zoo for other algorithms
        import warnings

        warnings.warn(f"sb3-cvar could not register its algorithms with RL Zoo: {error!r}", stacklevel=2)
        return
    register_with_zoo(when_imported)


#: Values of ``SB3_CVAR_NO_ZOO_HOOK`` that switch the hook off (case-insensitive); anything else (``0``, ``false``,
#: empty) leaves it on.
TRUE_VALUES = frozenset({"1", "true", "yes", "on"})


def _switched_off():
    import os

    return os.environ.get("SB3_CVAR_NO_ZOO_HOOK", "").strip().lower() in TRUE_VALUES


def find_zoo_spec(name, path=None, target=None):
    """
    The spec of ``rl_zoo3`` with a loader that registers sb3-cvar once the zoo is loaded (called by the finder
    that ``sb3_cvar_zoo.pth`` installs, on the first import of ``rl_zoo3``).

    :param name: ``"rl_zoo3"``.
    :param path: As in ``importlib.abc.MetaPathFinder.find_spec``.
    :param target: As in ``importlib.abc.MetaPathFinder.find_spec``.
    :return: The module spec, or ``None`` to let the other finders find it unchanged (hook switched off).
    """
    if _switched_off():
        return None
    _CALLBACKS.setdefault(name, []).append(_register_with_zoo)
    return _PostImportFinder().find_spec(name, path, target)

