"""usvcore.typed_config: the one typed-TOML-config machinery the sim, companion and stack configs share."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import pytest

from usvcore.typed_config import (
    ConfigError,
    build,
    build_tree,
    check_fields,
    choice,
    custom,
    flag,
    integer,
    load_with_overrides,
    number,
    parse_value,
    set_dotted,
)


def _even(key: str, value: Any) -> int:
    if not isinstance(value, int) or value % 2:
        raise ConfigError(f"{key} = {value!r} must be even")
    return value


@dataclass(frozen=True)
class Boat:
    speed_m_s: float = number(1.5, 0.1, 20.0, "m/s", "cruise speed")
    channel: int = integer(1, 1, 8, "RC channel")
    model: str = choice("3dof", ("3dof", "nomoto"), "plant model")
    observer: bool = flag(True, "use the observer")
    horizon: int | None = integer(None, 1, 500, "prediction horizon", optional=True)
    gain: float | None = number(None, 0.0, 10.0, "", "gain", optional=True)
    teeth: int = custom(_even, "an even number", default=2)
    np_: int = integer(10, 1, 50, "horizon (TOML: np)")

    def __post_init__(self) -> None:
        check_fields(self, "boat")


@dataclass(frozen=True)
class Top:
    boat: Boat = field(default_factory=Boat)
    seed: int = integer(1, 0, 100, "random seed")

    def __post_init__(self) -> None:
        check_fields(self, "")


SECTIONS = {"boat": Boat}
ALIASES = {"boat": {"np": "np_"}}


def make(tree: Any) -> Top:
    return build_tree(Top, tree, SECTIONS, ALIASES)


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"speed_m_s": 30}, "boat.speed_m_s = 30.0 is out of range: allowed [0.1, 20.0] m/s"),
        ({"speed_m_s": float("nan")}, "boat.speed_m_s = nan is out of range"),
        ({"speed_m_s": "fast"}, "boat.speed_m_s = 'fast' must be a number in [0.1, 20.0] m/s"),
        ({"speed_m_s": True}, "boat.speed_m_s = True must be a number"),
        ({"channel": 1.5}, "boat.channel = 1.5 must be an integer in [1, 8]"),
        ({"channel": 9}, "boat.channel = 9 is out of range: allowed [1, 8]"),
        ({"model": "sub"}, "boat.model = 'sub' is not one of '3dof', 'nomoto'"),
        ({"observer": 1}, "boat.observer = 1 must be true or false"),
        ({"gain": 11}, "boat.gain = 11.0 is out of range: allowed [0.0, 10.0]"),
        ({"teeth": 3}, "boat.teeth = 3 must be even"),
        ({"speed": 1}, "unknown key 'boat.speed' (did you mean 'speed_m_s'?); allowed keys in boat: channel, gain"),
        ({"npp": 3}, "unknown key 'boat.npp' (did you mean 'np'?)"),
    ],
)
def test_bad_values_name_the_key_and_what_is_allowed(values, message):
    with pytest.raises(ConfigError) as caught:
        build(Boat, values, "boat", ALIASES["boat"])
    assert message in str(caught.value)


def test_build_converts_and_maps_aliases():
    boat = build(Boat, {"speed_m_s": 2, "np": 7, "gain": 0, "horizon": 0, "teeth": 4}, "boat", ALIASES["boat"])
    assert boat.speed_m_s == 2.0 and isinstance(boat.speed_m_s, float)
    assert boat.np_ == 7 and boat.teeth == 4
    assert boat.gain is None and boat.horizon is None  # 0 means unset for an optional setting (TOML has no null)
    assert build(Boat, {"gain": 2.5}, "boat").gain == 2.5


def test_direct_construction_is_checked_too():
    with pytest.raises(ConfigError, match=r"^boat.channel = 0 is out of range"):
        Boat(channel=0)
    assert Boat(gain=0.0).gain == 0.0  # a direct 0.0 is a value, not "unset"


def test_tree_sections_and_top_level():
    config = make({"seed": 3, "boat": {"model": "nomoto"}})
    assert (config.seed, config.boat.model, config.boat.channel) == (3, "nomoto", 1)
    with pytest.raises(ConfigError, match=r"boat must be a table of settings \(\[boat\]\), got 3"):
        make({"boat": 3})
    with pytest.raises(ConfigError, match="unknown key 'sed' \\(did you mean 'seed'\\?\\); allowed keys: boat, seed"):
        make({"sed": 1})


@dataclass(frozen=True)
class Run:
    seeds: int = custom(_even, "seeds, given every time")
    label: str = custom(lambda key, value: str(value), "a label", default="run")


def test_a_key_without_a_default_must_be_given():
    assert build(Run, {"seeds": 4}, "run") == Run(4, "run")
    with pytest.raises(ConfigError, match=r"^run.seeds is missing$"):
        build(Run, {"label": "x"}, "run")
    with pytest.raises(ConfigError, match=r"^seeds is missing$"):
        build(Run, {}, "")


@pytest.mark.parametrize(
    ("text", "value"),
    [("3", 3), ("2.5", 2.5), ("true", True), ('"a b"', "a b"), ("[1, 2]", [1, 2]), ("word", "word"), ("nan", None)],
)
def test_parse_value_reads_as_toml(text, value):
    parsed = parse_value(text)
    if value is None:
        assert parsed != parsed  # nan
    else:
        assert parsed == value and type(parsed) is type(value)


def test_set_dotted_shapes():
    tree: dict[str, Any] = {"seed": 1}
    set_dotted(tree, "boat.channel", 2)
    set_dotted(tree, "seed", 5)
    assert tree == {"seed": 5, "boat": {"channel": 2}}
    with pytest.raises(ConfigError, match="override key 'a.b.c' must be 'section.name' or 'name'"):
        set_dotted(tree, "a.b.c", 1)
    with pytest.raises(ConfigError, match="seed is a value, not a section"):
        set_dotted(tree, "seed.x", 1)
    with pytest.raises(ConfigError, match=r"must be 'section.name' \(e.g. boat.channel=2\)"):
        set_dotted(tree, "seed", 1, top_level=False, example="boat.channel=2")
    set_dotted(tree, "sim.params.FS_ACTION", 2, top_level=False, nested=True)
    assert tree["sim"] == {"params": {"FS_ACTION": 2}}


def test_overrides_apply_in_turn_and_errors_name_them():
    config = load_with_overrides({"boat": {"channel": 2}}, "f.toml", ["boat.model=nomoto", "seed=4"], make)
    assert (config.boat.channel, config.boat.model, config.seed) == (2, "nomoto", 4)
    with pytest.raises(ConfigError, match=r"^f.toml: boat.channel = 9 is out of range"):
        load_with_overrides({"boat": {"channel": 9}}, "f.toml", [], make)
    with pytest.raises(ConfigError, match=r"^override 'boat.channel=x': boat.channel = 'x' must be an integer"):
        load_with_overrides({}, "f.toml", ["boat.channel=x"], make)
    with pytest.raises(ConfigError, match=r"override 'seed' must look like 'section.key=value' or 'key=value'"):
        load_with_overrides({}, "f.toml", ["seed"], make)
    with pytest.raises(ConfigError, match=r"override 'seed' must look like 'section.key=value' \(e.g. boat.seed=1\)"):
        load_with_overrides({}, "f.toml", ["seed"], make, top_level=False, example="boat.seed=1")
