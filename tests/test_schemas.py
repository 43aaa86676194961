"""Every JSON file usvnav writes is strict JSON and matches its schema in ``usvnav/schemas`` (issue 41).

The files are written for real, by the command line, on small maps and runs of a few episodes; each is parsed
with a strict parser (``NaN`` / ``Infinity`` raise) and validated. Every schema also rejects a broken document:
a required key missing, a NaN (what a lenient parser makes of ``NaN``), a value of the wrong type.
"""

from __future__ import annotations

import contextlib
import copy
import fnmatch
import importlib.util
import io
import json
import math
import subprocess
import sys
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from usvnav import schemas
from usvnav.cli import main
from usvnav.maps import save_npy
from usvnav.maps.grid import OccupancyGrid, Scenario

ROOT = Path(__file__).resolve().parents[1]
HAS_RAY = importlib.util.find_spec("ray") is not None


def _refuse(constant: str) -> None:
    raise ValueError(f"{constant} is not JSON")


def strict_load(path: Path) -> Any:
    """``path`` parsed as strict JSON: NaN, Infinity and -Infinity raise."""
    return json.loads(path.read_text(encoding="utf-8"), parse_constant=_refuse)


def cli(*argv: Any) -> int:
    """``usvnav ARGV`` in this process (what it prints is dropped); its exit status."""
    with contextlib.redirect_stdout(io.StringIO()):
        return main([str(a) for a in argv])


# --------------------------------------------------------------------------------------- the files, written for real
@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("schemas")


@pytest.fixture(scope="module")
def maps(work: Path) -> dict[str, Path]:
    """Two small maps of one island with their sidecars: without a scale, and georeferenced (10 m/px, UTM 30N)."""
    occ = np.zeros((128, 128), bool)
    occ[50:78, 40:88] = True
    mission = Scenario((15.0, 15.0, math.radians(45.0)), (112.0, 112.0), 8.0)
    georef = {"crs": "EPSG:32630", "transform": [10.0, 0.0, 414560.0, 0.0, -10.0, 5580600.0], "metres_per_px": 10.0}
    out = {"isle": work / "maps" / "isle.npy", "geo": work / "maps" / "geo.npy"}
    out["isle"].parent.mkdir()
    save_npy(OccupancyGrid(occ, "isle", mission), out["isle"])
    save_npy(OccupancyGrid(occ, "geo", mission, 10.0, georef), out["geo"])
    return out


PLANS: dict[str, tuple[list[str], int]] = {
    # name: (the command's arguments after the map, its exit status)
    "fmm": (["fmm"], 0),
    "astar": (["astar"], 0),
    "apf": (["apf"], 0),
    "rl": (["rl"], 0),
    "apf-fails": (["apf", "--start", "64", "45", "90", "--goal", "64", "85"], 1),
    "already-there": (["fmm", "--start", "100", "100", "0", "--goal", "100", "100"], 0),
    "refused": (["fmm", "--clearance-px", "30"], 1),
    "geo-fmm": (["fmm"], 0),
    "geo-rl": (["rl"], 0),
    "geo-time-optimal": (["time-optimal"], 0),
    "geo-time-optimal-current": (["time-optimal", "--current", "uniform:2,180"], 0),
    "geo-time-optimal-fails": (["time-optimal", "--current", "uniform:5,225"], 1),
    "geo-already-there": (["astar", "--start", "100", "100", "0", "--goal", "100", "100"], 0),
    "geo-refused": (["apf", "--clearance-m", "300"], 1),
}


@pytest.fixture(scope="module")
def plans(work: Path, maps: dict[str, Path]) -> Path:
    """``usvnav plan`` of every method, arriving, failing, already there and refused, on both maps; GeoJSON by
    ``--export-geojson`` and by ``usvnav export``."""
    out = work / "plans"
    out.mkdir()
    for name, (args, status) in PLANS.items():
        where = maps["geo"] if name.startswith("geo") else maps["isle"]
        method, *rest = args
        extra = ["--export-geojson", out / f"{name}.geojson"] if name == "geo-fmm" else []
        assert cli("plan", method, "--map", where, *rest, "--json", out / f"{name}.json", *extra) == status, name
    assert cli("export", out / "geo-time-optimal.json", "--geojson", out / "exported.geojson") == 0
    return out


