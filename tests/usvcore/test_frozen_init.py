"""usvcore.frozen_init.dict_init: the same construction as the dataclass's own __init__, frozen afterwards, and
refused where it would not be."""

import dataclasses
from dataclasses import dataclass, field

import pytest

from autopilot.estimator import NavEstimate
from autopilot.mpc import MpcResult
from usvcore.frozen_init import dict_init


@dataclass(frozen=True)
class Plain:
    a: float
    b: str = "b"
    c: tuple[int, ...] = field(default=(), compare=False)


@dict_init
@dataclass(frozen=True)
class Fast:  # Plain with dict_init
    a: float
    b: str = "b"
    c: tuple[int, ...] = field(default=(), compare=False)


@pytest.mark.parametrize(("args", "kwargs"), [((1.0,), {}), ((1.0, "x"), {}), ((), {"a": 2.0, "c": (3,)}),
                                              ((1.0,), {"c": (1, 2), "b": "y"})])  # fmt: skip
def test_the_same_fields_defaults_equality_and_hash_as_the_generated_init(args, kwargs):
    plain, fast = Plain(*args, **kwargs), Fast(*args, **kwargs)
    assert dataclasses.astuple(plain) == dataclasses.astuple(fast)
    assert fast == Fast(*args, **kwargs) and hash(fast) == hash(Fast(*args, **kwargs))
    assert repr(fast) == repr(plain).replace("Plain", "Fast")
    assert dataclasses.replace(fast, a=5.0).a == 5.0 and fast.a == (kwargs.get("a") or args[0])


def test_frozen_afterwards_and_the_signature_checked():
    fast = Fast(1.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        fast.a = 2.0
    with pytest.raises(TypeError, match="missing 1 required positional argument: 'a'"):
        Fast()
    with pytest.raises(TypeError, match="unexpected keyword argument 'd'"):
        Fast(1.0, d=2)


def test_the_step_results_use_it():
    assert NavEstimate.__init__.__qualname__ == "NavEstimate.__init__"
    assert MpcResult.__init__.__code__.co_names == ("__dict__", "update")  # one dict update, not a setattr a field


def _class(name: str, namespace: dict | None = None, **params) -> type:
    """A dataclass ``name`` with one field ``a`` (and ``namespace``), made with ``dataclass(**params)``."""
    return dataclass(**params)(type(name, (), {"__annotations__": {"a": int}, **(namespace or {})}))


@pytest.mark.parametrize(
    ("cls", "message"),
    [
        (_class("Mutable"), "Mutable must be a frozen dataclass"),
        (_class("Slotted", frozen=True, slots=True), "Slotted must have an instance dict"),
        (_class("Post", {"__post_init__": lambda self: None}, frozen=True), "Post must have .* no __post_init__"),
        (_class("Factory", {"a": field(default_factory=int)}, frozen=True), r"Factory\.a must be a plain positional"),
        (_class("Keyword", frozen=True, kw_only=True), r"Keyword\.a must be a plain positional field"),
    ],
)
def test_refused_where_it_would_change_the_class(cls, message):
    with pytest.raises(TypeError, match=message):
        dict_init(cls)
