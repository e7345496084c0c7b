"""covsim.env.CoverageEnv: PettingZoo's own API and seed tests, and the
numbers behind actions, rewards, episodes and resets."""

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

import covsim
from covsim.env import CoverageEnv
from conftest import SCENES

QUICK = SCENES / "quick.toml"


@pytest.mark.parametrize("controller", ["none", "paper", "residual"])
def test_pettingzoo_parallel_api_test(controller):
    parallel_api_test(CoverageEnv(QUICK, controller=controller), num_cycles=1000)


@pytest.mark.parametrize("controller", ["none", "residual"])
def test_pettingzoo_parallel_seed_test(controller):
    parallel_seed_test(lambda: CoverageEnv(QUICK, controller=controller, t_max=30.0))


def test_api_test_on_a_crowded_scene_with_few_neighbour_slots():
    parallel_api_test(
        CoverageEnv(SCENES / "crowded.toml", controller="none", max_neighbours=2, patch=3),
        num_cycles=200,
    )


def test_the_paper_controller_is_covsim_run_and_rewards_add_up(covsim_bin, tmp_path):
    from conftest import run_cli

    env = CoverageEnv(QUICK, controller="paper", t_max=20.0)
    obs, infos = env.reset(seed=3, options={"perturb": False})
    total = {a: 0.0 for a in env.possible_agents}
    steps = 0
    while env.agents:
        obs, rew, term, trunc, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
        steps += 1
        for a, r in rew.items():
            total[a] += r
    assert steps == 200 and all(trunc.values()) and not any(term.values())
    run_cli(covsim_bin, "run", QUICK, "--out", tmp_path / "r", "--t-max", 20, "--quiet")
    assert np.array_equal(env.sim.field, np.load(tmp_path / "r" / "field.npy"))
    # The team reward telescopes to 1 - E/E0.
    for a in env.possible_agents:
        assert total[a] == pytest.approx(1.0 - env.sim.error_norm, abs=1e-12)
    assert infos["uav_0"]["t"] == 20.0
    # Stepping a finished episode is an error, until the next reset.
    with pytest.raises(ValueError, match="ended"):
        env.step({})
    env.reset(seed=3)
    assert env.agents == env.possible_agents


def test_a_full_episode_terminates_at_full_coverage():
    env = CoverageEnv(QUICK, controller="paper")
    env.reset(seed=0, options={"perturb": False})
    total = 0.0
    while env.agents:
        _, rew, term, trunc, _ = env.step({})
        total += rew["uav_0"]
    assert all(term.values()) and not any(trunc.values())
    assert env.sim.stop_reason == "full_coverage"
    assert total == pytest.approx(1.0, abs=1e-9)


def test_actions_are_scaled_body_velocities_and_effort_is_charged():
    env = CoverageEnv(QUICK, controller="none", effort_weight=0.01)
    env.reset(options={"perturb": False})
    p0 = env.sim.agents["position"].copy()
    vmax = 10.0  # quick.toml's default max_speed
    # uav_0 faces +x, uav_1 faces -x (yaw 180): both fly body +x at half speed.
    act = np.array([0.5, 0.0, 0.0, 0.0, 0.0], dtype=np.float32)
    obs, rew, *_ = env.step({"uav_0": act, "uav_1": act})
    dp = env.sim.agents["position"] - p0
    assert dp[0] == pytest.approx([0.5, 0.0, 0.0], abs=1e-12)
    assert dp[1] == pytest.approx([-0.5, 0.0, 0.0], abs=1e-12)
    effort = 0.5 * vmax * 0.1
    team = rew["uav_0"] + 0.01 * effort
    assert team > 0
    assert rew["uav_1"] == pytest.approx(team - 0.01 * effort, abs=1e-15)
    # Speeds above the cap are scaled back: |(u, v, w)| <= max_speed.
    env.step({"uav_0": np.ones(5, dtype=np.float32), "uav_1": -np.ones(5, dtype=np.float32)})
    c = env.last_commands
    assert np.linalg.norm(c[:, :3], axis=1) == pytest.approx([vmax, vmax])
    assert c[0, 4:] == pytest.approx([1.0, 1.0]) and c[1, 4:] == pytest.approx([-1.0, -1.0])
    # A zero action is a zero command; a malformed one is an error.
    env.step({a: np.zeros(5) for a in env.agents})
    assert np.all(env.last_commands == 0.0)
    with pytest.raises(ValueError, match="uav_1"):
        env.step({"uav_0": np.zeros(5), "uav_1": [np.nan] * 5})


