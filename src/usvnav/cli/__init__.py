"""The ``usvnav`` command line: one module per command, each a thin layer over :mod:`usvnav.api` (or, for the
experiments, :mod:`usvnav.experiments`).

Only the chosen command's options are built (``usvnav --help`` and parsing ``usvnav plan ...`` import no training
code);
:func:`build_parser` builds them all (the CLI reference of the docs). Every error a user can cause prints one line
``usvnav: error: ...`` and exits with status 2; set ``USVNAV_DEBUG=1`` to see the traceback instead.
"""

from __future__ import annotations

import argparse
import os
import sys
from importlib import import_module
from typing import Any

from usvnav.cli.common import EXIT_DIVERGED, EXIT_USAGE, SUMMARIES, CliError, Parser
from usvnav.io import WriteError

COMMANDS: dict[str, tuple[str, str, str]] = {
    "train": ("usvnav.cli.train", "add_parser", "run"),
    "eval": ("usvnav.cli.runs", "add_eval_parser", "run_eval"),
    "plot": ("usvnav.cli.runs", "add_plot_parser", "run_plot"),
    "maps": ("usvnav.cli.maps", "add_parser", "run"),
    "export": ("usvnav.cli.runs", "add_export_parser", "run_export"),
    "plan": ("usvnav.cli.plan", "add_parser", "run"),
    "bench": ("usvnav.cli.experiments", "add_bench_parser", "run_bench"),
    "sweep": ("usvnav.cli.experiments", "add_sweep_parser", "run_sweep"),
    "reproduce": ("usvnav.cli.experiments", "add_reproduce_parser", "run_reproduce"),
    "demo": ("usvnav.cli.demo", "add_parser", "run"),
}
"""Command -> (its module, the function adding its parser, the function running it)."""
ERRORS = (
    CliError,
    WriteError,
    ValueError,
    FileExistsError,
    FileNotFoundError,
    IsADirectoryError,
    NotADirectoryError,
    PermissionError,
)
"""What a user's input can raise (:class:`usvnav.maps.MapError` and the run errors are ValueErrors; a file the
system would not let usvnav write is a :class:`usvnav.io.WriteError`): one line."""


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser of every command, or with ``only`` the full options of that command alone (the others listed)."""
    from usvnav import __version__

    p = Parser(prog="usvnav", description="Deep-RL path planning for unmanned surface vehicles.")
    p.add_argument("-V", "--version", action="version", version=f"usvnav {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=Parser)
    for name, (module, add, _) in COMMANDS.items():
        if only is None or name == only:
            getattr(import_module(module), add)(sub)
        else:
            sub.add_parser(name, help=SUMMARIES[name])
    return p


def _command_of(argv: list[str]) -> str | None:
    """The command named in ``argv`` (its first word that is not an option), if it is one."""
    for word in argv:
        if not word.startswith("-"):
            return word if word in COMMANDS else None
    return None


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser(_command_of(argv) or "").parse_args(argv)
    module, _, run = COMMANDS[args.command]
    handler: Any = getattr(import_module(module), run)
    try:
        code: int = handler(args)
        return code
    except KeyboardInterrupt:
        print("usvnav: interrupted", file=sys.stderr)
        return 130
    except ERRORS as exc:
        if os.environ.get("USVNAV_DEBUG"):
            raise
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"usvnav: error: {msg}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:  # the file system refused (read-only, full, I/O error) where no writer named the file
        if os.environ.get("USVNAV_DEBUG"):
            raise
        from usvnav.io import cause

        where = f"{exc.filename}: " if exc.filename else ""
        print(f"usvnav: error: {where}{cause(exc)}", file=sys.stderr)
        return EXIT_USAGE


__all__ = ["COMMANDS", "EXIT_DIVERGED", "EXIT_USAGE", "CliError", "build_parser", "main"]

if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
