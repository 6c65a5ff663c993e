"""One config convention for every command: YAML files from ``conf/`` given with
``--config FILE`` (repeatable, later files win), dotted ``--key=value`` overrides, parsed by
jsonargparse in omegaconf mode, the same parser LightningCLI uses. Unknown keys, values of
the wrong type and missing files are errors that name the key or the file."""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import inspect
import types
import typing
from dataclasses import asdict, dataclass, is_dataclass
from pathlib import Path
from typing import Any, Callable

from jsonargparse import ActionConfigFile, ArgumentParser, Namespace

from nrns.errors import ConfigError


def plain(value):
    """A setting as a config file holds it: typed configs as ``class_path`` and
    ``init_args``, dataclasses as dicts, paths as strings."""
    if isinstance(value, Configurable):
        return value.settings()
    if is_dataclass(value):
        return {k: plain(v) for k, v in asdict(value).items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    return str(value) if isinstance(value, Path) else value


class Configurable:
    """A typed config chosen with jsonargparse's ``class_path``: its ``__init__`` arguments,
    kept as attributes of the same names, are its settings."""

    def init_args(self) -> dict:
        """The ``__init__`` arguments, by name, as this config holds them."""
        kinds = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
        parameters = inspect.signature(type(self).__init__).parameters.items()
        return {n: getattr(self, n) for n, p in parameters if n != "self" and p.kind in kinds}

    def settings(self) -> dict:
        """The config as a config file writes it (``class_path`` and ``init_args``)."""
        return {
            "class_path": f"{type(self).__module__}.{type(self).__name__}",
            "init_args": {n: plain(v) for n, v in self.init_args().items()},
        }

    def __repr__(self) -> str:
        return f"{type(self).__name__}({', '.join(f'{k}={v!r}' for k, v in self.settings()['init_args'].items())})"


@dataclass
class ParsedCommand:
    kwargs: dict[str, Any]
    config_yaml: str


def command_parser(prog: str, function: Callable) -> ArgumentParser:
    parser = ArgumentParser(prog=prog, description=function.__doc__, parser_mode="omegaconf", exit_on_error=False)
    parser.add_argument("--config", action=ActionConfigFile, help="YAML config file (repeatable; later files win).")
    parser.add_function_arguments(function, as_group=False)
    return parser


NOT_OVERRIDES = ("--help", "--print_config")  # options that set no config value


def check_override_order(prog: str, argv: list[str]) -> None:
    """Refuse a ``--key=value`` placed before a ``--config FILE``: the file would silently
    replace it (arguments apply in order)."""
    override = None
    for arg in argv:
        if arg in ("--config", "-c") or arg.startswith("--config="):
            if override is not None:
                raise ConfigError(
                    f"{prog}: {override} comes before --config, whose file would replace it; put overrides after "
                    "the config files"
                )
        elif arg.startswith("--") and arg.split("=")[0] not in NOT_OVERRIDES and override is None:
            override = arg


def _config_files(argv: list[str]) -> list[str]:
    files = []
    for i, arg in enumerate(argv):
        if arg == "--config" and i + 1 < len(argv):
            files.append(argv[i + 1])
        elif arg.startswith("--config="):
            files.append(arg.split("=", 1)[1])
    return files


def _positionals_as_options(function: Callable, argv: list[str]) -> list[str]:
    """Leading bare arguments fill the function's ``positional`` parameters, in order
    (``nrns data info DIR`` is ``--path=DIR``)."""
    names = list(getattr(function, "positional", ()))
    argv = list(argv)
    converted = []
    while names and argv and not argv[0].startswith("-"):
        converted.append(f"--{names.pop(0)}={argv.pop(0)}")
    return converted + argv


YAML_NULLS = ("null", "Null", "NULL", "~")


def _nested_nulls_as_config(argv: list[str]) -> list[str]:
    """Give a null override nested two levels or more (``--agent.approach.stop_similarity null``)
    as a config string in its place, which sets the same key: jsonargparse 4.54 passes such
    a value to a subclass's ``init_args`` as the text ``None``, refused for a float and
    silently a path named ``None`` for a path."""
    converted, rest = [], list(argv)
    while rest:
        arg = rest.pop(0)
        key, has_value, value = arg.partition("=")
        if not has_value and rest and not rest[0].startswith("--"):
            value = rest[0]
        if arg.startswith("--") and key.count(".") >= 2 and value in YAML_NULLS:
            if not has_value:
                rest.pop(0)
            nested = "null"
            for part in reversed(key[2:].split(".")):
                nested = f"{{{part}: {nested}}}"
            converted += ["--config", nested]
        else:
            converted.append(arg)
    return converted


def _allows_none(hint) -> bool:
    if hint is Any or hint is type(None):
        return True
    return typing.get_origin(hint) in (typing.Union, types.UnionType) and type(None) in typing.get_args(hint)


def _signature_settings(function: Callable) -> dict[str, tuple[Any, bool]]:
    """The parameters of ``function`` by name: their type and whether their default is None."""
    signature, hints = inspect.signature(function), typing.get_type_hints(function)
    return {n: (hints.get(n, Any), p.default is None) for n, p in signature.parameters.items() if n != "self"}


def _settings_of(hint, value: Namespace) -> dict[str, tuple[Any, bool]]:
    """The typed settings inside ``value``: a class's ``init_args`` or a dataclass's fields."""
    if "class_path" in value:
        module, _, name = value["class_path"].rpartition(".")
        return _signature_settings(getattr(importlib.import_module(module), name).__init__)
    dataclass_type = next((t for t in (hint, *typing.get_args(hint)) if dataclasses.is_dataclass(t)), None)
    if dataclass_type is None:
        return {}
    hints = typing.get_type_hints(dataclass_type)
    return {f.name: (hints[f.name], f.default is None) for f in dataclasses.fields(dataclass_type)}


def _null_settings(settings: dict[str, tuple[Any, bool]], values: Namespace, prefix: str = ""):
    """The dotted keys set to null where neither their type nor their default is None."""
    for name, (hint, default_none) in settings.items():
        if name not in values:
            continue
        value, key = values[name], f"{prefix}{name}"
        if value is None:
            if not (default_none or _allows_none(hint)):
                yield key, hint
        elif isinstance(value, Namespace):
            inner = (value.get("init_args") or Namespace()) if "class_path" in value else value
            yield from _null_settings(_settings_of(hint, value), inner, f"{key}.")


def check_nulls(function: Callable, namespace: Namespace) -> None:
    """Refuse a null given to a setting whose type does not take None (jsonargparse lets
    ``--world.camera.height=null`` through), naming the key and the type expected."""
    for key, hint in _null_settings(_signature_settings(function), namespace):
        raise ValueError(f"{key} is null; expected {getattr(hint, '__name__', hint)}")


def parse_command(prog: str, function: Callable, argv: list[str]) -> ParsedCommand:
    """Parse ``argv`` for ``function``'s parameters; raise `ConfigError` on bad input."""
    check_override_order(prog, argv)
    parser = command_parser(prog, function)
    try:
        namespace = parser.parse_args(_nested_nulls_as_config(_positionals_as_options(function, argv)))
        check_nulls(function, namespace)
        config_yaml = parser.dump(namespace, skip_unset=False)  # a null that overrides a default stays in it
        instantiated = parser.instantiate(namespace)
    except (argparse.ArgumentError, ValueError, TypeError) as error:
        files = _config_files(argv)
        where = f" (config files: {', '.join(files)})" if files else ""
        message = str(error).strip()
        if isinstance(error.__cause__, ValueError) and str(error.__cause__) not in message:
            message += f": {error.__cause__}"
        raise ConfigError(f"{prog}: invalid configuration{where}: {message}") from error
    kwargs = {key: value for key, value in vars(instantiated).items() if key != "config"}
    return ParsedCommand(kwargs=kwargs, config_yaml=config_yaml)