def test_residual_adds_the_action_to_the_paper_command():
    a = CoverageEnv(QUICK, controller="residual")
    b = CoverageEnv(QUICK, controller="paper")
    a.reset(options={"perturb": False})
    b.reset(options={"perturb": False})
    zero = {u: np.zeros(5, dtype=np.float32) for u in a.possible_agents}
    for _ in range(20):
        a.step(zero)
        b.step(zero)
    assert np.array_equal(a.sim.field, b.sim.field)  # a zero residual is the paper
    paper = a.sim.agents["command"].copy()  # the paper's, decided for this step
    a.step({"uav_0": np.array([0, 0, 0.125, 0, -0.5], dtype=np.float32), "uav_1": np.zeros(5)})
    want = paper.copy()
    want[0, 2] += 0.125 * 10.0  # w + max_speed / 8
    want[0, 5] += -0.5 * 1.0  # s - 0.5 max_rate
    want[0, 3:] = np.clip(want[0, 3:], -1.0, 1.0)
    assert a.last_commands[1] == pytest.approx(paper[1], abs=0)
    assert a.last_commands[0] == pytest.approx(want[0], rel=1e-12)


def test_observations_have_the_documented_layout():
    env = CoverageEnv(QUICK, controller="none", patch=3, max_steps=400)
    obs, _ = env.reset(options={"perturb": False})
    sl = env.obs_slices
    assert list(sl) == ["position", "attitude", "mode", "terms", "time", "neighbours", "patch"]
    o0 = obs["uav_0"]
    assert o0.dtype == np.float32 and o0.shape == env.observation_space("uav_0").shape
    assert o0[sl["position"]] == pytest.approx([12 / 40, 20 / 40, 10 / 20])
    # uav_0: yaw 0; uav_1: yaw 180 degrees (sin, cos of roll, pitch, yaw).
    assert o0[sl["attitude"]] == pytest.approx([0, 1, 0, 1, 0, 1])
    assert obs["uav_1"][sl["attitude"]] == pytest.approx([0, 1, 0, 1, 0, -1], abs=1e-7)
    assert list(o0[sl["mode"]]) == [1, 0, 0, 0]  # local
    raw = env.sim.local_terms()
    assert o0[sl["terms"]] == pytest.approx(np.tanh(raw[0] / env.term_scales[0]).astype(np.float32))
    # At the start, alone in an uncovered field, the scale is the term itself.
    assert abs(o0[sl["terms"]][0]) == pytest.approx(np.tanh(1.0), rel=1e-6)
    assert o0[sl["time"]] == [1.0]
    # The neighbour is 16 m ahead of uav_0 (body +x), beyond R = 6.
    assert list(o0[sl["neighbours"]]) == pytest.approx([16 / 6, 0, 0, 0])
    # uav_1 faces -x: uav_0 is also straight ahead of it.
    assert list(obs["uav_1"][sl["neighbours"]]) == pytest.approx([16 / 6, 0, 0, 0], abs=1e-12)
    assert np.all(o0[sl["patch"]] == 0.0)  # nothing covered yet
    for a in env.possible_agents:
        assert env.observation_space(a).contains(obs[a])
    for _ in range(100):
        obs, *_ = env.step({a: env.action_space(a).sample() for a in env.agents})
    assert obs["uav_0"][sl["time"]] == pytest.approx([0.75])
    assert np.all(np.isfinite(env.observation_space("uav_0").low))
    assert np.all(np.isfinite(env.observation_space("uav_0").high))


