"""The generic builder: a mapping (parsed YAML) + a dataclass type -> a checked dataclass instance.

Every config section, ours (``cluster.config.sections``) and the algorithms' (``algos.config``), is built
through :func:`build_dataclass`, so a field added to a dataclass is configurable without touching
this module. It understands ``int``, ``float``, ``bool``, ``str``, ``Literal[...]``, ``tuple[X, ...]``,
``tuple[X, Y]``, ``list[X]``, ``dict[str, X]``, nested dataclasses and ``Optional`` / unions of those.

Errors are :class:`~cluster.errors.ConfigError` whose message starts with the dotted field,
``algo.policy_net.hidden_sizes[0]: 0 is outside [1, 4096]``: the builder adds the path in front of
what a dataclass's ``__post_init__`` raised (``hidden_sizes[0]: ...``, see ``algos.checks``).
A dataclass may declare ``RENAMED_KEYS: ClassVar[dict[str, str]]`` (old key -> new dotted key) so that
a config written for an older layout fails with the key to use instead.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import types
import typing
from collections.abc import Callable, Iterable, Mapping
from typing import Any, Literal

from cluster.errors import ConfigError

__all__ = ["build_dataclass", "coerce", "field_default", "to_plain"]

_NONE_TYPE = type(None)


def _type_name(tp: Any) -> str:
    return tp.__name__ if isinstance(tp, type) else str(tp).replace("typing.", "")


def _maybe_number(value: Any) -> float | None:
    """Strings like ``"1e6"`` (which YAML 1.1 leaves as strings) count as numbers."""
    if isinstance(value, str):
        try:
            return float(value.replace("_", ""))
        except ValueError:
            return None
    return None


# -- one converter per kind of annotation ---------------------------------------------------------


def _union(value: Any, tp: Any, where: str) -> Any:
    args = typing.get_args(tp)
    if value is None:
        if _NONE_TYPE in args:
            return None
        raise ConfigError(f"{where}: null is not allowed (expected {_type_name(tp)})")
    errors = []
    for arg in args:
        if arg is _NONE_TYPE:
            continue
        try:
            return coerce(value, arg, where)
        except ConfigError as err:
            errors.append(str(err))
    if len(errors) == 1:
        raise ConfigError(errors[0])
    raise ConfigError(f"{where}: {value!r} does not match {_type_name(tp)}")


def _literal(value: Any, tp: Any, where: str) -> Any:
    args = typing.get_args(tp)
    if value in args and not (isinstance(value, bool) and not any(isinstance(a, bool) for a in args)):
        return value
    raise ConfigError(f"{where}: {value!r} is not one of {', '.join(map(repr, args))}")


def _bool(value: Any, tp: Any, where: str) -> bool:
    if isinstance(value, bool):
        return value
    raise ConfigError(f"{where}: {value!r} is not a bool (use true or false)")


def _int(value: Any, tp: Any, where: str) -> int:
    if not isinstance(value, bool):
        if isinstance(value, int):
            return value
        number = value if isinstance(value, float) else _maybe_number(value)  # YAML 1.0e6, "1e6"
        if number is not None and math.isfinite(number) and float(number).is_integer():
            return int(number)
    raise ConfigError(f"{where}: {value!r} is not an int")


def _float(value: Any, tp: Any, where: str) -> float:
    if not isinstance(value, bool):
        if isinstance(value, int | float):
            return float(value)
        number = _maybe_number(value)
        if number is not None:
            return float(number)
    raise ConfigError(f"{where}: {value!r} is not a float")


def _str(value: Any, tp: Any, where: str) -> str:
    if isinstance(value, str):
        return value
    raise ConfigError(f"{where}: {value!r} is not a string")


def _sequence(value: Any, tp: Any, where: str) -> tuple | list:
    origin, args = typing.get_origin(tp) or tp, typing.get_args(tp)
    if not isinstance(value, list | tuple):
        raise ConfigError(f"{where}: {value!r} is not a list (expected {_type_name(tp)})")
    if origin is tuple and args and not (len(args) == 2 and args[1] is Ellipsis):
        if len(value) != len(args):
            raise ConfigError(f"{where}: {value!r} must have exactly {len(args)} items")
        items = [coerce(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(value, args, strict=True))]
    else:
        item_tp = args[0] if args else Any
        items = [coerce(v, item_tp, f"{where}[{i}]") for i, v in enumerate(value)]
    return tuple(items) if origin is tuple else items


def _mapping(value: Any, tp: Any, where: str) -> dict:
    if not isinstance(value, Mapping):
        raise ConfigError(f"{where}: {value!r} is not a mapping")
    key_tp, val_tp = typing.get_args(tp) or (Any, Any)
    return {coerce(k, key_tp, f"{where} key"): coerce(v, val_tp, f"{where}.{k}") for k, v in value.items()}


_BY_TYPE: dict[Any, Callable[[Any, Any, str], Any]] = {
    bool: _bool, int: _int, float: _float, str: _str,
    tuple: _sequence, list: _sequence, dict: _mapping, Mapping: _mapping,
    Literal: _literal, typing.Union: _union, types.UnionType: _union,
}


def coerce(value: Any, tp: Any, where: str) -> Any:
    """Check ``value`` against the annotation ``tp`` and convert it (list -> tuple, int -> float, ...)."""
    if tp is Any or tp is object:
        return value
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return build_dataclass(tp, value, where)
    convert = _BY_TYPE.get(typing.get_origin(tp) or tp)
    if convert is not None:
        return convert(value, tp, where)
    if isinstance(tp, type):
        if isinstance(value, tp):
            return value
        raise ConfigError(f"{where}: {value!r} is not a {tp.__name__}")
    raise ConfigError(f"{where}: unsupported field type {_type_name(tp)} in the config dataclass")


# -- dataclasses -----------------------------------------------------------------------------------


def _with_path(where: str, message: str, field_names: Iterable[str]) -> str:
    """``"max_kl: 0 is outside (0, 1]"`` raised inside section ``algo`` -> ``"algo.max_kl: ..."``."""
    if not where:
        return message
    for name in sorted(field_names, key=len, reverse=True):
        if message.startswith(name) and message[len(name):len(name) + 1] in (":", "[", "."):
            return f"{where}.{message}"
    return f"{where}: {message}"


def _unknown_key(cls: type, key: Any, dotted: str, where: str, allowed: list[str]) -> ConfigError:
    renamed = getattr(cls, "RENAMED_KEYS", {}).get(key)
    if renamed is not None:
        return ConfigError(f"{dotted}: this key is now {where + '.' if where else ''}{renamed}")
    close = difflib.get_close_matches(str(key), allowed, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return ConfigError(f"{dotted}: unknown key{hint}; allowed keys: {', '.join(allowed)}")


def field_default(f: dataclasses.Field) -> Any:
    """A field's default value (calling its default_factory), or ``MISSING`` when it has none."""
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return dataclasses.MISSING


