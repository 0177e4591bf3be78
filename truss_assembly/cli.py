"""The ``truss-cell`` command.

Each subcommand lives in its own module under :mod:`truss_assembly.commands` and exposes
``add_parser(subparsers)`` which registers itself and sets ``func(args) -> int`` as the
handler. Adding a command = adding a module and one line to ``COMMAND_MODULES``.

Errors a user can fix (bad files, bad values) are raised as :class:`UserError` and printed
as one line ``truss-cell: error: <file>: <field>: <problem>``, exit status 2 -- never a
traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from truss_assembly.core.errors import UserError

# Order = order in ``truss-cell --help``.
COMMAND_MODULES = [
    "truss_assembly.commands.sequence",
    "truss_assembly.commands.check_truss",
    "truss_assembly.commands.plan",
    "truss_assembly.commands.run",
    "truss_assembly.commands.replay",
    "truss_assembly.commands.view",
    "truss_assembly.commands.report",
    "truss_assembly.commands.campaign",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="truss-cell",
        description="Plan and simulate cooperative assembly of space truss structures.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:  # command not written yet in this checkout
                continue
            raise
        module.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    from truss_assembly.machine import keep_freed_memory

    keep_freed_memory()                     # plan/sequence/... run the planners in-process
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except UserError as exc:
        print(f"truss-cell: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("truss-cell: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
