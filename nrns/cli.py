"""The `nrns` command: ``nrns <group> <command> [--config FILE] [--key=value ...]``.

Every command is a function whose typed signature is its configuration (see
`nrns.config`). A command with an ``out`` folder (or an ``output_folder`` attribute that
names it) gets the resolved config, the package versions and the git commit written there
before it runs. A command may return an exit
status; bad input it finds (a missing folder, a broken file) is reported in one line
that names the file, with exit status 1.
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

from nrns.config import ConfigError, parse_command
from nrns.runinfo import write_run_info

COMMANDS = {
    "sim": {"preview": ("nrns.sim.commands", "preview")},
    "data": {
        "videos": ("nrns.data.commands", "videos"),
        "import-realestate": ("nrns.data.commands", "import_realestate"),
        "graphs": ("nrns.data.commands", "graphs"),
        "info": ("nrns.data.commands", "info"),
        "inspect": ("nrns.data.commands", "inspect"),
    },
    "eval": {
        "episodes": ("nrns.eval.commands", "episodes"),
        "run": ("nrns.eval.commands", "run"),
        "place-recognition": ("nrns.eval.commands", "place_recognition"),
    },
    "sweep": ("nrns.eval.commands", "sweep"),
}


def _usage() -> str:
    lines = ["usage: nrns <group> <command> [--config FILE] [--key=value ...]", "", "commands:"]
    for group, commands in COMMANDS.items():
        for name, (module, attribute) in (commands.items() if isinstance(commands, dict) else [("", commands)]):
            doc = (getattr(importlib.import_module(module), attribute).__doc__ or "").strip().splitlines()[0]
            lines.append(f"  {f'nrns {group} {name}'.rstrip():<29} {doc}")
    lines.append(f"  {'nrns train fit|validate|test|predict':<29} Lightning CLI: train and evaluate G_D, G_T (configs in conf/train/)")
    lines.append("")
    lines.append("run 'nrns <group> <command> --help' for a command's options")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0
    group = argv[0]
    if group == "train":
        from nrns.train import main as train

        return train(argv[1:])
    if isinstance(COMMANDS.get(group), tuple):
        (module, attribute), prog, options = COMMANDS[group], f"nrns {group}", argv[1:]
    elif group in COMMANDS and len(argv) >= 2 and argv[1] in COMMANDS[group]:
        (module, attribute), prog, options = COMMANDS[group][argv[1]], f"nrns {group} {argv[1]}", argv[2:]
    else:
        given = " ".join(argv[:2])
        print(f"nrns: unknown command {given!r}\n\n{_usage()}", file=sys.stderr)
        return 2
    function = getattr(importlib.import_module(module), attribute)
    try:
        parsed = parse_command(prog, function, options)
    except ConfigError as error:
        print(error, file=sys.stderr)
        return 2
    folder = getattr(function, "output_folder", None)
    out = folder(parsed.kwargs) if folder else parsed.kwargs.get("out")
    if out is not None:
        write_run_info(Path(out), prog, parsed.config_yaml)
    try:
        return function(**parsed.kwargs) or 0
    except (ValueError, OSError) as error:
        print(f"{prog}: error: {error}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
