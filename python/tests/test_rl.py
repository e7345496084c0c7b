"""What RL libraries need of covsim: pickling, forked processes, the batched
environment (bit for bit the single one, automatic reset), the
stable-baselines3 adapter, SuperSuit and TorchRL, and refusals of bad input."""

import os
import pickle
import signal
import time
import warnings

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import covsim
from covsim.env import CoverageEnv, CoverageVecEnv
from conftest import SCENES, need

QUICK = SCENES / "quick.toml"


def _stack(obs, env):
    return np.stack([obs[a] for a in env.possible_agents])


# -- pickling -------------------------------------------------------------


def test_scenes_and_simulations_pickle_and_the_copy_steps_on_identically():
    scene = covsim.Scene.from_file(QUICK).with_overrides({"planner.u_max": 1.5})
    assert pickle.loads(pickle.dumps(scene)) == scene
    sim = covsim.Simulation(scene, backend="cpu", record_every=0.5)
    sim.step(120)
    sim.decide()
    cmd = np.full((2, 6), np.nan)
    cmd[1] = [1.0, 0.5, -0.25, 0.0, 0.1, -0.1]  # an external command, kept by the copy
    sim.override_commands(cmd)
    copy = pickle.loads(pickle.dumps(sim))
    assert copy.decided and copy.t == sim.t and copy.scene == sim.scene
    assert np.array_equal(copy.agents["command"], sim.agents["command"])
    for s in (sim, copy):
        s.advance()
        s.step(300)
    assert np.array_equal(copy.field, sim.field)
    for k in ("position", "attitude", "effort", "e_hat"):
        assert np.array_equal(copy.agents[k], sim.agents[k])
    m, mc = sim.metrics(), copy.metrics()
    for k in m:
        assert np.array_equal(m[k], mc[k]), k
    a, b = sim.summary(), copy.summary()
    a.pop("wall_seconds"), b.pop("wall_seconds")
    assert a == b


@pytest.mark.parametrize("controller", ["none", "residual"])
def test_environments_pickle_and_the_copies_behave_identically(controller):
    env = CoverageEnv(QUICK, controller=controller, max_steps=300)
    env.reset(seed=4)
    rng = np.random.default_rng(0)
    for _ in range(40):
        env.step({a: rng.uniform(-1, 1, 5) for a in env.agents})
    copy = pickle.loads(pickle.dumps(env))
    vec = CoverageVecEnv(QUICK, num_envs=2, controller=controller, max_steps=50, seed=1)
    vec.reset()
    vcopy = pickle.loads(pickle.dumps(vec))
    for _ in range(120):
        act = {a: rng.uniform(-1, 1, 5) for a in env.agents}
        o1, r1, *_ = env.step(act)
        o2, r2, *_ = copy.step(act)
        assert all(np.array_equal(o1[a], o2[a]) for a in env.agents) and r1 == r2
        va = rng.uniform(-1, 1, (2, 2, 5))
        v1, v2 = vec.step(va), vcopy.step(va)  # through automatic resets (50 steps)
        for x, y in zip(v1[:4], v2[:4]):
            assert np.array_equal(x, y)
    assert np.array_equal(env.state(), copy.state())
    assert vec._core.seeds == vcopy._core.seeds


# -- processes ------------------------------------------------------------


