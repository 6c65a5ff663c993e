"""One config convention for every command: YAML files from ``conf/`` given with
``--config FILE`` (repeatable, later files win), dotted ``--key=value`` overrides, parsed by
jsonargparse in omegaconf mode, the same parser LightningCLI uses. Unknown keys, values of
the wrong type and missing files are errors that name the key or the file."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from typing import Any, Callable

from jsonargparse import ActionConfigFile, ArgumentParser


class ConfigError(ValueError):
    """A command's configuration is invalid; the message names the key or file."""


@dataclass
class ParsedCommand:
    kwargs: dict[str, Any]
    config_yaml: str


def command_parser(prog: str, function: Callable) -> ArgumentParser:
    parser = ArgumentParser(prog=prog, description=function.__doc__, parser_mode="omegaconf", exit_on_error=False)
    parser.add_argument("--config", action=ActionConfigFile, help="YAML config file (repeatable; later files win).")
    parser.add_function_arguments(function, as_group=False)
    return parser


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


def parse_command(prog: str, function: Callable, argv: list[str]) -> ParsedCommand:
    """Parse ``argv`` for ``function``'s parameters; raise `ConfigError` on bad input."""
    argv = _positionals_as_options(function, argv)
    parser = command_parser(prog, function)
    try:
        namespace = parser.parse_args(argv)
        config_yaml = parser.dump(namespace)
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
