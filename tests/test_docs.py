"""The README and the documentation site: the README stays a landing page, every relative link of the README and
of ``docs/`` resolves from a clone, every ``usvnav.…`` name the pages cite exists in ``src/``, the README's Python
example runs as printed, and (with the docs extra installed) ``mkdocs build --strict`` passes."""

from __future__ import annotations

import ast
import importlib.util
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
DOCS = ROOT / "docs"
README = ROOT / "README.md"
README_MAX_LINES = 200

PAGES = [README, *sorted(DOCS.rglob("*.md"))]
FENCE = re.compile(r"^\s*(```|~~~)")
INLINE_CODE = re.compile(r"`[^`\n]*`")
LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
REF_LINK = re.compile(r"^\s{0,3}\[[^\]]+\]:\s*<?(\S+?)>?(?:\s|$)")
EXTERNAL = re.compile(r"^(?:[a-z][a-z0-9+.-]*:|//)", re.IGNORECASE)  # http:, https:, mailto:, ...
DOTTED = re.compile(r"(?<![\w./-])usvnav(?:\.[A-Za-z_]\w*)+")


def prose_lines(path: Path) -> list[tuple[int, str]]:
    """(line number, text) of the lines outside fenced code blocks, inline code removed."""
    out, fenced = [], False
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if FENCE.match(line):
            fenced = not fenced
            continue
        if not fenced:
            out.append((number, INLINE_CODE.sub("", line)))
    return out


def links(path: Path) -> list[tuple[int, str]]:
    """(line number, target) of every Markdown link and image in ``path`` that is not external or an anchor."""
    found = []
    for number, line in prose_lines(path):
        targets = [m.group(1) for m in LINK.finditer(line)]
        ref = REF_LINK.match(line)
        if ref:
            targets.append(ref.group(1))
        found += [(number, t) for t in targets if not EXTERNAL.match(t) and not t.startswith("#")]
    return found


def generated_pages() -> set[Path]:
    """The pages the site's build scripts write (``PAGE = "..."`` in ``docs/gen_*.py``): they exist in the built
    site, not in a clone."""
    pages = set()
    for script in DOCS.glob("gen_*.py"):
        for node in ast.parse(script.read_text(encoding="utf-8")).body:
            if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "PAGE" for t in node.targets):
                pages.add((DOCS / ast.literal_eval(node.value)).resolve())
    return pages


def test_readme_is_a_landing_page() -> None:
    lines = README.read_text(encoding="utf-8").splitlines()
    assert len(lines) <= README_MAX_LINES, f"README.md has {len(lines)} lines; at most {README_MAX_LINES}"
    assert "../shared" not in README.read_text(encoding="utf-8"), "README links outside the repository"


def test_generated_pages_are_known() -> None:
    assert {p.relative_to(DOCS).as_posix() for p in generated_pages()} >= {"reference/cli.md", "reference/modules.md"}


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_relative_links_resolve(page: Path) -> None:
    generated = generated_pages()
    broken = []
    for number, target in links(page):
        path = target.split("#", 1)[0].split("?", 1)[0]
        if not path:
            continue
        resolved = (page.parent / path).resolve()
        inside = resolved.is_relative_to(ROOT) if page == README else resolved.is_relative_to(DOCS)
        exists = resolved.exists() or (page != README and resolved in generated)
        if not (inside and exists):
            broken.append(f"{page.relative_to(ROOT)}:{number}: {target}")
    assert not broken, "links that do not resolve from a clone:\n" + "\n".join(broken)


def _module_file(parts: list[str]) -> Path | None:
    base = SRC.joinpath(*parts)
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    if base.with_suffix(".py").is_file():
        return base.with_suffix(".py")
    return None


def _top_level(body: list[ast.stmt]) -> dict[str, ast.stmt]:
    names: dict[str, ast.stmt] = {}
    for node in body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            names[node.name] = node
        elif isinstance(node, ast.Assign | ast.AnnAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names.update({n.id: node for t in targets for n in ast.walk(t) if isinstance(n, ast.Name)})
        elif isinstance(node, ast.Import | ast.ImportFrom):
            names.update({(a.asname or a.name).split(".")[0]: node for a in node.names})
        elif isinstance(node, ast.If | ast.Try):
            names.update(_top_level([*node.body, *node.orelse]))
    return names


def _class_defines(cls: ast.ClassDef, name: str) -> bool:
    for node in ast.walk(cls):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef) and node.name == name:
            return True
        targets = (
            node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(node, ast.AnnAssign) else []
        )
        for t in targets:
            if (isinstance(t, ast.Name) and t.id == name) or (isinstance(t, ast.Attribute) and t.attr == name):
                return True
    return False


