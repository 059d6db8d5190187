"""Configs as plain dicts and YAML files: :func:`config_to_dict` (what checkpoints carry),
:func:`config_from_dict` (after :func:`sgdn.config.legacy.upgrade_config_dict`),
:func:`load_config` with ``section.field=value`` overrides, :func:`dump_config`."""

from __future__ import annotations

import dataclasses
import reprlib
import typing
from pathlib import Path
from typing import Any

import yaml

from sgdn.config.legacy import upgrade_config_dict
from sgdn.config.sections import ExperimentConfig
from sgdn.io import read_text_file


def config_to_dict(cfg: Any) -> dict:
    """A dataclass config as plain dicts/lists/scalars (YAML, JSON and ``weights_only`` safe)."""

    def plain(value: Any) -> Any:
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
        if isinstance(value, (tuple, list)):
            return [plain(v) for v in value]
        if isinstance(value, dict):
            return {str(k): plain(v) for k, v in value.items()}
        if isinstance(value, Path):
            return str(value)
        return value

    return plain(cfg)


def _short(value: Any) -> str:
    """``repr(value)`` cut to a readable length for an error message (a value can be huge)."""
    shown = reprlib.Repr()
    shown.maxstring = shown.maxother = 80
    return shown.repr(value)


def _coerce(value: Any, hint: Any, where: str) -> Any:
    """Convert a plain value to the field's type (lists to tuples, nested dicts to dataclasses)."""
    if dataclasses.is_dataclass(hint):
        if not isinstance(value, dict):
            raise ValueError(
                f"{where} must be a mapping of {hint.__name__} fields, got {_short(value)}"
            )
        return _from_dict(hint, value, where)
    origin = typing.get_origin(hint)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ValueError(f"{where} must be a list, got {_short(value)}")
        args = typing.get_args(hint)
        item = args[0] if args else Any
        return tuple(_coerce(v, item, f"{where}[{i}]") for i, v in enumerate(value))
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if value is None:
            return None
        return _coerce(value, args[0], where) if len(args) == 1 else value
    if hint is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if hint is float and isinstance(value, str):
        # YAML 1.1 reads 1e-4 (no dot) as a string: accept it as the number it means
        try:
            return float(value)
        except ValueError:
            pass
    if hint is str and isinstance(value, bool):
        raise ValueError(
            f"{where} must be str, got {_short(value)} (YAML reads off/on/no/yes as booleans: "
            f'quote the value, e.g. "off")'
        )
    if hint in (int, float, str, bool) and not isinstance(value, hint):
        raise ValueError(f"{where} must be {hint.__name__}, got {_short(value)}")
    return value


def _from_dict(cls: type, data: dict, where: str) -> Any:
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise ValueError(f"unknown key(s) {unknown} in {where or 'config'}; valid keys: {names}")
    kwargs = {
        key: _coerce(value, hints[key], f"{where}.{key}" if where else key)
        for key, value in data.items()
    }
    return cls(**kwargs)


def config_from_dict(data: dict, strict: bool = False) -> ExperimentConfig:
    """Rebuild an :class:`ExperimentConfig` from :func:`config_to_dict` output (or YAML), after
    :func:`upgrade_config_dict` (``strict`` as there)."""
    return _from_dict(ExperimentConfig, upgrade_config_dict(dict(data or {}), strict), "")


def apply_overrides(data: dict, overrides: typing.Iterable[str]) -> dict:
    """Apply ``section.field=value`` strings (value parsed as YAML) to a plain config dict."""
    for override in overrides:
        key, sep, text = override.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"override {override!r} must look like section.field=value")
        parts = key.strip().split(".")
        node = data
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ValueError(f"override {override!r}: {part!r} is not a section")
        node[parts[-1]] = _parse_override_value(text)
    return data


def _parse_override_value(text: str) -> Any:
    """An override's value as YAML, except that YAML 1.1's word booleans stay strings.

    ``train.amp=off`` means the string ``"off"``; only ``true`` / ``false`` are booleans.
    """
    if not text.strip():
        return None
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:  # not YAML (e.g. a lone comma): the text itself, the field decides
        return text.strip()
    if isinstance(value, bool) and text.strip().lower() not in ("true", "false"):
        return text.strip()
    return value


