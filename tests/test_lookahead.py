"""The lookahead of ``plan rl`` (the rollout algorithm over the shipped generalist) and the branches it simulates on,
and the bench's guarantee that no mission starts doomed."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from usvnav.envs.generalist import GeneralistCore, sailable
from usvnav.experiments.bench import START_LOOKAHEAD, missions
from usvnav.maps import load_map, named_map
from usvnav.maps.geometry import CollisionRaster
from usvnav.maps.grid import Scenario
from usvnav.maps.missions import mission_pool
from usvnav.planners.rl import plan_missions
from usvnav.training.runs import load_generalist

CREEK = Scenario((263.3692863060944, 134.09329210875143, 1.7524579058067822), (462.5, 254.5), 10.0)
"""A Falmouth mission the shipped policy loses (bench harbours, mission set 0)."""


@pytest.fixture(scope="module")
def shipped():
    policy = load_generalist(None)
    return policy, policy.config


def test_a_branch_steps_as_its_envs_would_and_leaves_them_alone(shipped):
    _, cfg = shipped
    grid = named_map("complex")
    scs = missions(grid, 4, seed=5, speed=30.0)
    core = GeneralistCore([grid], 4, cfg.env, autoreset=False, pool=mission_pool(grid, scs))
    core.set_missions(np.arange(4), np.array([s.start for s in scs]), np.full(4, 30.0))
    before = {k: np.array(v) for k, v in core.state_arrays().items()}
    rows = np.array([2, 2, 0, 3])
    sim = core.branch(rows)
    np.testing.assert_array_equal(sim.mask, core.mask[rows])
    actions = np.array([0, 12, 6, 4])
    out = sim.step(actions)
    for k, v in core.state_arrays().items():  # the episodes did not move
        np.testing.assert_array_equal(v, before[k], err_msg=k)
    for i_sim, (env, a) in enumerate(zip(rows, actions)):
        one = GeneralistCore([grid], 4, cfg.env, autoreset=False, pool=mission_pool(grid, scs))
        one.set_missions(np.arange(4), np.array([s.start for s in scs]), np.full(4, 30.0))
        acts = np.full(4, 6)  # the others sail straight on
        acts[env] = a
        got = one.step(acts)
        np.testing.assert_array_equal(out.obs[i_sim], got.obs[env])
        assert out.reward[i_sim] == got.reward[env] and out.collision[i_sim] == got.collision[env]
        assert (sim.x[i_sim], sim.y[i_sim], sim.phi[i_sim]) == (one.x[env], one.y[env], one.phi[env])
        np.testing.assert_array_equal(sim.mask[i_sim], one.mask[env])


def test_a_full_lookahead_never_does_worse_than_the_policy(shipped):
    """With the horizon covering the whole episode, the greedy move's branch is the greedy episode itself, so
    every mission the policy completes the lookahead completes too, in at most as many steps."""
    agent, cfg = shipped
    grid = load_map("falmouth")
    scs = [*missions(grid, 12, seed=3003, speed=20.0), CREEK]
    greedy, _ = plan_missions(agent, cfg, grid, scs, 20.0)
    full, _ = plan_missions(agent, cfg, grid, scs, 20.0, lookahead=cfg.env.max_steps)
    assert not (greedy.success & ~full.success).any()
    both = greedy.success & full.success
    assert (full.steps[both] <= greedy.steps[both]).all()
    assert full.success[-1] and not greedy.success[-1] and not full.collision.any()


def test_the_lookahead_backs_out_of_a_creek_the_policy_sails_into(shipped):
    """Falmouth, the bench's harbour mission set 0: from the channel west of the island with the bow north, the
    policy follows the open water north-east into a creek and hits its end; the geodesic runs south round the
    island. Thirty steps ahead the lookahead sees the dead end and turns."""
    agent, cfg = shipped
    grid = load_map("falmouth")
    greedy, _ = plan_missions(agent, cfg, grid, [CREEK], 20.0)
    ahead, _ = plan_missions(agent, cfg, grid, [CREEK], 20.0, lookahead=30)
    assert greedy.collision[0] and not greedy.success[0]
    assert ahead.success[0] and not ahead.collision[0]


def test_no_bench_mission_starts_doomed_even_where_the_first_headings_are():
    """Falmouth's creeks are narrower than a turn at 20 px: some first draws face a dead end with every sequence
    of 12 moves hitting land. The bench redraws them (heading, then the whole mission)."""
    grid = load_map("falmouth")
    scs = missions(grid, 40, seed=2003, speed=20.0)
    x, y, phi = np.array([s.start for s in scs]).T
    raster = CollisionRaster.build(grid, 0)
    assert START_LOOKAHEAD == 12
    assert sailable(raster, x, y, phi, np.full(40, 20.0), START_LOOKAHEAD).all()
    assert len(set(scs)) == 40


def test_plan_rl_looks_ahead_by_default_and_says_so(tmp_path):
    from usvnav.maps import load_map

    step_m = str(20 * load_map("falmouth").metres_per_px)  # 20 px; without a margin, as the policy was measured
    argv = [sys.executable, "-m", "usvnav.cli", "plan", "rl", "--map", "falmouth", "--leg-m", step_m, "--clearance-m",
            "0", "--start", "263.37", "134.09", "100.41", "--goal", "462.5", "254.5"]  # fmt: skip
    runs = {}
    for extra in ([], ["--lookahead", "0"]):
        out = tmp_path / f"plan{len(extra)}.json"
        r = subprocess.run([*argv, *extra, "--json", str(out)], capture_output=True, text=True, timeout=300)
        runs[len(extra)] = (r.returncode, json.loads(out.read_text()))
    assert runs[0][0] == 0 and runs[0][1]["lookahead"] == 30 and runs[0][1]["success"]
    assert runs[2][0] == 1 and runs[2][1]["lookahead"] == 0 and runs[2][1]["collision"]
    r = subprocess.run([*argv, "--lookahead", "-1"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "--lookahead" in r.stderr and len(r.stderr.strip().splitlines()) == 1


DOOMED = {
    "falmouth": [(188.1267549797183, 296.94714066316567, -2.558419421474268),
                 (362.88894356571984, 217.20222558309302, -0.4914961861092011),
                 (320.38000224556697, 176.59112684033664, -0.09162304886052741)],
    "poole": [(282.47975620476336, 148.9908006692384, -1.3114898127847552)],
    "milford-haven": [(235.98223859958674, 302.54072470062135, 0.7298472156288279)],
    "portsmouth": [(316.7127686626762, 436.49488806253703, 0.23986507220639064)],
}  # fmt: skip
"""The six starts of the missions the lookahead lost on the harbour bench's sets 0-2 while it looked 3 moves
ahead (and kept a mission after 16 doomed headings)."""


def test_the_missions_the_lookahead_lost_were_doomed_from_the_start():
    """Every sequence of 12 moves from each of them hits land at 20 px (exact), though five pass 3 moves: no
    vessel turning 60 deg a step sails them, whatever plans it."""
    passed_3 = 0
    for name, starts in DOOMED.items():
        raster = CollisionRaster.build(load_map(name), 0)
        x, y, phi = np.array(starts).T
        v = np.full(len(starts), 20.0)
        assert not sailable(raster, x, y, phi, v, START_LOOKAHEAD).any(), name
        passed_3 += int(sailable(raster, x, y, phi, v, 3).sum())
    assert passed_3 == 5