def name_exists(dotted: str) -> bool:
    """Whether ``usvnav.a.b.C.d`` names a module of ``src/`` and, below it, a top-level name and class members
    (read statically; a name the module imports from elsewhere, or exports lazily from a package, counts)."""
    parts = dotted.split(".")
    for k in range(len(parts), 0, -1):
        module = _module_file(parts[:k])
        if module is None:
            continue
        rest = parts[k:]
        if not rest:
            return True
        text = module.read_text(encoding="utf-8")
        if module.name == "__init__.py" and re.search(rf"[\"']{re.escape(rest[0])}[\"']", text):
            return True  # a lazy export or an __all__ entry of the package
        node = _top_level(ast.parse(text).body).get(rest[0])
        if node is None:
            return False
        for member in rest[1:]:
            if isinstance(node, ast.Import | ast.ImportFrom):
                return True
            if not (isinstance(node, ast.ClassDef) and _class_defines(node, member)):
                return False
        return True
    return False


def test_cited_names_exist() -> None:
    missing = []
    for page in PAGES:
        for number, line in enumerate(page.read_text(encoding="utf-8").splitlines(), 1):
            for match in DOTTED.finditer(line):
                if not name_exists(match.group(0)):
                    missing.append(f"{page.relative_to(ROOT)}:{number}: {match.group(0)}")
    assert not missing, "names the docs cite that src/ does not define:\n" + "\n".join(missing)


def readme_example() -> str:
    text = README.read_text(encoding="utf-8")
    start, end = "<!-- python-example:start -->", "<!-- python-example:end -->"
    assert text.count(start) == 1 and text.count(end) == 1, "README needs one python-example start and end marker"
    block = text.split(start, 1)[1].split(end, 1)[0].strip()
    match = re.fullmatch(r"```python\n(.*?)\n```", block, re.DOTALL)
    assert match, "the README's python example must be exactly one ```python fenced block"
    return match.group(1)


def test_readme_example_runs(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    code = readme_example()
    assert "docs/examples/harbour.geojson" in code and "LatLon" in code and "to_qgc_wpl" in code
    pytest.importorskip("pyogrio", reason="a chart needs the chart extra")
    pytest.importorskip("shapely", reason="a chart needs the chart extra")
    shutil.copytree(DOCS / "examples", tmp_path / "docs" / "examples")
    monkeypatch.chdir(tmp_path)  # the example's relative paths, read and written, as from the repository root
    namespace: dict[str, object] = {"__name__": "__readme__"}
    exec(compile(code, "README.md (python example)", "exec"), namespace)
    route = namespace["route"]
    assert route.success, route.summary()  # type: ignore[attr-defined]
    assert route.lat_lon is not None  # type: ignore[attr-defined]
    mission = tmp_path / "route.waypoints"
    assert mission.is_file()
    assert mission.read_text().startswith("QGC WPL 110")
    assert "success" in capsys.readouterr().out


def test_example_chart_is_small_and_synthetic() -> None:
    chart = DOCS / "examples" / "harbour.geojson"
    text = chart.read_text(encoding="utf-8")
    assert len(text.encode()) < 5_000
    assert "synthetic" in text and "CC0" in text


DOCS_TOOLS = ("mkdocs", "material", "mkdocstrings", "mkdocstrings_handlers.python", "mkdocs_gen_files")


def _installed(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except ModuleNotFoundError:
        return False


@pytest.mark.skipif(not all(map(_installed, DOCS_TOOLS)), reason='the docs extra: pip install -e ".[docs]"')
def test_site_builds_strict(tmp_path: Path) -> None:
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1", "DISABLE_MKDOCS_2_WARNING": "true", "MPLBACKEND": "Agg"}
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(tmp_path / "site")],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert (tmp_path / "site" / "reference" / "api" / "index.html").is_file()
    assert (tmp_path / "site" / "reference" / "cli" / "index.html").is_file()
