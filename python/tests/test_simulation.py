"""A scene stepped from Python is `covsim run` of the same scene, bit for bit."""

import csv
import json
import threading
import time

import numpy as np
import pytest

import covsim
from conftest import ROOT, SCENES, run_cli


def cli_run(exe, tmp_path, scene, t_max, *extra):
    out = tmp_path / "run"
    run_cli(exe, "run", scene, "--out", out, "--t-max", t_max, "--quiet", *extra)
    return out


def test_python_run_equals_covsim_run_bit_for_bit(covsim_bin, tmp_path):
    scene = "scenes/quick.toml"
    out = cli_run(covsim_bin, tmp_path, scene, 30)
    sim = covsim.Simulation(covsim.Scene.from_file(scene))
    # Stepped in three pieces, as a notebook would.
    assert sim.step(100) is None
    assert sim.t == pytest.approx(10.0)
    assert sim.run(t_max=20) == "t_max"
    assert sim.run(t_max=30) == "t_max"
    assert sim.t == 30.0 and sim.steps == 300

    want = np.load(out / "field.npy")
    got = sim.field
    assert got.dtype == np.float32 and got.shape == want.shape == (20, 40, 40)
    assert not got.flags.writeable
    assert np.array_equal(got.view(np.uint32), want.view(np.uint32)), "fields differ in bits"
    assert got.sum() > 0

    s_cli = json.loads((out / "summary.json").read_text())
    s_py = sim.summary()
    assert s_cli.pop("wall_seconds") >= 0 and s_py.pop("wall_seconds") >= 0
    # The checksums of the files covsim run wrote (a Simulation writes none).
    assert set(s_cli.pop("files")) >= {"field.npy", "metrics.csv", "trajectory.csv"}
    assert s_py == s_cli
    assert s_py["stop_reason"] == "t_max" and s_py["steps"] == 300

    # metrics(): the rows of metrics.csv, to the last digit.
    rows = list(csv.DictReader(open(out / "metrics.csv")))
    m = sim.metrics()
    assert len(rows) == len(m["t"]) == 31
    for i, r in enumerate(rows):
        assert float(r["t"]) == m["t"][i]
        assert float(r["error_norm"]) == m["error_norm"][i]
        assert float(r["min_separation_margin"]) == m["min_separation_margin"][i]
        for a in range(2):
            assert covsim.MODES[m["mode"][i, a]] == r[f"mode_{a + 1}"]
            assert float(r[f"effort_{a + 1}"]) == m["effort"][i, a]

    # The agents and terms agree with the CLI's last trajectory rows.
    traj = [r for r in csv.DictReader(open(out / "trajectory.csv")) if float(r["t"]) == 30.0]
    ag = sim.agents
    for a, r in enumerate(traj):
        assert [float(r[k]) for k in "xyz"] == list(ag["position"][a])
        assert [float(r[k]) for k in ("phi", "theta", "psi")] == list(ag["attitude"][a])
        assert [float(r[k]) for k in ("u", "v", "w", "q", "r", "s")] == list(ag["command"][a])
        assert float(r["e_hat"]) == ag["e_hat"][a] == sim.local_terms()[a, 0]
        assert covsim.MODES[ag["mode"][a]] == r["mode"]
    assert list(ag["effort"]) == [a["effort"] for a in s_cli["agents"]]
    assert list(ag["weighted_effort"]) == [a["weighted_effort"] for a in s_cli["agents"]]


def test_a_run_to_full_coverage_and_its_summary(covsim_bin, tmp_path):
    out = tmp_path / "full"
    run_cli(covsim_bin, "run", "scenes/quick.toml", "--out", out, "--quiet")
    sim = covsim.Simulation("scenes/quick.toml")
    assert sim.summary()["stop_reason"] is None  # not stopped yet
    assert sim.run() == "full_coverage"
    assert sim.error_norm <= 1e-10
    assert sim.step(10) == "full_coverage"  # a stopped run stays stopped
    s_cli = json.loads((out / "summary.json").read_text())
    s_py = sim.summary()
    del s_cli["wall_seconds"], s_py["wall_seconds"], s_cli["files"]
    assert s_py == s_cli
    assert np.array_equal(sim.field, np.load(out / "field.npy"))