def build_dataclass(cls: type, data: Any, where: str = "", exclude: Iterable[str] = (),
                    base: Any = None) -> Any:
    """Build dataclass ``cls`` from a mapping, checking keys and types field by field.

    A nested dataclass field given as a mapping overlays that field's *own default*: a DDPG config with
    ``actor_net: {hidden_sizes: [64, 64]}`` keeps the actor's relu activation and default init, not
    ``NetConfig``'s class defaults.

    Args:
        cls: a dataclass type whose field annotations are simple (see module docstring).
        data: a mapping (``None`` means all defaults).
        where: dotted prefix for error messages (``"algo"``).
        exclude: keys of ``data`` that belong to the caller, not to ``cls`` (e.g. ``name`` in ``algo``).
        base: an instance of ``cls`` whose values stand in for the keys ``data`` leaves out (None: the
            class defaults).

    Raises:
        ConfigError: unknown or renamed key, wrong type, missing required field, or a ValueError raised
            by ``cls.__post_init__`` (re-raised with the dotted path in front).
    """
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where or 'config'}: expected a mapping of fields, got {data!r}")
    hints = typing.get_type_hints(cls)
    init_fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key in exclude:
            continue
        dotted = f"{where}.{key}" if where else str(key)
        if key not in init_fields:
            raise _unknown_key(cls, key, dotted, where, sorted(init_fields))
        sub_default = field_default(init_fields[key]) if base is None else getattr(base, key)
        tp = hints[key]
        if isinstance(value, Mapping) and isinstance(tp, type) and dataclasses.is_dataclass(tp) \
                and isinstance(sub_default, tp):
            kwargs[key] = build_dataclass(tp, value, dotted, base=sub_default)
        else:
            kwargs[key] = coerce(value, tp, dotted)
    for name, f in init_fields.items():
        if name in kwargs:
            continue
        if base is not None:
            kwargs[name] = getattr(base, name)
        elif field_default(f) is dataclasses.MISSING:
            raise ConfigError(f"{where + '.' if where else ''}{name}: required field is missing")
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (ValueError, TypeError) as err:
        raise ConfigError(_with_path(where, str(err), init_fields)) from None


def to_plain(value: Any) -> Any:
    """Dataclasses, tuples and mappings -> plain dicts and lists (what YAML and checkpoints hold)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: to_plain(getattr(value, f.name)) for f in dataclasses.fields(value) if f.init}
    if isinstance(value, Mapping):
        return {k: to_plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_plain(v) for v in value]
    return value
