"""The ``exocompat`` command: one sub-command per module in ``pipeline.commands``.

Each command module defines ``HELP`` (one line), ``add_arguments(parser)`` and
``run(args) -> int``. Expected faults (``ExocompatError``, and ``OSError`` from a file system that
refuses a read or write) print one clear message, no traceback.

Exit codes: 0 success; 1 problems found in the data (some trials excluded, a file unreadable);
2 usage, protocol or study-folder error.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from pipeline import __version__
from pipeline.core.errors import ExocompatError

# name -> module; the order is the order shown by --help.
COMMANDS = {
    "synth": "pipeline.commands.synth",
    "run": "pipeline.commands.run",
    "inspect": "pipeline.commands.inspect",
    "validate": "pipeline.commands.validate",
    "kinematics": "pipeline.commands.kinematics",
    "record": "pipeline.commands.record",
    "replay": "pipeline.commands.replay",
    "import": "pipeline.commands.import_",
    "export": "pipeline.commands.export",
    "view": "pipeline.commands.view",
}


def _available_commands() -> dict:
    """Import the command modules that exist in this installation."""
    found = {}
    for name, module_name in COMMANDS.items():
        try:
            found[name] = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name != module_name:
                raise
    return found


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="exocompat",
        description=(
            "Turn the synchronized robot, electromagnetic-tracker and surface-EMG recordings of an "
            "exoskeleton kinematic-compatibility study into tables, statistics and a report."
        ),
        epilog="Exit codes: 0 ok; 1 problems in the data; 2 usage, protocol or study error.",
    )
    parser.add_argument("--version", action="version", version=f"exocompat {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module in _available_commands().items():
        p = sub.add_parser(name, help=module.HELP, description=module.__doc__)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except ExocompatError as exc:
        print(f"exocompat {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except OSError as exc:  # the file system refused (read-only, full, not a folder): one line
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"exocompat {args.command}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"exocompat {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