def test_weighted_effort_and_local_terms_are_the_model_s():
    # gamma on agent 0 only: its weighted effort is gamma . |command| integrated.
    g = [1e-3, 2e-3, 3e-3, 4e-3, 5e-3]
    sc = covsim.Scene.from_file(SCENES / "quick.toml").with_overrides({"agents.1.gamma": g})
    sim = covsim.Simulation(sc)
    dt = sc.dt
    want = np.zeros(2)
    want_effort = np.zeros(2)
    for _ in range(40):
        sim.decide()
        c = np.abs(sim.agents["command"])  # u v w q r s over [t, t + dt)
        want += dt * (c[:, [0, 1, 2, 4, 5]] @ np.array(g)) * np.array([1.0, 0.0])
        want_effort += dt * c[:, [0, 1, 2, 4, 5]].sum(axis=1)
        sim.advance()
    assert np.allclose(sim.agents["weighted_effort"], want, rtol=1e-12, atol=0)
    assert sim.agents["weighted_effort"][1] == 0.0
    assert np.allclose(sim.agents["effort"], want_effort, rtol=1e-12)
    lt = sim.local_terms()
    assert lt.shape == (2, 7) and np.all(np.isfinite(lt))
    # The two agents start mirror images of each other: e_hat and a0 agree.
    assert lt[0, 0] == pytest.approx(lt[1, 0], rel=1e-6)


def test_the_gil_is_released_while_rust_steps():
    sim = covsim.Simulation(SCENES / "paper-control.toml")
    count = [0]
    stop = threading.Event()
    started = threading.Event()

    def spin():
        started.set()
        while not stop.is_set():
            count[0] += 1

    th = threading.Thread(target=spin)
    th.start()
    started.wait()
    time.sleep(0.05)
    c0 = count[0]
    t0 = time.perf_counter()
    sim.run(t_max=150.0)  # 1,500 steps of the control trial
    during_run = count[0] - c0
    c1 = count[0]
    assert sim.step(10) == "t_max"  # at the horizon: nothing to do
    sim.t_max = 300.0
    sim.step(1500)
    during_step = count[0] - c1
    wall = time.perf_counter() - t0
    stop.set()
    th.join()
    assert sim.steps == 3000
    # Holding the GIL, the spinner could not run at all while Rust steps.
    assert during_run > 1000, f"{during_run} increments in {wall:.2f} s"
    assert during_step > 1000, f"{during_step} increments"


def test_decide_advance_and_override_commands():
    sim = covsim.Simulation(SCENES / "quick.toml")
    with pytest.raises(covsim.SimulationError):
        sim.advance()  # nothing decided
    assert sim.decide() is None and sim.decided
    with pytest.raises(covsim.SimulationError):
        sim.decide()
    p0 = sim.agents["position"].copy()
    cmd = np.zeros((2, 6))
    cmd[1] = [1000.0, 0, 0, 0, 0, 0]  # capped to max_speed 10 m/s
    cmd[0, 0] = np.nan  # left to the automaton
    paper0 = sim.agents["command"][0].copy()
    sim.override_commands(cmd)
    assert list(sim.agents["command"][1]) == [10.0, 0, 0, 0, 0, 0]
    assert list(sim.agents["command"][0]) == list(paper0)
    sim.advance()
    # Agent 1 faces -x (yaw 180 deg): 1 m towards -x in one 0.1 s step.
    assert sim.agents["position"][1, 0] == pytest.approx(p0[1, 0] - 1.0, abs=1e-12)
    with pytest.raises(ValueError, match="commands"):
        sim.decide()
        sim.override_commands(np.zeros((3, 6)))
    # step() finishes a pending decision.
    assert sim.step() is None and not sim.decided
    # Integer arrays are converted (issue 32); non-numbers are InputErrors.
    sim.decide()
    sim.override_commands(np.array([[0, 0, 0, 0, 0, 0], [1, 0, 0, 0, 0, 0]], dtype=np.int64))
    assert list(sim.agents["command"][1]) == [1.0, 0, 0, 0, 0, 0]
    with pytest.raises(covsim.InputError, match="commands"):
        sim.override_commands([["a"] * 6] * 2)
    with pytest.raises(covsim.InputError, match="commands"):
        sim.override_commands(np.zeros(6))
    sim.advance()


