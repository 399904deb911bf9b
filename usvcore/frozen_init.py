"""A cheaper ``__init__`` for the frozen dataclasses the control step builds every sample.

A frozen dataclass's generated ``__init__`` sets each field through ``object.__setattr__`` (its own ``__setattr__``
refuses): about 0.2 µs a field, 2 µs for a ten-field result, and the control step builds some fifty fields a sample
(the estimate, the MPC's result and target, the tracker's and the reference's errors, the step's answer).
:func:`dict_init` gives such a class an ``__init__`` with the same signature and defaults that fills the
instance's ``__dict__`` in one call (a third of the cost); everything else (frozen afterwards, ``__eq__``,
``__hash__``, ``__repr__``, ``replace``) is the dataclass's own.
"""

from __future__ import annotations

import dataclasses
from typing import Any, TypeVar

T = TypeVar("T", bound=type)


def dict_init(cls: T) -> T:
    """Replace the generated ``__init__`` of the frozen dataclass ``cls`` (apply above ``@dataclass``).

    Refused (TypeError naming the class): not a frozen dataclass, ``__slots__`` (no instance dict), a
    ``__post_init__``, keyword-only fields, fields with ``init=False`` or a ``default_factory`` (the generated
    ``__init__`` handles those; these classes have none)."""
    name = cls.__qualname__
    params = getattr(cls, "__dataclass_params__", None)
    if params is None or not params.frozen:
        raise TypeError(f"dict_init: {name} must be a frozen dataclass")
    if "__slots__" in cls.__dict__ or hasattr(cls, "__post_init__"):
        raise TypeError(f"dict_init: {name} must have an instance dict and no __post_init__")
    signature, names = [], []
    defaults: dict[str, object] = {}
    for f in dataclasses.fields(cls):
        if not f.init or f.kw_only or f.default_factory is not dataclasses.MISSING:
            raise TypeError(f"dict_init: {name}.{f.name} must be a plain positional field")
        if f.default is dataclasses.MISSING:
            signature.append(f.name)
        else:
            defaults[f"_default_{f.name}"] = f.default
            signature.append(f"{f.name}=_default_{f.name}")
        names.append(f.name)
    source = (f"def __init__(self, {', '.join(signature)}):\n"
              f"    self.__dict__.update({', '.join(f'{n}={n}' for n in names)})\n")  # fmt: skip
    namespace = dict(defaults)
    exec(source, namespace)  # as dataclasses builds its own __init__
    init: Any = namespace["__init__"]
    init.__qualname__ = f"{name}.__init__"
    init.__doc__ = vars(cls)["__init__"].__doc__
    setattr(cls, "__init__", init)  # noqa: B010 (mypy refuses assigning a method on a type variable)
    return cls