@pytest.fixture(scope="module")
def runs(work: Path) -> Path:
    """The smallest runs of each task (``usvnav train``, evaluated after training), a population of two, a
    generalist judged on four held-out missions, a single-USV run evaluated with a vessel model."""
    out = work / "runs"
    base = ["--episodes", "2", "--quiet", "--out"]
    assert cli("train", "single", "--scenario", "fig10d", "--population", "2", *base, out / "single") == 0
    assert cli("train", "formation", "--scenario", "fig14a", *base, out / "formation") == 0
    generalist = ["--train-maps", "2", "--eval-maps", "1", "--eval-missions", "4", "--map-size", "96", "--steps",
                  "256", "--envs", "8", "--hidden", "16", "16", "--eval-every", "128", "--learning-starts", "64",
                  "--batch-size", "16", "--memory", "1000"]  # fmt: skip
    assert cli("train", "generalist", *generalist, "--quiet", "--out", out / "generalist") == 0
    otter = cli("eval", out / "single", "--json", out / "single-otter.json", "--vessel", "otter")
    assert otter in (0, 1)  # 1: the rollout does not solve the task
    return out


@pytest.fixture(scope="module")
def others(work: Path, runs: Path, maps: dict[str, Path]) -> Path:
    """A bench, map sidecars of ``maps show``, and a plan by the generalist trained above."""
    out = work / "others"
    assert cli("bench", "paper", "--n", "2", "--methods", "fmm", "--out", out / "bench") == 0
    assert cli("maps", "show", "complex", "--png", out / "maps" / "complex.png") == 0
    assert cli("maps", "show", "plymouth", "--npy", out / "maps" / "plymouth.npy") == 0
    status = cli("plan", "rl", "--policy", runs / "generalist", "--map", maps["isle"], "--speed", "20", "--json",
                 out / "plan-generalist.json")  # fmt: skip
    assert status in (0, 1)  # a policy of 256 steps may well not arrive: its JSON is the point
    return out


def format_of(path: Path) -> str:
    """The format of a JSON file usvnav wrote, by its name and folder."""
    named = {"config.json": "config", "summary.json": "summary", "policy.json": "policy", "eval.json": "eval",
             "population.json": "population", "results.json": "bench", "sweep.json": "sweep",
             "provenance.json": "provenance"}  # fmt: skip
    if path.suffix == ".geojson":
        return "geojson"
    if path.name in named:
        return named[path.name]
    if path.parent.name == "plans" or path.name.startswith("plan-"):
        return "plan"
    if path.parent.name == "runs":  # an eval --json beside the runs (its figure beside it)
        return "eval"
    if path.with_suffix(".npy").is_file() or path.with_suffix(".png").is_file():  # a map file's sidecar
        return "map-sidecar"
    raise AssertionError(f"{path}: a JSON file of usvnav that no schema describes")


@pytest.fixture(scope="module")
def written(work: Path, plans: Path, runs: Path, others: Path) -> dict[str, list[Path]]:
    """Every JSON file written above (and the ones shipped in the package) by format."""
    package = Path(str(resources.files("usvnav")))
    files = [p for p in sorted(work.rglob("*")) if p.suffix in (".json", ".geojson")]
    files += sorted((package / "maps" / "presets").glob("*.json")) + sorted((package / "policies").glob("*/*.json"))
    by_format: dict[str, list[Path]] = {name: [] for name in schemas.FORMATS}
    for path in files:
        by_format[format_of(path)].append(path)
    return by_format


@pytest.mark.parametrize("name", [n for n in schemas.FORMATS if n != "sweep"])
def test_every_json_written_is_strict_and_matches_its_schema(written, name):
    assert written[name], f"no {name} file was written"
    for path in written[name]:
        try:
            schemas.validate(name, strict_load(path))
        except schemas.SchemaError as error:
            raise AssertionError(f"{path}: {error}") from None


def test_the_files_cover_the_variants(written, plans, runs, others):
    """What the schemas' branches stand for was written: every method, each outcome, a georeferenced and a timed
    route, the three tasks, a sea, a population."""
    plan_docs = {p.stem: strict_load(p) for p in written["plan"]}
    assert {d["method"] for d in plan_docs.values()} == set(schemas.schema("plan")["properties"]["method"]["enum"])
    assert plan_docs["already-there"]["metrics"]["ratio_to_geodesic"] is None
    assert plan_docs["refused"]["metrics"]["min_clearance_px"] is None  # not NaN: no path, no clearance
    assert not plan_docs["geo-time-optimal-fails"]["success"] and "crs" in plan_docs["geo-rl"]
    assert "trajectory" in plan_docs["geo-fmm"] and "speed_mps" in plan_docs["geo-fmm"]
    evals = [strict_load(p) for p in written["eval"]]
    assert {e["kind"] for e in evals} == {"single", "formation", "generalist"} and any("sea" in e for e in evals)
    summary = strict_load(runs / "single" / "summary.json")
    assert summary["member"] == 0 and len(summary["members"]) == 2
    assert strict_load(runs / "generalist" / "summary.json")["evals"], "no evaluation during the generalist's run"
    assert any(strict_load(p).get("source", {}).get("provider") == "gshhg" for p in written["map-sidecar"])
    assert len(written["geojson"]) == 2


