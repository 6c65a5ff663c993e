"""The `nrns` command: ``nrns <group> <command> [--config FILE] [--key=value ...]``.

Every command is a function whose typed signature is its configuration (see
`nrns.config`). A command with an ``out`` folder (or an ``output_folder`` attribute that
names it) gets the resolved config, the package versions and the git commit written there
before it runs; a command with a ``prepare`` attribute first checks there what it reads and
the settings of a folder it resumes, so that a refused run leaves the folder as it was. A
command may return an exit status. Bad input (`nrns.errors.InputError`: a broken file, a
folder that cannot be written) is reported in one line that names the file, with exit
status 1; a bad configuration (`ConfigError`) the same way with status 2; any other
exception is a bug and keeps its traceback.
"""

from __future__ import annotations

import importlib
import shlex
import sys
from functools import partial
from importlib import metadata
from pathlib import Path

from nrns.config import check_override_order, parse_command
from nrns.errors import ConfigError, InputError
from nrns.runinfo import write_run_info

COMMANDS = {
    "sim": {"preview": ("nrns.sim.commands", "preview"), "check": ("nrns.sim.commands", "check")},
    "data": {
        "videos": ("nrns.data.commands", "videos"),
        "import-realestate": ("nrns.data.commands", "import_realestate"),
        "graphs": ("nrns.data.commands", "graphs"),
        "agent-maps": ("nrns.data.commands", "agent_maps"),
        "info": ("nrns.data.commands", "info"),
        "inspect": ("nrns.data.commands", "inspect"),
    },
    "eval": {
        "episodes": ("nrns.eval.commands", "episodes"),
        "run": ("nrns.eval.commands", "run"),
        "merge": ("nrns.eval.commands", "merge"),
        "export": ("nrns.eval.commands", "export"),
        "place-recognition": ("nrns.eval.commands", "place_recognition"),
    },
    "sweep": ("nrns.eval.commands", "sweep"),
    "reproduce": ("nrns.pipeline", "reproduce"),
}
TRAIN = "Lightning CLI: train and evaluate G_D, G_T, the encoder and BC (configs in conf/train/)"


def _commands(group: str | None = None) -> list[tuple[str, tuple[str, str] | None]]:
    """(``nrns group command``, where its function lives) of every command, or of ``group``'s."""
    found = []
    for name, commands in COMMANDS.items():
        if group in (None, name):
            entries = commands.items() if isinstance(commands, dict) else [("", commands)]
            found += [(f"nrns {name} {command}".rstrip(), target) for command, target in entries]
    if group in (None, "train"):
        found.append(("nrns train fit|validate|test|predict", None))
    return found


def _usage(group: str | None = None) -> str:
    lines = [f"usage: nrns {group or '<group>'} <command> [--config FILE] [--key=value ...]", "", "commands:"]
    for name, target in _commands(group):
        doc = (
            TRAIN
            if target is None
            else (getattr(importlib.import_module(target[0]), target[1]).__doc__ or "").strip().splitlines()[0]
        )
        lines.append(f"  {name:<36} {doc}")
    lines += ["", "run 'nrns <group> <command> --help' for a command's options; 'nrns --version' for the version"]
    return "\n".join(lines)


def _train(argv: list[str]) -> int:
    try:
        check_override_order("nrns train", argv)
    except ConfigError as error:
        print(error, file=sys.stderr)
        return 2
    from nrns.train import main as train

    return train(argv)


def _run(prog: str, module: str, attribute: str, options: list[str]) -> int:
    function = getattr(importlib.import_module(module), attribute)
    try:
        parsed = parse_command(prog, function, options)
    except ConfigError as error:
        print(error, file=sys.stderr)
        return 2
    folder = getattr(function, "output_folder", None)
    out = folder(parsed.kwargs) if folder else parsed.kwargs.get("out")
    if hasattr(function, "prepare"):
        function.prepare(parsed.kwargs)
    if out is not None:
        write_run_info(Path(out), prog, parsed.config_yaml, shlex.join([*prog.split(), *options]))
    return function(**parsed.kwargs) or 0


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0
    if argv[0] == "--version":
        print(f"nrns {metadata.version('nrns')}")
        return 0
    group, commands = argv[0], COMMANDS.get(argv[0])
    if isinstance(commands, dict) and (len(argv) == 1 or argv[1] in ("-h", "--help")):
        print(_usage(group))
        return 0
    if group == "train":
        prog, run = "nrns train", partial(_train, argv[1:])
    elif isinstance(commands, tuple):
        prog = f"nrns {group}"
        run = partial(_run, prog, *commands, argv[1:])
    elif isinstance(commands, dict) and argv[1] in commands:
        prog = f"nrns {group} {argv[1]}"
        run = partial(_run, prog, *commands[argv[1]], argv[2:])
    else:
        print(f"nrns: unknown command {' '.join(argv[:2])!r}\n\n{_usage(group if commands else None)}", file=sys.stderr)
        return 2
    try:
        return run()
    except InputError as error:
        print(f"{prog}: error: {error}", file=sys.stderr)
        return 2 if isinstance(error, ConfigError) else 1


if __name__ == "__main__":
    sys.exit(main())