def test_patches_are_min_q_over_target_in_the_body_frame():
    sim = covsim.Simulation(SCENES / "quick.toml")
    p = sim.patches(5)
    assert p.shape == (2, 5, 5, 5) and p.dtype == np.float32
    # Q = 0 everywhere at the start: 0 inside the domain; agent 0 at
    # z = 10 with R = 6 sees only the inside of the 20 m tall box.
    assert np.all(p == 0.0)
    # Half-side 15 m: the samples above z = 20 lie outside and read 1.
    big = sim.patches(3, extent=15.0)
    assert np.all(big[:, :, :, 2] == 1.0) and np.all(big[:, :, :, 0] == 1.0)
    assert np.all(big[:, :, :, 1] == 0.0)
    sim.run(t_max=200)
    q = sim.field
    tgt = sim.scene.target
    pk = sim.patches(1, extent=1.0)  # one sample: the agent's own voxel
    pos = sim.agents["position"]
    for a in range(2):
        i, j, k = (int(np.floor(pos[a, d])) for d in range(3))
        assert pk[a, 0, 0, 0] == np.float32(min(q[k, j, i], tgt) / tgt)
    assert 0.0 <= sim.patches().min() and sim.patches().max() <= 1.0
    # A bad size is an InputError (a ValueError), not an OverflowError.
    for k in [-1, 0, 65]:
        with pytest.raises(covsim.InputError, match="k"):
            sim.patches(k)
    assert issubclass(covsim.InputError, ValueError)


def test_render_slice_is_an_rgb_picture():
    sim = covsim.Simulation(SCENES / "quick.toml")
    sim.step(50)
    img = sim.render_slice(axis="z", width=640, height=480)
    assert img.shape == (480, 640, 3) and img.dtype == np.uint8
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 20  # a picture, not a blank
    with pytest.raises(ValueError, match="axis"):
        sim.render_slice(axis="w")


def test_gpu_backend_matches_the_cpu_over_a_short_horizon():
    import os

    try:
        gpu = covsim.Simulation(SCENES / "quick.toml", backend="gpu")
    except covsim.GpuError as e:
        if os.environ.get("COVSIM_REQUIRE_GPU") == "1":
            raise
        pytest.skip(f"no GPU adapter: {e}")
    cpu = covsim.Simulation(SCENES / "quick.toml")
    # Five steps, as tests/gpu_end_to_end.rs: the GPU's f32 terms drift
    # into another flight after ~8 steps, so only a short horizon compares.
    assert gpu.step(5) is None and cpu.step(5) is None
    assert gpu.backend == "gpu" and cpu.backend == "cpu"
    qc, qg = cpu.field, gpu.field
    peak = qc.max()
    assert peak > 0.2
    assert np.max(np.abs(qc - qg)) <= 1e-5 * peak
    assert np.max(np.abs(cpu.agents["position"] - gpu.agents["position"])) < 1e-4
    assert gpu.error == pytest.approx(cpu.error, rel=1e-6)


def test_the_instruction_set_is_chosen_by_covsim_isa(monkeypatch):
    # Every instruction set gives the same bits; a bad COVSIM_ISA is bad input.
    sim = covsim.Simulation(SCENES / "quick.toml")
    sim.step(200)
    monkeypatch.setenv("COVSIM_ISA", "plain")
    plain = covsim.Simulation(SCENES / "quick.toml")
    plain.step(200)
    assert plain.summary()["adapter"].endswith(", plain)")
    assert np.array_equal(plain.field.view(np.uint32), sim.field.view(np.uint32))
    assert plain.agents["position"].tolist() == sim.agents["position"].tolist()
    monkeypatch.setenv("COVSIM_ISA", "avx1024")
    with pytest.raises(covsim.InputError, match="COVSIM_ISA") as e:
        covsim.Simulation(SCENES / "quick.toml")
    assert isinstance(e.value, ValueError)
