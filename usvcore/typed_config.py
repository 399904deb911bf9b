"""Typed TOML configurations: fields that carry their range, unit and doc, and errors that name the key.

A config module declares frozen dataclasses whose fields are made with :func:`number`, :func:`integer`,
:func:`choice`, :func:`flag` or :func:`custom` (the metadata holds ``kind``, ``range``, ``unit``, ``doc``), and keeps
only its cross-field rules in ``__post_init__``. This module checks the values (:func:`check_fields`,
:func:`check_value`), builds sections from TOML tables with unknown-key errors and "did you mean" hints
(:func:`build`, :func:`build_tree`) and applies dotted ``--set section.key=value`` overrides read as TOML reads a
value (:func:`parse_value`, :func:`set_dotted`, :func:`load_with_overrides`). Pure: it reads no file.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import MISSING, Field, field, fields
from typing import Any, TypeVar

T = TypeVar("T")
#: a custom field's check: ``check(key, value)`` returns the value as the field stores it or raises ConfigError
Check = Callable[[str, Any], Any]


class ConfigError(ValueError):
    """A configuration key, type or value is wrong; the message names the key and what is allowed."""


def number(default: float | None, lo: float, hi: float, unit: str, doc: str, *, optional: bool = False) -> Any:
    """A float field allowed in the closed range [lo, hi].

    Parameters
    ----------
    default
        The value when the key is not given (None only with ``optional``).
    lo
        The smallest allowed value.
    hi
        The largest allowed value.
    unit
        The unit shown in errors and docs ("" for none).
    doc
        One line on what the setting does.
    optional
        The setting may be unset (None); TOML has no null, so 0 in a file or override means unset.
    """
    meta = {"kind": "number", "range": (lo, hi), "unit": unit, "doc": doc, "optional": optional}
    return field(default=default, metadata=meta)


def integer(default: int | None, lo: int, hi: int, doc: str, *, unit: str = "", optional: bool = False) -> Any:
    """An integer field allowed in the closed range [lo, hi] (a float such as 1.5 or a boolean is refused).

    Parameters
    ----------
    default
        The value when the key is not given (None only with ``optional``).
    lo
        The smallest allowed value.
    hi
        The largest allowed value.
    doc
        One line on what the setting does.
    unit
        The unit shown in errors and docs.
    optional
        The setting may be unset (None); 0 in a file or override means unset.
    """
    meta = {"kind": "integer", "range": (lo, hi), "unit": unit, "doc": doc, "optional": optional}
    return field(default=default, metadata=meta)


def choice(default: str, choices: Sequence[str], doc: str) -> Any:
    """A string field that must be one of ``choices``.

    Parameters
    ----------
    default
        The value when the key is not given.
    choices
        The allowed values, in the order errors list them.
    doc
        One line on what the setting does.
    """
    return field(default=default, metadata={"kind": "choice", "choices": tuple(choices), "doc": doc})


def flag(default: bool | None, doc: str, *, optional: bool = False) -> Any:
    """A boolean field (``true`` or ``false``; 1 and 0 are refused).

    Parameters
    ----------
    default
        The value when the key is not given (None only with ``optional``).
    doc
        One line on what the setting does.
    optional
        The setting may be unset (None).
    """
    return field(default=default, metadata={"kind": "flag", "doc": doc, "optional": optional})


def custom(check: Check, doc: str, *, default: Any = MISSING, default_factory: Any = MISSING) -> Any:
    """A field checked by the config module's own ``check(key, value)``, which returns the value to store.

    Parameters
    ----------
    check
        Raises ConfigError naming ``key`` for a bad value; returns the value as stored (e.g. a list as a tuple).
    doc
        One line on what the setting does.
    default
        The value when the key is not given.
    default_factory
        Makes the value when the key is not given (for mutable defaults).
    """
    meta = {"kind": "custom", "check": check, "doc": doc}
    if default_factory is not MISSING:
        return field(default_factory=default_factory, metadata=meta)
    return field(default=default, metadata=meta)


def _range_text(meta: Mapping[str, Any]) -> str:
    lo, hi = meta["range"]
    return f"[{lo}, {hi}] {meta['unit']}".rstrip()


def check_value(key: str, value: Any, meta: Mapping[str, Any]) -> Any:
    """``value`` as a field with metadata ``meta`` stores it (an int becomes a float for a number), or ConfigError.

    Parameters
    ----------
    key
        The dotted key named in the error (``section.name``).
    value
        The value as TOML or the caller gave it.
    meta
        The field's metadata, as the helpers of this module make it; a field without ``kind`` is not checked.
    """
    kind = meta.get("kind")
    if kind is None or (value is None and meta.get("optional")):
        return value
    if kind == "choice":
        if value not in meta["choices"]:
            raise ConfigError(f"{key} = {value!r} is not one of {', '.join(map(repr, meta['choices']))}")
        return value
    if kind == "flag":
        if not isinstance(value, bool):
            raise ConfigError(f"{key} = {value!r} must be true or false")
        return value
    if kind == "custom":
        return meta["check"](key, value)
    lo, hi = meta["range"]
    if kind == "number" and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)  # errors show 99.0 for 99, as the field stores it
    if kind == "integer":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key} = {value!r} must be an integer in [{lo}, {hi}]")
    elif isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{key} = {value!r} must be a number in {_range_text(meta)}")
    if not (math.isfinite(value) and lo <= value <= hi):
        raise ConfigError(f"{key} = {value!r} is out of range: allowed {_range_text(meta)}")
    return value


def check_fields(obj: Any, section: str) -> None:
    """Check every field of the config dataclass ``obj`` against its metadata (for ``__post_init__``).

    Parameters
    ----------
    obj
        A dataclass instance whose fields were made with this module's helpers.
    section
        Its section name, prefixed to keys in errors ("" for the top level).
    """
    for f in fields(obj):
        check_value(f"{section}.{f.name}" if section else f.name, getattr(obj, f.name), f.metadata)


def unknown_key(section: str, name: str, allowed: Sequence[str]) -> ConfigError:
    """The error for key ``name`` of ``section`` that is none of ``allowed``, with a "did you mean" hint.

    Parameters
    ----------
    section
        The section's name ("" for the top level).
    name
        The key as written.
    allowed
        The keys the section takes.
    """
    where = f"{section}.{name}" if section else name
    close = difflib.get_close_matches(name, allowed, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return ConfigError(f"unknown key {where!r}{hint}; allowed keys{' in ' + section if section else ''}: "
                       f"{', '.join(sorted(allowed))}")  # fmt: skip


def build(cls: type[T], values: Mapping[str, Any], section: str, aliases: Mapping[str, str] | None = None) -> T:
    """An instance of the config dataclass ``cls`` from a TOML table; ConfigError names an unknown key or bad value.

    Parameters
    ----------
    cls
        The dataclass of the section.
    values
        The table: key to value (missing keys take their defaults; a field without one must be given).
    section
        The section name for errors ("" for the top level).
    aliases
        TOML names that differ from field names (``{"np": "np_"}``).
    """
    aliases = aliases or {}
    known: dict[str, Field[Any]] = {f.name: f for f in fields(cls)}  # type: ignore[arg-type]  # T is any dataclass
    shown = sorted({next((a for a, n in aliases.items() if n == name), name) for name in known})
    for name in values:
        if aliases.get(name, name) not in known:
            raise unknown_key(section, name, shown)
    shown_of = {aliases.get(a, a): a for a in shown}
    for name, f in known.items():
        if f.default is MISSING and f.default_factory is MISSING and shown_of[name] not in values:
            raise ConfigError(f"{section + '.' if section else ''}{shown_of[name]} is missing")
    kwargs: dict[str, Any] = {}
    for name, value in values.items():
        field_name = aliases.get(name, name)
        meta = known[field_name].metadata
        if meta.get("optional") and value == 0 and not isinstance(value, bool):
            value = None  # TOML has no null: 0 means "unset" for an optional setting
        kwargs[field_name] = check_value(f"{section}.{name}" if section else name, value, meta)
    try:
        return cls(**kwargs)
    except TypeError as exc:  # a section given as a value, or the like
        raise ConfigError(f"{section or 'config'}: {exc}") from None


def build_tree(cls: type[T], tree: Mapping[str, Any], sections: Mapping[str, type],
               aliases: Mapping[str, Mapping[str, str]] | None = None) -> T:  # fmt: skip
    """The top-level config ``cls`` from a nested TOML tree whose tables ``sections`` names are built with
    :func:`build`.

    Parameters
    ----------
    cls
        The top-level dataclass.
    tree
        The parsed TOML document.
    sections
        Section name to its dataclass.
    aliases
        Per section, TOML names that differ from field names.
    """
    aliases = aliases or {}
    top: dict[str, Any] = {}
    for key, value in tree.items():
        if key in sections:
            if not isinstance(value, Mapping):
                raise ConfigError(f"{key} must be a table of settings ([{key}]), got {value!r}")
            top[key] = build(sections[key], value, key, aliases.get(key))
        else:
            top[key] = value
    return build(cls, top, "", aliases.get(""))


def parse_value(text: str) -> Any:
    """A command-line value as TOML reads it (numbers, booleans, quoted strings, arrays); a bare word stays text.

    Parameters
    ----------
    text
        What followed ``=`` in ``--set key=value``.
    """
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def set_dotted(tree: dict[str, Any], key: str, value: Any, *, top_level: bool = True, nested: bool = False,
               example: str = "") -> None:  # fmt: skip
    """Set ``section.name`` (or ``name``) in the nested dict ``tree`` to ``value``.

    Parameters
    ----------
    tree
        The parsed TOML document, changed in place.
    key
        The dotted key.
    value
        The value to set.
    top_level
        A key without a section is allowed.
    nested
        Keys deeper than ``section.name`` are allowed (tables within sections).
    example
        An override shown in the error, e.g. ``shore.port=8080``.
    """
    parts = key.split(".")
    if not all(parts) or len(parts) < (1 if top_level else 2) or (len(parts) > 2 and not nested):
        shape = "'section.name' or 'name'" if top_level else "'section.name'"
        raise ConfigError(f"override key {key!r} must be {shape}{f' (e.g. {example})' if example else ''}")
    node = tree
    for part in parts[:-1]:
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise ConfigError(f"{part} is a value, not a section, in override {key!r}")
        node = child
    node[parts[-1]] = value


def load_with_overrides(tree: dict[str, Any], source: str, overrides: Sequence[str], make: Callable[[Any], T], *,
                        top_level: bool = True, nested: bool = False, example: str = "") -> T:  # fmt: skip
    """``make(tree)``, then each ``key=value`` override applied and built in turn, so an error names its cause.

    Parameters
    ----------
    tree
        The parsed TOML document (changed in place by the overrides).
    source
        The file's name, prefixed to errors from the file itself.
    overrides
        ``section.key=value`` items, values read by :func:`parse_value`.
    make
        Builds the config from a tree (the module's ``config_from_dict``).
    top_level
        Keys without a section are allowed (see :func:`set_dotted`).
    nested
        Keys deeper than ``section.name`` are allowed.
    example
        An override shown in errors about the shape of one.
    """
    try:
        config = make(tree)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    shape = "'section.key=value' or 'key=value'" if top_level else "'section.key=value'"
    for item in overrides:
        key, sep, text = item.partition("=")
        if not sep:
            raise ConfigError(f"override {item!r} must look like {shape}{f' (e.g. {example})' if example else ''}")
        try:
            set_dotted(tree, key.strip(), parse_value(text.strip()), top_level=top_level, nested=nested,
                       example=example)  # fmt: skip
            config = make(tree)
        except ConfigError as exc:
            raise ConfigError(f"override {item!r}: {exc}") from None
    return config
