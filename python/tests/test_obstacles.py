"""Among obstacles (issue 27 item 8): Simulation's solid and region masks,
and the environment's patch observation marking solid voxels."""

import numpy as np
import pytest

import covsim
from covsim.env import CoverageEnv
from conftest import SCENES

# A 30 x 20 x 12 m box at 1 m voxels, a building (x 12..18, y 6..14, up to
# 8 m) whose 2 m surface layer is the region; one agent 5 m west of it.
BUILDING = """seed = 3
[domain]
min = [0.0, 0.0, 0.0]
max = [30.0, 20.0, 12.0]
[coverage]
region = "surface"
surface_depth = 2.0
[time]
t_max = 20.0
[planner]
subdomain = 2.0
orientation_grid = [5, 12]
[agent_defaults]
range = 8.0
body_radius = 1.0
[[agents]]
position = [7.0, 10.0, 6.0]
[[obstacles]]
box = { min = [12.0, 6.0, 0.0], max = [18.0, 14.0, 8.0] }
"""


@pytest.fixture
def building(tmp_path):
    p = tmp_path / "building.toml"
    p.write_text(BUILDING)
    return p


def test_simulation_exposes_solid_and_region_masks(building):
    sim = covsim.Simulation(building)
    solid, region = sim.solid, sim.region
    assert solid.dtype == np.bool_ and region.dtype == np.bool_
    assert solid.shape == region.shape == sim.field.shape == (12, 20, 30)
    expect = np.zeros((12, 20, 30), bool)
    expect[:8, 6:14, 12:18] = True
    assert np.array_equal(solid, expect)
    assert not (solid & region).any()
    # The surface layer: next to a wall, not 3 m away from it.
    assert region[4, 10, 11] and region[4, 10, 16 + 3] and not region[4, 10, 8]
    assert region[9, 10, 15] and not region[11, 10, 15]
    s = sim.summary()
    assert s["solid_voxels"] == solid.sum() == 384
    assert s["outside_region_voxels"] == (~solid & ~region).sum()
    assert not solid.flags.writeable and not region.flags.writeable
    sim.run(t_max=10.0)
    q = sim.field
    assert np.all(q[solid] == 0.0)
    assert q[region].max() > 0.0
    # Without obstacles: nothing solid, everything in the region.
    open_sim = covsim.Simulation(SCENES / "quick.toml")
    assert not open_sim.solid.any() and open_sim.region.all()


def test_patch_observation_marks_solid_voxels(building):
    k = 5
    env = CoverageEnv(building, controller="none", patch=k, max_steps=50)
    obs, _ = env.reset(options={"perturb": False})
    space = env.observation_space("uav_0")
    sl = env.obs_slices["patch"]
    patch = obs["uav_0"][sl]
    assert patch.size == 2 * k**3
    assert np.all(space.low[sl] == 0.0) and np.all(space.high[sl] == 1.0)
    assert space.contains(obs["uav_0"])
    cov, sol = patch[: k**3].reshape(k, k, k), patch[k**3 :].reshape(k, k, k)
    # The agent faces +x, level: body axes are world axes.
    sim = env.sim
    assert np.allclose(sim.agents["attitude"][0], 0.0)
    p = sim.agents["position"][0]
    solid, region = sim.solid, sim.region
    c = (2 * np.arange(k) + 1 - k) / k * 8.0
    seen = zeros = 0
    for a in range(k):
        for b in range(k):
            for d in range(k):
                w = p + np.array([c[a], c[b], c[d]])
                v = np.floor(w).astype(int)
                inside = np.all(v >= 0) and np.all(v < [30, 20, 12])
                if not inside:
                    assert sol[a, b, d] == 1.0 and cov[a, b, d] == 1.0
                    continue
                s = solid[v[2], v[1], v[0]]
                assert sol[a, b, d] == float(s), (a, b, d)
                if s or not region[v[2], v[1], v[0]]:
                    # Nothing to cover there: reads as covered.
                    assert cov[a, b, d] == 1.0
                else:
                    # Uncovered, unless uncoverable (which reads 1 as well).
                    assert cov[a, b, d] in (0.0, 1.0)
                    zeros += int(cov[a, b, d] == 0.0)
                seen += int(s)
    assert seen >= 4, "the patch reaches into the building"
    assert zeros >= 2, "and into its surface layer, uncovered"
    # Stepping keeps the bounds true.
    for _ in range(20):
        obs, *_ = env.step({a: env.action_space(a).sample() for a in env.agents})
        assert space.contains(obs["uav_0"])
    # A scene without obstacles keeps one channel.
    plain = CoverageEnv(SCENES / "quick.toml", controller="none", patch=k, max_steps=5)
    o, _ = plain.reset(options={"perturb": False})
    assert o["uav_0"][plain.obs_slices["patch"]].size == k**3
