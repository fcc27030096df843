"""Struct types that carry many arrays into compiled code as one argument.

Passing thirty arrays to a compiled function costs about 0.25 µs each at the call
boundary (numba types every argument); a NamedTuple of them costs more. A numba
``StructRef`` is typed once, so a kernel taking ``(tables, work)`` pays for two
arguments, and the arrays inside stay shared with Python (a kernel writing
``work.dtheta_prev[:] = …`` is seen by the caller).

:func:`define_struct` makes the numba type and its Python proxy from one field list;
each struct also needs a constructor written out field by field (numba cannot set
attributes by computed name, and only functions with a source file can be cached):
see :mod:`planner.tables`. Python keeps its own references to the arrays it puts in
(the proxy has no Python-side attribute access). Under ``NUMBA_DISABLE_JIT`` the proxy
is a plain Python class with the same attributes, so the kernels run unchanged as Python.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from numba.core import types
from numba.experimental import structref

from . import INTERPRETED

F1 = types.float64[::1]  # (n,) C-contiguous float64
F2 = types.float64[:, ::1]
F3 = types.float64[:, :, ::1]
I1 = types.int64[::1]
I2 = types.int64[:, ::1]
B1 = types.boolean[::1]
B2 = types.boolean[:, ::1]
INT = types.int64
FLOAT = types.float64
BOOL = types.boolean

Fields = Sequence[tuple[str, types.Type]]


class _PlainStruct:
    """Interpreted-mode stand-in for a StructRef proxy: attributes, nothing else."""

    __slots__: tuple[str, ...] = ()

    def __init__(self, **values: object) -> None:
        missing = set(self.__slots__) - set(values)
        if missing:
            raise TypeError(f"{type(self).__name__} needs {sorted(missing)}")
        for name, value in values.items():
            setattr(self, name, value)


def define_struct(name: str, fields: Fields, module: str) -> tuple[type, object]:
    """``(proxy class, numba type instance)`` of a struct with ``fields``.

    The classes are registered under ``module`` (``<module>.<name>`` and
    ``<module>.<name>Type``) so that numba's on-disk cache can find them again.
    """
    field_names = tuple(f for f, _ in fields)
    mod = sys.modules[module]
    if INTERPRETED:
        proxy = type(name, (_PlainStruct,), {"__slots__": field_names, "__module__": module})
        setattr(mod, name, proxy)
        return proxy, None
    type_class = type(f"{name}Type", (types.StructRef,), {"__module__": module})
    type_class.__qualname__ = f"{name}Type"
    structref.register(type_class)
    proxy = type(name, (structref.StructRefProxy,), {"__module__": module})
    proxy.__qualname__ = name
    structref.define_boxing(type_class, proxy)
    setattr(mod, f"{name}Type", type_class)
    setattr(mod, name, proxy)
    return proxy, type_class(list(fields))