@pytest.mark.slow
@pytest.mark.skipif(not HAS_RAY, reason="usvnav sweep needs Ray")
def test_a_sweep_file_is_strict_and_matches_its_schema(tmp_path):
    out = tmp_path / "sweep"
    assert cli("sweep", "--scenarios", "fig10d", "--seeds", "0", "--episodes", "2", "--quiet", "--out", out) == 0
    schemas.validate("sweep", strict_load(out / "sweep.json"))
    trial = out / "trials" / "fig10d" / "default" / "seed0"
    for name in ("config", "summary", "policy", "eval"):
        schemas.validate(name, strict_load(trial / f"{name}.json"))


# ------------------------------------------------------------------------------------------- each schema can fail
SWEEP_DOC = {
    "format": "usvnav-sweep-1",
    "config": {"scenarios": ["fig10d"], "seeds": [0, 1], "grid": [["lr", [0.001, 0.003]]], "episodes": 2,
               "budgets": [], "cpus_per_trial": 1, "retries": 3, "checkpoint_every_s": 60.0},
}  # fmt: skip
"""What ``sweep.json`` holds (the sweep itself is written for real by the slow test above)."""

BROKEN: dict[str, tuple[str, tuple[Any, ...], tuple[Any, ...], tuple[Any, ...]]] = {
    # format: (a file of it, a required key, a number, a value to give the wrong type)
    "plan": ("plans/rl.json", ("success",), ("metrics", "path_length_px"), ("steps",)),
    "eval": ("runs/formation/eval.json", ("vessels",), ("metrics", "min_clearance_px"), ("collision",)),
    "config": ("runs/formation/config.json", ("env",), ("env", "speed"), ("seed",)),
    "summary": ("runs/generalist/summary.json", ("evals",), ("evals", 0, "success"), ("solved",)),
    "policy": ("runs/single/policy.json", ("network",), ("speed",), ("episodes",)),
    "population": ("runs/single/population.json", ("wall_s",), ("wall_s",), ("wall_s",)),
    "map-sidecar": ("others/maps/plymouth.json", ("scenario", "start"), ("metres_per_px",), ("transform",)),
    "bench": ("others/bench/results.json", ("summary",), ("missions", 0, "seconds"), ("n",)),
    "sweep": ("", ("config",), ("config", "checkpoint_every_s"), ("config", "seeds")),
    "geojson": ("plans/exported.geojson", ("features",), ("features", 0, "properties", "length_m"), ("type",)),
    "provenance": ("", ("seed",), ("env_steps",), ("training_command",)),
}


def test_every_format_has_its_broken_documents():
    assert set(BROKEN) == set(schemas.FORMATS)


def _document(work: Path, name: str) -> Any:
    if name == "sweep":
        return copy.deepcopy(SWEEP_DOC)
    if name == "provenance":
        return strict_load(Path(str(resources.files("usvnav") / "policies" / "generalist" / "provenance.json")))
    return strict_load(work / BROKEN[name][0])


def _at(doc: Any, keys: tuple[Any, ...]) -> tuple[Any, Any]:
    """The container of the value at ``keys`` and its last key."""
    for k in keys[:-1]:
        doc = doc[k]
    return doc, keys[-1]


def _where(keys: tuple[Any, ...]) -> str:
    """``keys`` as :func:`usvnav.schemas.validate` names a place: ``$.a[0].b``."""
    return "$" + "".join(f"[{k}]" if isinstance(k, int) else f".{k}" for k in keys)


@pytest.mark.parametrize("name", schemas.FORMATS)
def test_every_schema_rejects_broken_documents(work, plans, runs, others, name):
    doc = _document(work, name)
    schemas.validate(name, doc)  # the document itself passes
    _, required, number, typed = BROKEN[name]

    broken = copy.deepcopy(doc)
    parent, key = _at(broken, required)
    del parent[key]
    with pytest.raises(schemas.SchemaError) as caught:
        schemas.validate(name, broken)
    assert str(caught.value) == f"{name}: {_where(required[:-1])}: '{key}' is a required property"

    broken = copy.deepcopy(doc)
    parent, key = _at(broken, number)
    assert isinstance(parent[key], int | float) and not isinstance(parent[key], bool)
    parent[key] = math.nan
    text = json.dumps(broken)  # NaN, as a lenient writer writes it
    with pytest.raises(ValueError, match="NaN"):
        json.loads(text, parse_constant=_refuse)
    with pytest.raises(schemas.SchemaError) as caught:
        schemas.validate(name, json.loads(text))  # what a lenient parser reads: a float NaN
    assert str(caught.value).startswith(f"{name}: {_where(number)}: nan is not of type")

    broken = copy.deepcopy(doc)
    parent, key = _at(broken, typed)
    parent[key] = "a string" if not isinstance(parent[key], str) else 12
    with pytest.raises(schemas.SchemaError) as caught:
        schemas.validate(name, broken)
    assert str(caught.value).startswith(f"{name}: {_where(typed)}: ")


