"""One source, compiled on the host: numba over the twin's and the module logic's plain functions.

The module logic (:mod:`vttmod`) is written once, as plain functions over flat
lists of floats, so that it runs under MicroPython on the ESP32. The digital twin
runs the same source compiled: :func:`compiled` hands a plain function to numba
after rebinding, in a copy of its globals, every plain function it calls from
:data:`COMPILED_MODULES` to its compiled version (numba cannot call an
undecorated function), and so on down the call graph. Nothing is edited or
decorated at its source; the interpreted functions stay what they were.

The compiled code is cached on disk (numba's ``cache=True``, next to each source
file). numba keys its cache on the function's own source file only; a change in a
function it calls, in another file, would leave a stale entry. So the name each
copy is cached under carries a hash of every file in :data:`COMPILED_MODULES`:
any change there recompiles everything once (a few seconds).

``NUMBA_DISABLE_JIT=1`` runs the same functions interpreted: the readable
reference of the compiled twin, and how the tests check one against the other.
"""

from __future__ import annotations

import hashlib
import importlib.util
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba

#: Modules whose plain functions are compiled when a compiled function calls them.
COMPILED_MODULES = (
    "vttmod.modes",
    "vttmod.sensing",
    "vttmod.member_loop",
    "vttmod.module",
    "vtt.sim.actuator",
    "vtt.sim.sensors",
    "vtt.sim.link",
    "vtt.sim.stability",
    "vtt.sim.kernel",
)

_compiled: dict[Callable[..., Any], Any] = {}
_stamp: list[str] = []


def source_stamp() -> str:
    """Short hash of the source of every module in :data:`COMPILED_MODULES`."""
    if not _stamp:
        digest = hashlib.sha1()
        for name in COMPILED_MODULES:
            spec = importlib.util.find_spec(name)
            if spec is None or spec.origin is None:
                raise ImportError(f"cannot find the source of {name} to compile it")
            digest.update(Path(spec.origin).read_bytes())
        _stamp.append(digest.hexdigest()[:10])
    return _stamp[0]


def _called_names(code: types.CodeType) -> set[str]:
    """Global names that ``code`` (and the code nested in it) may refer to."""
    names = set(code.co_names)
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            names |= _called_names(const)
    return names


def compiled(function: Callable[..., Any]) -> Any:
    """The numba dispatcher of ``function`` (a plain function of a compiled module),
    its callees bound to their compiled versions; one per function, cached on disk."""
    done = _compiled.get(function)
    if done is not None:
        return done
    if function.__module__ not in COMPILED_MODULES:
        raise ValueError(
            f"{function.__module__}.{function.__qualname__} is not in a compiled module; "
            f"compiled modules: {list(COMPILED_MODULES)}"
        )
    namespace = dict(function.__globals__)
    for name in _called_names(function.__code__):
        value = namespace.get(name)
        if isinstance(value, types.FunctionType) and value.__module__ in COMPILED_MODULES:
            namespace[name] = compiled(value)
    twin = types.FunctionType(
        function.__code__, namespace, function.__name__, function.__defaults__
    )
    twin.__module__ = function.__module__
    twin.__qualname__ = f"{function.__qualname__}_{source_stamp()}"
    twin.__doc__ = function.__doc__
    dispatcher = numba.njit(cache=True)(twin)
    _compiled[function] = dispatcher
    return dispatcher


def entry_point(dispatcher: Any, *args: Any) -> Callable[..., Any]:
    """The compiled entry of ``dispatcher`` for arguments typed like ``args``: calling it
    skips numba's typing of every argument at every call (microseconds for tuples of
    arrays). The caller must keep passing arguments of exactly these types. Under
    ``NUMBA_DISABLE_JIT`` ``dispatcher`` is the plain function, returned as it is."""
    if not isinstance(dispatcher, numba.core.dispatcher.Dispatcher):
        return dispatcher  # type: ignore[no-any-return]
    signature = tuple(dispatcher.typeof_pyval(a) for a in args)
    return dispatcher.compile(signature)  # type: ignore[no-any-return]


class FastCall:
    """``compiled(function)`` called through :func:`entry_point`, bound at the first call.

    For one owner's repeated calls with arguments of unchanging types (the same
    arrays, or arrays of the same dtype and shape rank).
    """

    def __init__(self, function: Callable[..., Any]) -> None:
        self._dispatcher = compiled(function)
        self._entry: Callable[..., Any] | None = None

    def __call__(self, *args: Any) -> Any:
        if self._entry is None:
            self._entry = entry_point(self._dispatcher, *args)
        return self._entry(*args)