def _wait(pid, limit=120.0):
    """The exit status of child `pid`, killing it after `limit` seconds."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < limit:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return os.waitstatus_to_exitcode(status)
        time.sleep(0.05)
    os.kill(pid, signal.SIGKILL)
    os.waitpid(pid, 0)
    return "hung"


@pytest.mark.parametrize("lanes", ["0", "1"])
def test_a_process_forked_after_1000_steps_can_step_covsim(lanes, monkeypatch):
    monkeypatch.setenv("COVSIM_LANES", lanes)  # "1": the per-core pools are rebuilt too
    sim = covsim.Simulation(SCENES / "paper-control.toml", backend="cpu")
    sim.step(1000)  # the thread pool has long started
    env = CoverageVecEnv(QUICK, num_envs=2, controller="residual", max_steps=100, seed=0)
    env.reset()
    env.step(np.zeros((2, 2, 5)))
    want = sim.t + 20 * sim.scene.dt
    pid = os.fork()
    if pid == 0:  # the child: step both, then leave without Python's clean-up
        code = 1
        try:
            sim.step(20)
            for _ in range(30):
                env.step(np.zeros((2, 2, 5)))
            code = 0 if abs(sim.t - want) < 1e-9 else 2
        finally:
            os._exit(code)
    assert _wait(pid) == 0
    sim.step(5)  # and the parent goes on
    assert sim.steps == 1005


def test_supersuit_with_two_processes_matches_one():
    ss = need("supersuit")
    covsim.Simulation(QUICK).step(300)  # the parent has stepped covsim before forking

    def first_obs(cpus):
        env = CoverageEnv(QUICK, controller="residual", max_steps=100)
        venv = ss.concat_vec_envs_v1(
            ss.pettingzoo_env_to_vec_env_v1(env), 2, num_cpus=cpus, base_class="stable_baselines3"
        )
        # SuperSuit's SB3 wrapper cannot seed (its ConcatVecEnv has no seed()):
        # seed the vector env under it, copy i with 11 + i.
        obs, _ = venv.venv.reset(seed=11)
        steps = [venv.step(np.zeros((4, 5), dtype=np.float32))[0] for _ in range(3)]
        venv.close()
        return obs, steps

    o1, s1 = first_obs(1)
    o2, s2 = first_obs(2)
    assert o1.shape == (4, CoverageEnv(QUICK).observation_space("uav_0").shape[0])
    assert np.array_equal(o1, o2)
    assert not np.array_equal(o1[:2], o1[2:])  # the two copies are seeded apart
    for a, b in zip(s1, s2):
        assert np.array_equal(a, b)


# -- the batched environment ------------------------------------------------


@pytest.mark.parametrize("controller,lanes", [("none", "0"), ("residual", "0"), ("paper", "0"), ("residual", "1")])
def test_sub_environment_b_is_the_single_environment_seeded_s_plus_b(controller, lanes, monkeypatch):
    monkeypatch.setenv("COVSIM_LANES", lanes)  # "1": each core steps a run of the sub-environments
    b_n, seed, steps = 3, 20, 60
    vec = CoverageVecEnv(QUICK, num_envs=b_n, controller=controller, max_steps=steps, seed=seed)
    singles = [CoverageEnv(QUICK, controller=controller, max_steps=steps) for _ in range(b_n)]
    obs = vec.reset()
    for b, env in enumerate(singles):
        o, _ = env.reset(seed=seed + b)
        assert np.array_equal(obs[b], _stack(o, env))
    rng = np.random.default_rng(1)
    ended = 0
    for k in range(2 * steps + 7):  # two automatic resets of every sub-environment
        act = rng.uniform(-1.2, 1.2, (b_n, 2, 5))
        obs, rew, term, trunc, info = vec.step(act)
        for b, env in enumerate(singles):
            o, r, te, tr, inf = env.step({a: act[b, i] for i, a in enumerate(env.possible_agents)})
            assert np.array_equal(rew[b], [r[a] for a in env.possible_agents])
            assert term[b] == te["uav_0"] and trunc[b] == tr["uav_0"]
            assert info["t"][b] == inf["uav_0"]["t"]
            assert np.array_equal(env.last_commands, info["command"][b])
            if te["uav_0"] or tr["uav_0"]:
                ended += 1
                assert np.array_equal(info["final_obs"][b], _stack(o, env))
                o, _ = env.reset()  # the next episode of the same seed
            assert np.array_equal(obs[b], _stack(o, env)), (k, b)
            if k % 20 == 0:
                assert np.array_equal(vec.sims[b].field, env.sim.field)
    assert ended == 2 * b_n
    assert [s for s in vec._core.seeds] == [(seed + b, 3) for b in range(b_n)]


def test_automatic_reset_restarts_only_the_finished_sub_environments():
    vec = CoverageVecEnv(QUICK, num_envs=3, controller="paper", seed=3)
    vec.reset()
    sims = vec.sims
    zero = np.zeros((3, 2, 5))
    while True:
        obs, rew, term, trunc, info = vec.step(zero)
        if term.any():
            break
    assert not trunc.any()
    done = np.flatnonzero(term)
    live = np.flatnonzero(~term)
    assert len(live) > 0, "every perturbed start ended at the same step"
    for b in done:
        assert vec.sims[b] is not sims[b] and vec.sims[b].t == 0.0
        assert info["error_norm"][b] <= vec.base_scene.to_dict()["time"]["stop_error"]
        assert obs[b, 0, vec.obs_slices["time"]] == 1.0
        assert not np.array_equal(info["final_obs"][b], obs[b])
    for b in live:
        assert vec.sims[b] is sims[b] and vec.sims[b].t == info["t"][b] > 0
        assert np.all(info["final_obs"][b] == 0)
    # The episode's rewards of a terminated sub-environment added up to 1 - E/E0.
    s = vec.state()
    assert s.shape == (3,) + vec.state_space.shape
    assert np.all(s >= vec.state_space.low) and np.all(s <= vec.state_space.high)


def test_the_global_state_has_the_documented_parts():
    env = CoverageEnv(QUICK, controller="paper", max_steps=500)
    env.reset(seed=0)
    s0 = env.state()
    assert env.state_space.contains(s0)
    cov = env.state_slices["coverage"]
    assert np.all(s0[cov] == 0.0)
    for _ in range(300):
        env.step({})
    s = env.state()
    assert env.state_space.contains(s)
    assert s[cov].max() > 0.5 and s[env.state_slices["time"]] == pytest.approx(0.4)
    # The agents' parts are their observations' first parts.
    o = env.step({})[0]
    s = env.state()
    w = env.obs_slices["time"].start
    assert np.array_equal(s[:w], o["uav_0"][:w]) and np.array_equal(s[w : 2 * w], o["uav_1"][:w])


def test_api_test_passes_without_warnings():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parallel_api_test(CoverageEnv(QUICK, controller="none", max_steps=200), num_cycles=300)
    assert not [w for w in caught if "bound" in str(w.message).lower()], [str(w.message) for w in caught]


def test_rewards_scale_and_episodes_count_steps():
    a = CoverageEnv(QUICK, controller="paper", max_steps=50)
    b = CoverageEnv(QUICK, controller="paper", max_steps=50, reward_scale=100.0)
    a.reset(seed=2)
    b.reset(seed=2)
    ra = rb = 0.0
    n = 0
    while a.agents:
        ra += a.step({})[1]["uav_0"]
        _, r, _, tr, _ = b.step({})
        rb += r["uav_0"]
        n += 1
    assert n == 50 and tr["uav_0"] and a.sim.t == pytest.approx(5.0)
    assert rb == pytest.approx(100.0 * ra, rel=1e-12)
    assert ra == pytest.approx(1.0 - a.sim.error_norm, abs=1e-12)


# -- adapters ---------------------------------------------------------------


def test_the_sb3_adapter_passes_sb3s_vecenv_checks_and_trains():
    sb3 = need("stable_baselines3")
    from stable_baselines3.common.vec_env import VecCheckNan, VecMonitor

    vec = CoverageVecEnv(QUICK, num_envs=2, controller="residual", max_steps=40, seed=0)
    venv = vec.to_sb3()
    assert venv.num_envs == 4 and venv.observation_space == vec.single_observation_space
    checked = VecMonitor(VecCheckNan(venv, raise_exception=True, check_inf=True))
    obs = checked.reset()
    assert obs.shape == (4,) + vec.single_observation_space.shape and obs.dtype == np.float32
    seen_end = False
    for k in range(45):
        obs, rew, dones, infos = checked.step(np.stack([venv.action_space.sample() for _ in range(4)]))
        assert rew.dtype == np.float32 and rew.shape == (4,) and dones.shape == (4,)
        if dones.any():
            seen_end = True
            assert k == 39 and dones.all()
            for i in infos:
                assert i["TimeLimit.truncated"] and i["terminal_observation"].shape == obs.shape[1:]
                assert "episode" in i  # VecMonitor's
    assert seen_end
    model = sb3.PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(256)
    act, _ = model.predict(obs, deterministic=True)
    assert act.shape == (4, 5)


def test_torchrl_wraps_the_environment_and_its_specs_check():
    need("torchrl")
    from torchrl.envs import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    env = PettingZooWrapper(
        env=CoverageEnv(QUICK, controller="residual", max_steps=30), use_mask=False, return_state=True
    )
    check_env_specs(env)
    roll = env.rollout(70, break_when_any_done=False)  # through two automatic resets
    assert roll.batch_size[0] == 70
    from covsim.torchrl import CoverageTorchEnv

    tenv = CoverageTorchEnv(CoverageVecEnv(QUICK, num_envs=3, controller="residual", max_steps=30, seed=0))
    check_env_specs(tenv)
    r = tenv.rollout(40, break_when_any_done=False)
    assert r.batch_size == (3, 40)
    assert r["next", "agents", "reward"].shape == (3, 40, 2, 1)


# -- bad input ------------------------------------------------------------


def test_bad_input_raises_value_errors_naming_the_argument():
    for kw, name in (
        ({"num_envs": 0}, "num_envs"),
        ({"num_envs": -2}, "num_envs"),
        ({"controller": "pid"}, "controller"),
        ({"controller": "lawnmower2"}, "controller"),
        ({"backend": "tpu"}, "backend"),
        ({"patch": 17}, "patch"),
        ({"max_steps": 0}, "max_steps"),
        ({"reward_scale": float("inf")}, "reward_scale"),
    ):
        with pytest.raises(ValueError, match=name):
            CoverageVecEnv(QUICK, **kw)
    vec = CoverageVecEnv(QUICK, num_envs=2, seed=0, max_steps=30)
    with pytest.raises(RuntimeError):
        vec.step(np.zeros((2, 2, 5)))
    vec.reset()
    t = [s.t for s in vec.sims]
    for bad in (np.zeros((2, 2, 4)), np.zeros((2, 5)), [[1, 2]], "fly"):
        with pytest.raises(ValueError, match="actions"):
            vec.step(bad)
    for v in (np.nan, np.inf, -np.inf):
        a = np.zeros((2, 2, 5))
        a[1, 1, 3] = v
        with pytest.raises(ValueError, match="environment 1, uav_1"):
            vec.step(a)
    assert [s.t for s in vec.sims] == t  # nothing reached the simulations

    env = CoverageEnv(QUICK, controller="none", max_steps=5)
    env.reset(seed=0)
    good = {a: np.zeros(5) for a in env.possible_agents}
    for bad, what in (
        ({"uav_0": np.zeros(5)}, "uav_1"),  # a missing agent
        ({**good, "uav_7": np.zeros(5)}, "uav_7"),  # an unknown key
        ({**good, "bogus": 1}, "bogus"),
        (np.zeros((2, 5)), "dict"),  # an array in place of the dict
        ({**good, "uav_0": np.zeros(4)}, "uav_0"),
        ({**good, "uav_1": [0, 0, np.inf, 0, 0]}, "uav_1"),
        ({**good, "uav_1": "fast"}, "uav_1"),
    ):
        with pytest.raises(ValueError, match=what):
            env.step(bad)
    assert env.sim.t == 0.0
    for _ in range(5):
        env.step(good)
    with pytest.raises(ValueError, match="ended"):
        env.step(good)


def test_gpu_sub_environments_run_on_one_context_and_follow_the_cpu():
    try:
        gpu = CoverageVecEnv(QUICK, num_envs=3, backend="gpu", controller="residual", max_steps=40, seed=0)
    except covsim.GpuError as e:
        if os.environ.get("COVSIM_REQUIRE_GPU") == "1":
            raise
        pytest.skip(f"no GPU adapter: {e}")
    cpu = CoverageVecEnv(QUICK, num_envs=3, backend="cpu", controller="residual", max_steps=40, seed=0)
    og, oc = gpu.reset(), cpu.reset()
    assert {s.backend for s in gpu.sims} == {"gpu"} and len({s.adapter for s in gpu.sims}) == 1
    assert np.abs(og - oc).max() < 1e-6
    zero = np.zeros((3, 2, 5))
    for _ in range(5):  # the GPU's f32 terms drift from the CPU's over longer runs
        og, rg, *_ = gpu.step(zero)
        oc, rc, *_ = cpu.step(zero)
    assert np.abs(og - oc).max() < 1e-4 and np.allclose(rg, rc, rtol=1e-4, atol=1e-9)


def _gpu_or_skip(make):
    try:
        return make()
    except covsim.GpuError as e:
        if os.environ.get("COVSIM_REQUIRE_GPU") == "1":
            raise
        pytest.skip(f"no GPU adapter: {e}")


def test_gpu_sub_environments_are_batched_and_equal_their_solo_gpu_runs():
    """With backend="gpu", the B sub-environments are members of one batch:
    each step's queries of all of them go into the same submissions (as
    many as the busiest sub-environment needs alone, not B times that), and
    sub-environment b gives the bits of a CoverageEnv seeded s + b on its
    own GPU field, through an automatic reset."""
    b_n, seed, steps = 4, 10, 12
    vec = _gpu_or_skip(lambda: CoverageVecEnv(QUICK, num_envs=b_n, backend="gpu", controller="residual",
                                              max_steps=steps, seed=seed))
    singles = [CoverageEnv(QUICK, backend="gpu", controller="residual", max_steps=steps) for _ in range(b_n)]
    obs = vec.reset()
    for b, env in enumerate(singles):
        o, _ = env.reset(seed=seed + b)
        assert np.array_equal(obs[b], _stack(o, env))
    rng = np.random.default_rng(2)
    per_step = []
    for k in range(steps + 5):  # one automatic reset of every sub-environment
        act = rng.uniform(-1, 1, (b_n, 2, 5))
        s0 = vec._core.gpu_submissions
        alone0 = [env._core.gpu_submissions for env in singles]
        obs, rew, term, trunc, info = vec.step(act)
        used = vec._core.gpu_submissions - s0
        for b, env in enumerate(singles):
            o, r, te, tr, inf = env.step({a: act[b, i] for i, a in enumerate(env.possible_agents)})
            assert np.array_equal(rew[b], [r[a] for a in env.possible_agents]), (k, b)
            assert term[b] == te["uav_0"] and trunc[b] == tr["uav_0"]
            if te["uav_0"] or tr["uav_0"]:
                assert np.array_equal(info["final_obs"][b], _stack(o, env))
                o, _ = env.reset()
            assert np.array_equal(obs[b], _stack(o, env)), (k, b)
        alone = [env._core.gpu_submissions - a0 for env, a0 in zip(singles, alone0)]
        per_step.append((used, alone))
        if not (term.any() or trunc.any()):
            # One round per query of the busiest sub-environment.
            assert used <= max(alone), (k, used, alone)
    assert np.array_equal(vec.sims[1].field, singles[1].sim.field)
    print("submissions per step, batched vs each alone:", per_step)
    plain = [u for (u, _), k in zip(per_step, range(len(per_step))) if k != steps - 1]
    assert sum(plain) < sum(sum(a) for (_, a), k in zip(per_step, range(len(per_step))) if k != steps - 1)


@pytest.mark.parametrize("controller", sorted(set(covsim.env.CONTROLLERS) - {"none", "residual", "paper"}))
def test_the_batched_environment_flies_every_baseline_controller(controller):
    """Each baseline kind runs in CoverageVecEnv, ignoring actions, and
    sub-environment b is the single environment seeded s + b."""
    vec = CoverageVecEnv(QUICK, num_envs=2, controller=controller, max_steps=30, seed=5)
    single = CoverageEnv(QUICK, controller=controller, max_steps=30)
    assert vec.controller == controller
    obs = vec.reset()
    o, _ = single.reset(seed=6)
    assert np.array_equal(obs[1], _stack(o, single))
    rng = np.random.default_rng(0)
    for _ in range(20):
        obs, *_ = vec.step(rng.uniform(-1, 1, (2, 2, 5)))  # ignored
        o, *_ = single.step({})
    assert np.array_equal(obs[1], _stack(o, single))


def test_an_unknown_controller_is_a_value_error_naming_the_kinds():
    for make in (lambda: CoverageEnv(QUICK, controller="lawn_mower"),
                 lambda: CoverageVecEnv(QUICK, num_envs=2, controller="lawn_mower")):
        with pytest.raises(ValueError, match="controller") as e:
            make()
        for kind in covsim.env.CONTROLLERS:
            assert kind in str(e.value)