def test_a_formation_of_two_and_a_plan_without_its_methods_metrics_are_refused(work, plans, runs):
    formation = strict_load(work / "runs" / "formation" / "eval.json")
    formation["vessels"] = formation["vessels"][:2]
    with pytest.raises(schemas.SchemaError, match=r"eval: \$.vessels: an array of 2 items is too short"):
        schemas.validate("eval", formation)
    rl = strict_load(work / "plans" / "rl.json")
    del rl["metrics"]["decision_s_per_step"]
    with pytest.raises(schemas.SchemaError, match="'decision_s_per_step' is a required property"):
        schemas.validate("plan", rl)
    geo = strict_load(work / "plans" / "geo-fmm.json")
    del geo["vessels"][0]["lat_lon"]  # a georeferenced route gives every pose's latitude and longitude
    with pytest.raises(schemas.SchemaError, match=r"\$.vessels\[0\]: 'lat_lon' is a required property"):
        schemas.validate("plan", geo)
    there = strict_load(work / "plans" / "already-there.json")
    there["metrics"]["ratio_to_geodesic"] = 1.0  # 0 / 0: undefined, null
    with pytest.raises(schemas.SchemaError, match="ratio_to_geodesic: 1.0 is not of type 'null'"):
        schemas.validate("plan", there)


# ------------------------------------------------------------------------------------------------ the module itself
def test_the_schemas_are_draft_2020_12_and_shipped_as_package_data():
    import jsonschema

    files = sorted(p.name for p in resources.files("usvnav.schemas").iterdir() if p.name.endswith(".json"))
    assert files == sorted(f"{n}.schema.json" for n in schemas.FORMATS)
    for name in schemas.FORMATS:
        doc = schemas.schema(name)
        jsonschema.Draft202012Validator.check_schema(doc)
        assert doc["$schema"] == "https://json-schema.org/draft/2020-12/schema" and doc["$id"].endswith(name)
        assert doc["type"] == "object" and doc["description"]
        assert schemas.schema(name) is not schemas.schema(name)  # a fresh dict each time
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["usvnav"]
    assert all(any(fnmatch.fnmatch(f"schemas/{f}", pattern) for pattern in data) for f in files)
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    assert any(d.startswith("jsonschema") for d in deps)  # usvnav export validates a plan file with it


def test_errors_are_one_line_value_errors_and_unknown_names_are_refused():
    assert issubclass(schemas.SchemaError, ValueError)
    with pytest.raises(schemas.SchemaError) as caught:
        schemas.validate("population", {"wall_s": -1.0})
    assert str(caught.value) == "population: $.wall_s: -1.0 is less than the minimum of 0"
    with pytest.raises(ValueError, match="unknown schema 'plans'; known: plan, eval"):
        schemas.schema("plans")
    with pytest.raises(schemas.SchemaError, match="True is not of type 'number'"):
        schemas.validate("population", {"wall_s": True})  # a bool is no JSON number


def test_importing_the_schemas_is_light_and_validating_without_jsonschema_says_what_to_install():
    code = (
        "import sys; import usvnav; before = set(sys.modules); import usvnav.schemas as s; "
        "s.schema('plan'); new = sorted(m for m in set(sys.modules) - before if not m.startswith('usvnav'));"
        "heavy = [m for m in new if m.split('.')[0] in ('torch', 'numba', 'scipy', 'matplotlib', 'jsonschema')];"
        "assert not heavy, heavy; sys.modules['jsonschema'] = None\n"
        "try:\n    s.validate('population', {'wall_s': 1.0})\nexcept ImportError as e:\n    print(e)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "pip install jsonschema" in r.stdout


def test_the_docs_name_the_schemas():
    text = (ROOT / "docs" / "reference" / "run-directory.md").read_text()
    assert "## Schemas" in text and "usvnav.schemas" in text
    assert all(f"`{name}`" in text for name in schemas.FORMATS)
