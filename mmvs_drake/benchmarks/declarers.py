"""Benchmarks' access to the callbacks a ``LeafSystem`` declares, while a diagram is built.

:func:`patched_declarers` replaces, while open, each named ``LeafSystem.Declare…``
method by one that hands every callback argument (a callable that is not a
class) through ``transform(system, callback)`` before declaring it. The loop's
timer (:mod:`.loop_python`) wraps the callbacks in a timer; the floor
(:mod:`.floor`) replaces the update callbacks by one that does nothing.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterable, Iterator

from pydrake.systems.framework import LeafSystem


def is_callback(value) -> bool:
    """Whether a declarer's argument is a callback (a callable that is not a class)."""
    return callable(value) and not isinstance(value, type)


@contextlib.contextmanager
def patched_declarers(
    names: Iterable[str], transform: Callable[[LeafSystem, Callable], Callable]
) -> Iterator[None]:
    """While open, the ``LeafSystem`` methods ``names`` declare ``transform``'s callbacks."""
    originals = {name: getattr(LeafSystem, name) for name in names}

    def declarer(original):
        def declare(self, *args, **kwargs):
            args = [transform(self, a) if is_callback(a) else a for a in args]
            kwargs = {k: transform(self, a) if is_callback(a) else a for k, a in kwargs.items()}
            return original(self, *args, **kwargs)

        return declare

    try:
        for name, original in originals.items():
            setattr(LeafSystem, name, declarer(original))
        yield
    finally:
        for name, original in originals.items():
            setattr(LeafSystem, name, original)
