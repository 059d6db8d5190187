"""The ``sgdn`` command line.

Every module in :mod:`sgdn.commands` is a subcommand. A command module defines

* ``NAME``: the subcommand as typed (``"eval-predictions"``),
* ``HELP``: a one-line description,
* ``add_arguments(parser)``: declares its flags,
* ``run(args) -> int``: does the work and returns the exit code.

Modules are discovered, so adding a command never edits this file.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import os
import pkgutil
import sys
from collections.abc import Sequence

import sgdn.commands
from sgdn.extras import MissingExtra


def _command_modules() -> list:
    modules = []
    for info in sorted(pkgutil.iter_modules(sgdn.commands.__path__), key=lambda i: i.name):
        if info.name.startswith("_"):
            continue
        modules.append(importlib.import_module(f"sgdn.commands.{info.name}"))
    return modules


def build_parser() -> argparse.ArgumentParser:
    from sgdn import __version__

    parser = argparse.ArgumentParser(
        prog="sgdn", description="Grasp detection with oriented base-fixed triangles."
    )
    parser.add_argument("--version", action="version", version=f"sgdn {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in _command_modules():
        sub = subparsers.add_parser(module.NAME, help=module.HELP, description=module.HELP)
        module.add_arguments(sub)
        sub.set_defaults(_run=module.run)
    return parser


EXIT_FAILED = 1
"""Exit code of work that failed part way (some inputs unreadable, the disk full)."""
EXIT_ERROR = 2
"""Exit code of a command stopped by bad input, an unusable file or a non-finite training loss."""
EXIT_INTERRUPTED = 130
"""Exit code after Ctrl-C (128 + SIGINT, the shell's convention)."""


def _parse(parser: argparse.ArgumentParser, argv) -> argparse.Namespace:
    """Parse ``argv``; ``section.field=value`` overrides may stand anywhere, also between
    options, for the commands that take them."""
    args, extra = parser.parse_known_args(argv)
    overrides = [item for item in extra if "=" in item and not item.startswith("-")]
    if extra and (len(overrides) < len(extra) or not hasattr(args, "overrides")):
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    if overrides:
        args.overrides = [*(args.overrides or []), *overrides]
    return args


def _set_environment(argv: Sequence[str] | None) -> None:
    """The named command's ``ENVIRONMENT`` defaults (variables the environment does not set),
    set before any command's arguments load torch: OpenMP reads its settings once, then."""
    words = list(sys.argv[1:] if argv is None else argv)
    for module in _command_modules():
        if words and words[0] == module.NAME:
            for name, value in getattr(module, "ENVIRONMENT", {}).items():
                os.environ.setdefault(name, value)


def main(argv: Sequence[str] | None = None) -> int:
    _set_environment(argv)
    parser = build_parser()
    args = _parse(parser, argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return EXIT_ERROR
    try:
        return int(args._run(args) or 0)
    except MissingExtra as missing:
        # an optional dependency is not installed: one line naming the extra, no traceback
        print(f"sgdn {args.command} {missing}", file=sys.stderr)
        return EXIT_ERROR
    except OSError as error:
        # a file that cannot be read or written (the message names it); a full disk is work
        # that failed part way (1), the rest is input refused (2)
        print(f"sgdn {args.command}: error: {error}", file=sys.stderr)
        return EXIT_FAILED if error.errno == errno.ENOSPC else EXIT_ERROR
    except (ValueError, FloatingPointError) as error:
        # bad input, or a training run stopped on a non-finite loss (the message names the term)
        print(f"sgdn {args.command}: error: {error}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print(f"sgdn {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
