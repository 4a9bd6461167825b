"""The one typed loader: a plain mapping (a section of the composed config or of params.yaml) ->
a dataclass, for every section of the project (the simulator's in sim/config.py, the pipeline's
`detect`, `pose` and `pose.adapt`).

`build_dataclass(schema, data, key)` checks, in this order, before any work starts:
- `data` is a mapping (or None: every default);
- every key is a field of the schema (else `<key>.<name>: unknown key (known: ...)`), every field
  without a default is given;
- each value has the field's type: nested dataclass fields are built the same way under their own
  dotted key, lists/tuples are converted element by element, ints are accepted for floats; a
  value of the wrong type is `<dotted.key>: expected ...`, unless the schema's own
  `__post_init__` / `validate()` raises a ConfigError naming that key (then its wording is kept);
- the schema's `__post_init__` and `validate()`: a ValueError / TypeError becomes one ConfigError
  line with the dotted key in front (a message that starts with `<field>:` names that field).

Section-specific rules (a subsection another stage reads) stay with the caller, which hands the
loader a plain mapping; `path_list` reads a field that is one path or a list of paths. `read_params(path)` reads a
params file (params.yaml or a composed variant) as a mapping of sections for every stage. This
module imports nothing of the project but sim.errors, so every layer can use it.
"""
from __future__ import annotations

import dataclasses
import types
import typing
from typing import Any

import numpy as np

from sim.errors import UserError, one_line


class ConfigError(UserError):
    """A configuration problem, reported as one line naming the key."""


def _is_union(tp) -> bool:
    return typing.get_origin(tp) is typing.Union or isinstance(tp, types.UnionType)


def _coerce(value, tp, path: str):
    """`value` checked against the annotation `tp` (converted where the type says so)."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if tp is Any or tp is object:
        return value
    if _is_union(tp):
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _coerce(value, a, path)
            except ConfigError as e:
                errors.append(str(e))
        expected = f"{path}: expected "
        if len(errors) > 1 and all(e.startswith(expected) for e in errors):  # e.g. str | list
            wanted = " or ".join(e[len(expected):].split(", got ")[0] for e in errors)
            raise ConfigError(f"{expected}{wanted}, got {value!r}")
        raise ConfigError(errors[0] if errors else f"{path}: invalid value {value!r}")
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(f"{path}: must be one of {list(args)}, got {value!r}")
        return value
    if dataclasses.is_dataclass(tp):
        return build_dataclass(tp, value, path)
    if origin in (list, tuple) or tp in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{path}: expected a list, got {value!r}")
        elem = args[0] if args else Any
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(args) != len(value):
                raise ConfigError(f"{path}: expected {len(args)} values, got {len(value)}")
            return tuple(_coerce(v, a, f"{path}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
        out = [_coerce(v, elem, f"{path}[{i}]") for i, v in enumerate(value)]
        return tuple(out) if (origin is tuple or tp is tuple) else out
    if origin is dict or tp is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{path}: expected a mapping, got {value!r}")
        return dict(value)
    if tp is bool:
        if not isinstance(value, (bool, np.bool_)):
            raise ConfigError(f"{path}: expected true/false, got {value!r}")
        return bool(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise ConfigError(f"{path}: expected an integer, got {value!r}")
        return int(value)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
            raise ConfigError(f"{path}: expected a number, got {value!r}")
        value = float(value)
        if not np.isfinite(value):
            raise ConfigError(f"{path}: must be finite, got {value}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path}: expected a string, got {value!r}")
        return value
    return value


def _holds_dataclass(tp) -> bool:
    """A nested section (or an optional one): its own problems are reported under its own keys."""
    return dataclasses.is_dataclass(tp) or (_is_union(tp) and any(map(dataclasses.is_dataclass, typing.get_args(tp))))


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _keyed(err: Exception, path: str) -> ConfigError:
    """An exception of a schema's __post_init__ / validate() as one ConfigError line naming the key.
    A ConfigError is taken as it is (it names its key in full); any other message gets the
    section's dotted key in front: `<path>.<msg>` when it starts with a field (`grid: ...`), else
    `<path>: <msg>`, and a message that already starts with the section's own name is not named twice."""
    if isinstance(err, ConfigError):
        return err
    msg = one_line(err)
    first = msg.split()[0]
    leaf = path.rsplit(".", 1)[-1]
    if path and (first.startswith(leaf + ".") or first == leaf + ":"):
        parent = path.rsplit(".", 1)[0] if "." in path else ""
        return ConfigError(f"{parent}.{msg}" if parent else msg)
    if not path:
        return ConfigError(msg)
    return ConfigError(f"{path}.{msg}" if first.endswith(":") else f"{path}: {msg}")


def _construct(cls, kwargs: dict):
    obj = cls(**kwargs)
    validate = getattr(obj, "validate", None)
    if callable(validate):
        validate()
    return obj


def _own_message(cls, kwargs: dict, path: str, key: str) -> ConfigError | None:
    """The ConfigError the schema itself raises for field `key` holding the value as given, or
    None. A schema that raises ConfigError names its keys in full on purpose (detect.background
    checks its own types), so its wording is kept over the loader's generic one."""
    try:
        _construct(cls, kwargs)
    except ConfigError as e:
        if str(e).startswith(_join(path, key) + ":"):
            return e
    except Exception:  # noqa: BLE001 - only asked for its wording; the caller raises anyway
        pass
    return None