def test_reset_perturbs_the_starts_reproducibly():
    env = CoverageEnv(QUICK, position_sigma=1.0, yaw_sigma_deg=10.0)
    base = env.base_scene.to_dict()["agents"]
    env.reset(seed=5)
    p1 = env.sim.agents["position"].copy()
    y1 = env.sim.agents["attitude"][:, 2].copy()
    env.reset(seed=5)
    assert np.array_equal(env.sim.agents["position"], p1)
    env.reset(seed=6)
    assert not np.array_equal(env.sim.agents["position"], p1)
    d = p1 - np.array([a["position"] for a in base])
    assert 0 < np.abs(d).max() < 5.0  # sigma 1 m
    dy = np.degrees(y1) - np.degrees([a["attitude"][2] for a in base])
    dy = (dy + 180) % 360 - 180
    assert 0 < np.abs(dy).max() < 50.0
    # Many draws on a crowded scene: always inside D and out of contact.
    crowded = CoverageEnv(SCENES / "crowded.toml", position_sigma=3.0)
    sc = crowded.base_scene
    lo, hi = np.array(sc.domain_min), np.array(sc.domain_max)
    r = np.array([a["body_radius"] for a in sc.to_dict()["agents"]])
    for seed in range(20):
        crowded.reset(seed=seed)
        p = crowded.sim.agents["position"]
        assert np.all(p >= lo) and np.all(p <= hi)
        gap = np.linalg.norm(p[:, None] - p[None], axis=2) - (r[:, None] + r[None])
        np.fill_diagonal(gap, np.inf)
        assert gap.min() > 0
    # No perturbation: the scene's own starts.
    env.reset(options={"perturb": False})
    assert env.sim.agents["position"].tolist() == [a["position"] for a in base]


def test_render_gives_an_rgb_array():
    env = CoverageEnv(QUICK, render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(5):
        env.step({a: env.action_space(a).sample() for a in env.agents})
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert CoverageEnv(QUICK).render_mode is None


def test_bad_arguments_are_value_errors():
    for kw in (
        {"controller": "pid"},
        {"patch": 0},
        {"effort_weight": -1.0},
        {"t_max": 0.0},
        {"render_mode": "human"},
        {"position_sigma": -1.0},
        {"yaw_sigma_deg": float("nan")},
        {"reward_scale": 0.0},
        {"max_steps": 0},
        {"max_steps": 2.5},
        {"max_neighbours": -1},
        {"backend": "tpu"},
    ):
        with pytest.raises(ValueError):
            CoverageEnv(QUICK, **kw)
    with pytest.raises(covsim.InputError):
        CoverageEnv(SCENES / "missing.toml")


@pytest.mark.parametrize("controller", ["lawnmower", "random", "global_only", "lloyd"])
def test_a_baseline_controller_is_covsim_run_of_that_kind(controller, covsim_bin, tmp_path):
    from conftest import run_cli

    assert controller in covsim.env.CONTROLLERS
    env = CoverageEnv(QUICK, controller=controller, t_max=20.0)
    env.reset(seed=3, options={"perturb": False})
    while env.agents:
        env.step({})  # actions are not needed, and ignored
    assert env.sim.agents["mode"].shape[0] == len(env.possible_agents)
    scene = tmp_path / "quick.toml"
    scene.write_text(QUICK.read_text() + f'\n[controller]\nkind = "{controller}"\n')
    run_cli(covsim_bin, "run", scene, "--out", tmp_path / "r", "--t-max", 20, "--quiet", cwd=SCENES)
    assert np.array_equal(env.sim.field, np.load(tmp_path / "r" / "field.npy"))
