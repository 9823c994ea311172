"""A cheaper constructor for the frozen dataclasses that every race step creates.

A frozen dataclass sets each field through ``object.__setattr__`` (its own ``__setattr__``
refuses); for the handful of records made per 0.2 s step (states, observations, actions, MPC
results) that is a measurable share of a headless trial. ``fast_init`` replaces the generated
``__init__`` by one with the same signature and defaults that fills the instance ``__dict__``
directly; the class stays frozen (assignment still raises), and ``repr``, ``==``, ``hash``,
``dataclasses.replace`` and pickling are unchanged.
"""

from __future__ import annotations

import dataclasses
from typing import TypeVar

T = TypeVar("T")


def fast_init(cls: type[T]) -> type[T]:
    """Class decorator for a frozen, non-slots dataclass whose fields have no default factory."""
    if not dataclasses.is_dataclass(cls) or not cls.__dataclass_params__.frozen or hasattr(cls, "__slots__"):
        raise TypeError(f"{cls.__name__}: fast_init needs a frozen dataclass without slots")
    names, signature, defaults = [], [], {}
    for f in dataclasses.fields(cls):
        if not f.init or f.kw_only:
            raise TypeError(f"{cls.__name__}.{f.name}: fast_init needs positional init fields only")
        if f.default_factory is not dataclasses.MISSING:
            raise TypeError(f"{cls.__name__}.{f.name}: fast_init does not support default factories")
        if f.default is dataclasses.MISSING:
            signature.append(f.name)
        else:
            defaults[f"_default_{f.name}"] = f.default
            signature.append(f"{f.name}=_default_{f.name}")
        names.append(f.name)
    body = ", ".join(f"{name}={name}" for name in names)
    source = f"def __init__(self, {', '.join(signature)}):\n    self.__dict__.update({body})\n"
    namespace: dict = {}
    exec(source, defaults, namespace)  # the same technique dataclasses uses for its own __init__
    init = namespace["__init__"]
    init.__qualname__ = f"{cls.__qualname__}.__init__"
    init.__doc__ = cls.__init__.__doc__
    cls.__init__ = init
    return cls