def build_dataclass(cls, data, path: str = ""):
    """Build dataclass `cls` from a mapping (None: all defaults), naming the dotted key of any problem
    (`path` is the section's key, e.g. "pose.adapt"; "" for the top level)."""
    if isinstance(data, cls):
        return data
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path or 'config'}: must be a mapping of {cls.__name__} keys, got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = [f for f in dataclasses.fields(cls) if f.init]
    known = {f.name for f in fields}
    for key in data:
        if key not in known:
            raise ConfigError(f"{_join(path, key)}: unknown key (known: {', '.join(sorted(known))})")
    for f in fields:
        if f.name not in data and f.default is dataclasses.MISSING \
                and f.default_factory is dataclasses.MISSING:
            raise ConfigError(f"{_join(path, f.name)}: missing (required)")
    kwargs = {}
    for key, value in data.items():
        tp = hints.get(key, Any)
        try:
            kwargs[key] = _coerce(value, tp, _join(path, key))
        except ConfigError as err:
            if _holds_dataclass(tp):
                raise
            own = _own_message(cls, {**data, **kwargs}, path, key)
            raise (own or err) from None
    try:
        return _construct(cls, kwargs)
    except (ValueError, TypeError) as e:
        raise _keyed(e, path) from None


def path_list(value, key: str) -> list:
    """A field that is one dataset path or a list of them (pose.train_data, pose.adapt.target_data)
    as a list of paths; ValueError naming `key` when it is empty or holds a non-path."""
    paths = list(value) if isinstance(value, (list, tuple)) else [value]
    if not paths or not all(isinstance(p, str) and p for p in paths):
        raise ValueError(f"{key}: must be a dataset path or a non-empty list of paths, got {value!r}")
    return paths


def to_plain(obj):
    """Dataclasses (nested) -> plain dicts/lists, for params.yaml and dataset metadata."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [to_plain(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_plain(v) for k, v in obj.items()}
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


class DuplicateKeyError(ValueError):
    """A YAML mapping that gives one key twice (unique_key_loader)."""


def unique_key_loader():
    """yaml.SafeLoader that refuses a key given twice in one mapping: PyYAML keeps the last one
    silently, so a setting edited in one place and left in another would be ignored without a word.
    Checked on the composed node tree, before any merge key (`<<:`) is expanded, so a merged key
    may still be overridden, as YAML intends."""
    global _UNIQUE_KEY_LOADER
    if _UNIQUE_KEY_LOADER is None:
        import yaml

        def check(root) -> None:
            stack, seen_nodes = [root], set()
            while stack:
                node = stack.pop()
                if id(node) in seen_nodes:     # an alias: checked where it was defined
                    continue
                seen_nodes.add(id(node))
                if isinstance(node, yaml.MappingNode):
                    keys: dict = {}
                    for key, value in node.value:
                        stack += [key, value]
                        if not isinstance(key, yaml.ScalarNode) or key.tag == "tag:yaml.org,2002:merge":
                            continue
                        if (key.tag, key.value) in keys:
                            raise DuplicateKeyError(f"key {key.value!r} given twice in one mapping (lines "
                                                    f"{keys[key.tag, key.value] + 1} and {key.start_mark.line + 1}); keep one")
                        keys[key.tag, key.value] = key.start_mark.line
                elif isinstance(node, yaml.SequenceNode):
                    stack += node.value

        class UniqueKeyLoader(yaml.SafeLoader):
            def get_single_node(self):
                node = super().get_single_node()
                if node is not None:
                    check(node)
                return node

        _UNIQUE_KEY_LOADER = UniqueKeyLoader
    return _UNIQUE_KEY_LOADER


_UNIQUE_KEY_LOADER = None


def read_params(params_path) -> dict:
    """A params file (params.yaml, or one composed by `python -m sim.params --out`) as a mapping of
    sections; ConfigError naming the file when it is missing, unreadable or not a mapping."""
    from pathlib import Path

    import yaml

    p = Path(params_path)
    if not p.is_file():
        raise ConfigError(f"{p}: params file not found")
    try:
        data = yaml.load(p.read_text(), Loader=unique_key_loader()) or {}
    except DuplicateKeyError as err:
        raise ConfigError(f"{p}: {err}") from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        raise ConfigError(f"{p}: cannot read parameters ({one_line(err)[:200]})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: must be a YAML mapping of sections, got {type(data).__name__}")
    return data


class _Absent:
    """A key one side of a comparison lacks (first_difference's value for it)."""

    def __repr__(self) -> str:
        return "(absent)"


ABSENT = _Absent()


def first_difference(old, new, prefix: str = ""):
    """The first setting where two recorded configs (nested plain mappings: meta.json's `config`,
    a checkpoint's training record) differ, as (dotted key, old value, new value), a side lacking
    the key giving ABSENT; None when they agree. Keys both sides have come first, in sorted order,
    then the keys of one side: a changed schedule is named as such rather than as the setting that
    only one schedule records. Every "trained / written with other settings" check uses it, so each
    names the setting rather than saying "another config"."""
    if isinstance(old, dict) and isinstance(new, dict):
        for key in sorted(set(old) | set(new), key=lambda k: (k not in old or k not in new, str(k))):
            if key not in old or key not in new:
                return f"{prefix}{key}", old.get(key, ABSENT), new.get(key, ABSENT)
            found = first_difference(old[key], new[key], f"{prefix}{key}.")
            if found:
                return found
        return None
    if old != new:
        return prefix.rstrip(".") or "config", old, new
    return None
