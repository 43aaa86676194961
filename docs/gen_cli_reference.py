"""Generate the CLI reference page (reference/cli.md) at build time with mkdocs-gen-files.

Walks argparse's subparsers from :func:`usvnav.cli.build_parser` and renders the ``--help`` of every command and
subcommand, so the page never drifts from the parsers. Run by mkdocs.yml's ``gen-files`` plugin; for a look
without mkdocs: ``python docs/gen_cli_reference.py`` prints the page.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Iterator
from pathlib import Path

os.environ["COLUMNS"] = "110"  # argparse wraps help to the terminal; fix it so the page is the same everywhere

try:
    from usvnav.cli import build_parser
except ImportError:  # not installed: the source tree beside this file
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
    from usvnav.cli import build_parser

PAGE = "reference/cli.md"

INTRO = """\
# Command line reference

Generated from the argparse parsers (`usvnav.cli.build_parser`) each time the site is built: every command and
subcommand with its `--help`. `usvnav train single|formation|generalist` take one flag per field of the run's
typed configuration (see [Configurations](configs.md)), so their help lists every setting with its default.

Exit status: 0 on success; 1 when `usvnav eval` or `usvnav plan` runs but does not solve the task; 2 for an error
a user can cause (a missing or malformed file, a start or goal on land or off the map, an unreachable goal, a bad
option value: one line `usvnav: error: ...`, no traceback); 3 when training diverges (the loss or the weights no
longer finite).
"""


def walk(parser: argparse.ArgumentParser, prog: str) -> Iterator[tuple[str, argparse.ArgumentParser]]:
    """Yield ``(command line, parser)`` for ``parser`` and, depth first, every subcommand under it."""
    yield prog, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from walk(sub, f"{prog} {name}")


def anchor(prog: str) -> str:
    return prog.replace(" ", "-")


def render() -> str:
    """The whole page as Markdown."""
    commands = list(walk(build_parser(), "usvnav"))
    lines = [INTRO, "| command | what it does |", "|---|---|"]
    for prog, _parser in commands[1:]:
        lines.append(f"| [`{prog}`](#{anchor(prog)}) | {_help_of(commands[0][1], prog)} |")
    lines.append("")
    for prog, parser in commands:
        level = "#" * min(2 + prog.count(" ") - 1, 4) if prog != "usvnav" else "##"
        lines += [f"{level} `{prog}` {{ #{anchor(prog)} }}", "", "```text", parser.format_help().rstrip(), "```", ""]
    return "\n".join(lines)


def _help_of(root: argparse.ArgumentParser, prog: str) -> str:
    """The ``help=`` string a subcommand was registered with (argparse keeps it on the parent's choice action)."""
    parser, words = root, prog.split()[1:]
    text = ""
    for word in words:
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for choice in action._choices_actions:
                    if choice.dest == word:
                        text = choice.help or ""
                parser = action.choices[word]
                break
    return text.replace("|", "\\|")


if __name__ == "__main__" and "mkdocs_gen_files" not in sys.modules:
    print(render())
else:
    import mkdocs_gen_files

    with mkdocs_gen_files.open(PAGE, "w") as f:
        f.write(render())
    mkdocs_gen_files.set_edit_path(PAGE, "gen_cli_reference.py")
