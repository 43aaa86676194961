"""Generate the module index (reference/modules.md) at build time with mkdocs-gen-files.

Reads ``src/usvnav`` statically (``ast``, nothing imported): every package and module with the first paragraph of
its docstring, and the import layers from the docstring of ``tests/test_architecture.py``, which enforces them. The
page follows the code as modules move.
"""

from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "usvnav"
PAGE = "reference/modules.md"
ROLE = re.compile(r":(?:py:)?[a-z]+:`~?([^`]+)`")


def first_paragraph(path: Path) -> str:
    doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""
    text = " ".join(doc.split("\n\n")[0].split())
    return ROLE.sub(r"`\1`", text).replace("``", "`").replace("|", "\\|")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def layers() -> str:
    """The indented block of layers in tests/test_architecture.py's docstring, or '' when it has none."""
    test = ROOT / "tests" / "test_architecture.py"
    if not test.is_file():
        return ""
    doc = ast.get_docstring(ast.parse(test.read_text(encoding="utf-8"))) or ""
    block = [line for line in doc.splitlines() if line.startswith("    ")]
    return "\n".join(line[4:] for line in block)


def render() -> str:
    lines = [
        "# Modules",
        "",
        "Every package and module of `src/usvnav` with the first paragraph of its docstring, generated from the "
        "source each time the site is built. [Development](../development.md) says where a change goes.",
        "",
    ]
    block = layers()
    if block:
        lines += [
            "## Layers",
            "",
            "Imports point one way, lowest first: a module may import its own layer and those below, never one "
            "above, and nothing imports in a circle (`tests/test_architecture.py` walks the import graph, imports "
            "inside functions included):",
            "",
            "```text",
            block,
            "```",
            "",
        ]
    lines += ["## Modules", "", "| module | what it is |", "|---|---|"]
    for path in sorted(SRC.rglob("*.py"), key=lambda p: module_name(p)):
        lines.append(f"| `{module_name(path)}` | {first_paragraph(path)} |")
    lines.append("")
    return "\n".join(lines)


if __name__ == "__main__" and "mkdocs_gen_files" not in sys.modules:
    print(render())
else:
    import mkdocs_gen_files

    with mkdocs_gen_files.open(PAGE, "w") as f:
        f.write(render())
    mkdocs_gen_files.set_edit_path(PAGE, "gen_modules.py")
