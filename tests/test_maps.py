"""Map files, the generator and the named paper maps."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from usvnav.maps import (
    NAMED_MAPS,
    MapError,
    OccupancyGrid,
    Scenario,
    load_map,
    load_npy,
    load_png,
    named_map,
    random_map,
    save_npy,
    save_png,
)
from usvnav.maps.generate import SAFETY_MARGIN_PX, blob_mask, check_scenario
from usvnav.maps.geometry import reachable_mask


def asymmetric_grid():
    occ = np.zeros((6, 8), bool)
    occ[0, 0] = True  # south-west corner cell
    occ[5, 7] = True  # north-east corner cell
    occ[2, 3] = True
    return OccupancyGrid(occ, "asym")


def test_png_is_north_up_and_round_trips(tmp_path):
    g = asymmetric_grid()
    save_png(g, tmp_path / "a.png")
    pixels = np.asarray(Image.open(tmp_path / "a.png").convert("L"))
    assert pixels.shape == (6, 8)
    assert pixels[5, 0] == 0  # image bottom-left (row 5) = south-west = black
    assert pixels[0, 7] == 0  # image top-right = north-east
    assert pixels[0, 0] == 255
    back = load_png(tmp_path / "a.png")
    np.testing.assert_array_equal(back.occ, g.occ)


def test_npy_is_south_up_and_round_trips(tmp_path):
    g = asymmetric_grid()
    save_npy(g, tmp_path / "a.npy")
    raw = np.load(tmp_path / "a.npy")
    assert raw.dtype == bool and raw[0, 0] and raw[5, 7]
    np.testing.assert_array_equal(load_npy(tmp_path / "a.npy").occ, g.occ)
    np.testing.assert_array_equal(load_map(tmp_path / "a.npy").occ, g.occ)


def test_sidecar_is_read_beside_png(tmp_path):
    g = asymmetric_grid()
    save_png(g, tmp_path / "h.png")
    meta = {
        "crs": "EPSG:32630",
        "transform": [5.0, 0.0, 600000.0, 0.0, -5.0, 5630000.0],
        "metres_per_px": 5.0,
        "bbox": {"lat_min": 50.7, "lat_max": 50.8, "lon_min": -1.2, "lon_max": -1.0},
        "source": {"dataset": "test"},
        "scenario": {"start": [1.5, 4.5, 0.0], "goal": [6.5, 1.5], "goal_half": 1.0},
    }
    (tmp_path / "h.json").write_text(json.dumps(meta))
    back = load_png(tmp_path / "h.png")
    assert back.metres_per_px == 5.0
    assert back.scenario == Scenario((1.5, 4.5, 0.0), (6.5, 1.5), 1.0)
    assert back.georef is not None and back.georef["crs"] == "EPSG:32630"


@pytest.mark.parametrize(
    "writer, needle",
    [
        (lambda p: None, "not found"),
        (lambda p: p.write_bytes(b"\x89PNG\r\n\x1a\n garbage"), "not a readable image"),
        (lambda p: Image.fromarray(np.full((10, 10), 128, np.uint8)).save(p), "not binary"),
        (lambda p: Image.fromarray(np.zeros((10, 10), np.uint8)).save(p), "all land"),
        (lambda p: Image.fromarray(np.zeros((10, 10, 4), np.uint8), mode="RGBA").save(p), "transparent"),
        (lambda p: Image.fromarray(np.full((1, 10), 255, np.uint8)).save(p), "outside 2.."),
    ],
)
def test_bad_png_gives_one_clear_error(tmp_path, writer, needle):
    p = tmp_path / "bad.png"
    writer(p)
    with pytest.raises(MapError) as exc:
        load_png(p)
    assert needle in str(exc.value) and "\n" not in str(exc.value)


@pytest.mark.parametrize(
    "array, needle",
    [
        (np.zeros((3, 4, 2), bool), "2-D"),
        (np.full((4, 4), 2), "0/1"),
        (np.ones((4, 4), bool), "all land"),
        (np.array([["a", "b"], ["c", "d"]]), "dtype"),
    ],
)
def test_bad_npy_gives_one_clear_error(tmp_path, array, needle):
    p = tmp_path / "bad.npy"
    np.save(p, array)
    with pytest.raises(MapError, match=needle):
        load_npy(p)


def test_truncated_and_pickled_npy_are_refused(tmp_path):
    p = tmp_path / "t.npy"
    np.save(p, np.zeros((50, 50), bool))
    p.write_bytes(p.read_bytes()[:100])
    with pytest.raises(MapError, match="not a readable"):
        load_npy(p)
    q = tmp_path / "o.npy"
    np.save(q, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(MapError):
        load_npy(q)


def test_unknown_map_name():
    with pytest.raises(MapError, match="unknown map"):
        load_map("atlantis")


@pytest.mark.parametrize("name", list(NAMED_MAPS))
def test_named_maps_are_paper_sized_and_reachable_with_margin(name):
    g = named_map(name)
    assert g.occ.shape == (500, 500)
    s = g.scenario
    assert s is not None
    assert s.start[0] < 100 and s.start[1] > 400  # top-left
    assert s.goal[0] > 400 and s.goal[1] < 100  # bottom-right
    check_scenario(g, s, margin=SAFETY_MARGIN_PX)


def test_named_map_obstacle_counts():
    from scipy import ndimage

    counts = {n: ndimage.label(named_map(n).occ)[1] for n in ("simple", "intermediate", "complex")}
    assert counts == {"simple": 1, "intermediate": 3, "complex": 5}
    assert ndimage.label(named_map("dense").occ)[1] >= 10


def test_blobs_are_irregular_not_circles_or_boxes():
    rng = np.random.default_rng(0)
    m = blob_mask(300, 300, 150, 150, 80, rng)
    yy, xx = np.nonzero(m)
    r = np.hypot(xx + 0.5 - 150, yy + 0.5 - 150)
    # Boundary distance varies a lot with bearing (a circle would be constant).
    edge = m & ~np.pad(m, 1)[2:, 1:-1] | m & ~np.pad(m, 1)[:-2, 1:-1]
    ey, ex = np.nonzero(edge)
    er = np.hypot(ex + 0.5 - 150, ey + 0.5 - 150)
    assert er.max() / er.min() > 1.3
    # Not a box: fills well below its bounding rectangle.
    box = (xx.max() - xx.min() + 1) * (yy.max() - yy.min() + 1)
    assert m.sum() / box < 0.9
    assert r.size > 0


def test_generator_is_seeded_and_checks_reachability():
    a = random_map(6, seed=3)
    b = random_map(6, seed=3)
    c = random_map(6, seed=4)
    np.testing.assert_array_equal(a.occ, b.occ)
    assert not np.array_equal(a.occ, c.occ)
    # Any size works.
    small = random_map(3, seed=1, size=200)
    assert small.occ.shape == (200, 200)


def test_generator_refuses_an_unreachable_map():
    # Huge blobs everywhere: sooner or later the goal is cut off, and that must be an error.
    with pytest.raises(MapError, match="unreachable|within"):
        for seed in range(20):
            random_map(40, seed=seed, radius_range=(60, 90))


def test_reachable_labels():
    occ = np.zeros((20, 20), bool)
    occ[:, 10] = True
    labels, nav = reachable_mask(occ)
    assert labels[0, 0] != labels[0, 19]