class _UniqueKeyLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a mapping naming one key twice (YAML keeps the last one
    without a word, so an edited config could silently lose a setting)."""

    def construct_mapping(self, node, deep=False):
        seen: dict = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if not isinstance(key, typing.Hashable):
                raise yaml.constructor.ConstructorError(
                    None, None, f"a key must be a name, got {_short(key)}", key_node.start_mark
                )
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None,
                    f"key {key!r} appears twice (lines {seen[key] + 1} and "
                    f"{key_node.start_mark.line + 1})",
                    key_node.start_mark,
                )  # fmt: skip
            seen[key] = key_node.start_mark.line
        return super().construct_mapping(node, deep=deep)


def packaged_config(name: str) -> Path:
    """The experiment file ``NAME.yaml`` that ships inside the package (``configs/`` of the
    source tree links there), found wherever sgdn runs from."""
    path = Path(__file__).resolve().parent.parent / "configs" / f"{name}.yaml"
    if not path.is_file():
        raise FileNotFoundError(f"no packaged config {name}.yaml in {path.parent}")
    return path


MAX_CONFIG_BYTES = 1_000_000
"""The largest config file read (the shipped ones are under 4 kB)."""
MAX_CONFIG_NODES = 100_000
"""The most values a config may hold once its YAML aliases are expanded (an alias bomb of a
few lines expands to billions)."""


def read_config_file(path: str | Path) -> dict:
    """The mapping of an experiment YAML file; ``ValueError`` naming the file when it is empty,
    over :data:`MAX_CONFIG_BYTES`, not YAML, not a mapping, or expands past
    :data:`MAX_CONFIG_NODES` values."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"config file {path} does not exist")
    size = path.stat().st_size
    if size > MAX_CONFIG_BYTES:
        raise ValueError(f"{path}: {size:,} bytes, over the limit of {MAX_CONFIG_BYTES:,} bytes")
    try:
        data = _parse_yaml(read_text_file(path, "YAML config"), path)
    except yaml.YAMLError as error:
        raise ValueError(f"{path}: not valid YAML: {error}") from None
    except RecursionError:
        raise ValueError(f"{path}: nested too deep to be a config") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping with model/loss/train/data/detect sections")
    return data


def _parse_yaml(text: str, path: Path) -> Any:
    """The document of ``text``, refused when empty or when its aliases expand too far."""
    loader = _UniqueKeyLoader(text)
    try:
        node = loader.get_single_node()
        if node is None or (isinstance(node, yaml.ScalarNode) and node.value == ""):
            raise ValueError(
                f"{path} is empty; give model/loss/train/data/detect sections, or leave out "
                "--config for the defaults"
            )
        _check_expanded_size(node, path)
        try:
            return loader.construct_document(node)
        except (ValueError, TypeError, OverflowError) as error:  # e.g. a date 2001-13-45
            raise ValueError(f"{path}: a value YAML cannot read ({error})") from None
    finally:
        loader.dispose()


def _check_expanded_size(root: yaml.Node, path: Path) -> None:
    """Refuse a document whose aliases expand past :data:`MAX_CONFIG_NODES` values (counted on
    the node graph, each shared node once per use, without expanding it)."""
    sizes: dict[int, int] = {}

    def size(node: yaml.Node, depth: int) -> int:
        if id(node) in sizes:
            return sizes[id(node)]
        if depth > 100:
            raise ValueError(f"{path}: nested deeper than 100 levels")
        sizes[id(node)] = 1  # a node that contains itself counts once
        children = node.value if isinstance(node, yaml.SequenceNode) else []
        if isinstance(node, yaml.MappingNode):
            children = [child for pair in node.value for child in pair]
        total = 1 + sum(size(child, depth + 1) for child in children)
        sizes[id(node)] = min(total, MAX_CONFIG_NODES + 1)
        return sizes[id(node)]

    if size(root, 0) > MAX_CONFIG_NODES:
        raise ValueError(
            f"{path}: its aliases (*name) expand to over {MAX_CONFIG_NODES:,} values, the "
            "limit; write the values out or use fewer aliases"
        )


def load_config(path: str | Path | None, overrides: typing.Sequence[str] = ()) -> ExperimentConfig:
    """Read an experiment YAML file (``None``: the defaults) and apply ``overrides``."""
    data: dict = read_config_file(path) if path is not None else {}
    data = apply_overrides(data, overrides)
    try:
        return config_from_dict(data, strict=True)
    except (TypeError, ValueError) as error:
        where = f"{path}: " if path is not None else ""
        raise ValueError(f"{where}{error}") from error


def dump_config(cfg: ExperimentConfig) -> str:
    """The resolved configuration as YAML text (what a run directory stores)."""
    return yaml.safe_dump(config_to_dict(cfg), sort_keys=False)
