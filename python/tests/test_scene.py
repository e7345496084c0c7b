"""Scenes from Python: overrides change exactly the keys named; bad input
raises ValueError naming the key as covsim's exit-2 message does."""

import math
import shutil

import numpy as np
import pytest

import covsim
from conftest import ROOT, SCENES, run_cli


def flatten(d, prefix=""):
    out = {}
    if isinstance(d, dict):
        for k, v in d.items():
            out.update(flatten(v, f"{prefix}{k}."))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            out.update(flatten(v, f"{prefix}{i}."))
    else:
        out[prefix[:-1]] = d
    return out


def changed(a, b):
    fa, fb = flatten(a.to_dict()), flatten(b.to_dict())
    assert fa.keys() == fb.keys()
    return {k: (fa[k], fb[k]) for k in fa if fa[k] != fb[k]}


def test_overrides_change_exactly_the_keys_named():
    base = covsim.Scene.from_file(SCENES / "paper-control.toml")
    s = base.with_overrides(
        {
            "planner.u_max": 1.0,
            "agents.2.gamma": [1e-4, 0, 0, 0, 0],  # agents number from 1
            "time.t_max": 2000,  # an int where the schema wants a float
            "agents.3.attitude_deg": np.array([0.0, 10.0, 45.0]),
            "agents.1.position.3": 40.0,  # and so do elements: z
        }
    )
    d = changed(base, s)
    assert d == {
        "planner.u_max": (2.0, 1.0),
        "agents.1.gamma.0": (0.0, 1e-4),
        "time.t_max": (30000.0, 2000.0),
        "agents.2.attitude.1": (0.0, math.radians(10.0)),
        "agents.2.attitude.2": (0.0, math.radians(45.0)),
        "agents.0.position.2": (50.0, 40.0),
    }
    assert s.t_max == 2000.0
    assert s.get("agents.2.gamma") == [1e-4, 0, 0, 0, 0]
    assert s.get("agents.1.position.3") == 40.0 and s.get("agents.9") is None
    assert base.get("planner.u_max") == 2.0  # scenes are values: base unchanged
    # The overridden scene written out and read back is the same scene.
    again = covsim.Scene.from_toml(s.to_toml(), origin=str(SCENES / "paper-control.toml"))
    assert again == s and changed(s, again) == {}
    # Unchanged, to_toml reads back as the file's scene.
    assert covsim.Scene.from_toml(base.to_toml(), origin=base.source) == base


def test_agent_defaults_reach_the_agents_that_do_not_set_the_key():
    base = covsim.Scene.from_file(SCENES / "quick.toml")
    s = base.with_overrides({"agent_defaults.range": 6.5})
    assert changed(base, s) == {"agents.0.range": (6.0, 6.5), "agents.1.range": (6.0, 6.5)}
    # An agent's own key wins over the default.
    t = s.with_overrides({"agents.2.range": 7.0})
    assert changed(s, t) == {"agents.1.range": (6.5, 7.0)}
    t2 = base.with_overrides({"agents.2.range": 7.0, "agent_defaults.range": 6.5})
    assert t2 == t
    # A key the file leaves to its default.
    v = base.with_overrides({"planner.stall_time": 12.0})
    assert changed(base, v) == {"planner.stall_time": (10.0, 12.0)}


def test_an_overridden_scene_runs_as_its_file_does(covsim_bin, tmp_path):
    s = covsim.Scene.from_file(SCENES / "quick.toml").with_overrides(
        {"agents.1.gamma": [1e-3, 0, 0, 0, 0], "planner.u_max": 1.5}
    )
    path = tmp_path / "over.toml"
    path.write_text(s.to_toml())
    run_cli(covsim_bin, "run", path, "--out", tmp_path / "run", "--t-max", 15, "--quiet")
    sim = covsim.Simulation(covsim.Scene.from_file(path))
    sim.run(t_max=15)
    assert np.array_equal(sim.field, np.load(tmp_path / "run" / "field.npy"))
    sim2 = covsim.Simulation(s)
    sim2.run(t_max=15)
    assert np.array_equal(sim2.field, sim.field)
    assert sim2.agents["weighted_effort"][0] > 0 and sim2.agents["weighted_effort"][1] == 0


QUICK = (SCENES / "quick.toml").read_text()

BAD_FILES = {
    "unknown key": QUICK.replace("subdomain = 5.0", "subdomain = 5.0\nu_maxx = 1.0"),
    "negative voxel": QUICK.replace("voxel = 1.0", "voxel = -1.0"),
    "short gains": QUICK.replace("gains = [0.15, 0.15, 0.15, 0.05, 0.05]", "gains = [0.15]"),
    "missing min": QUICK.replace("min = [0.0, 0.0, 0.0]\n", ""),
    "syntax": QUICK.replace("[domain]", "[domain"),
    "overlap": QUICK.replace("position = [28.0, 20.0, 10.0]", "position = [12.5, 20.0, 10.0]"),
    "wrong type": QUICK.replace("target = 0.5", 'target = "half"'),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_scenes_raise_the_cli_s_exit_2_message(case, covsim_bin, tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(BAD_FILES[case])
    p = run_cli(covsim_bin, "check", path, check=False)
    assert p.returncode == 2
    line = p.stderr.strip().splitlines()[-1]
    assert line.startswith("error: ")
    want = line[len("error: "):]
    with pytest.raises(ValueError) as e:
        covsim.Scene.from_file(path)
    assert str(e.value) == want
    assert isinstance(e.value, covsim.InputError)
    assert e.value.file == str(path)
    assert want.startswith(f"{path}: {e.value.key}: {e.value.msg}")
    with pytest.raises(covsim.InputError) as e2:
        covsim.Scene.from_toml(BAD_FILES[case], origin=str(path))
    assert str(e2.value) == want
    with pytest.raises(covsim.InputError) as e3:
        covsim.Simulation(path)
    assert str(e3.value) == want


def test_a_missing_file_names_it():
    with pytest.raises(covsim.InputError, match="no-such.toml"):
        covsim.Scene.from_file("no-such.toml")


def test_an_override_error_is_the_cli_s_message_for_that_file(covsim_bin, tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(QUICK.replace("[planner]", "[planner]\nu_max = -1.0"))
    want = run_cli(covsim_bin, "check", path, check=False).stderr.strip().splitlines()[-1]
    path.write_text(QUICK)
    with pytest.raises(ValueError) as e:
        covsim.Scene.from_file(path).with_overrides({"planner.u_max": -1.0})
    # The file's message, blamed on the override (as sweep files are).
    assert "error: " + str(e.value) == want + " (set to -1.0)"
    assert e.value.key == "planner.u_max"
    with pytest.raises(ValueError) as e:
        covsim.Scene.from_file(path).with_overrides({"agents.2.gains": [0.1]})
    assert str(e.value) == f"{path}: agents.2.gains: expected 5 numbers, got 1 (set to [0.1])"


OVERRIDE_ERRORS = [
    ({"planner.u_max": "fast"}, "planner.u_max"),
    ({"planner.u_max": float("nan")}, "planner.u_max"),
    ({"planner.u_max": -2}, "planner.u_max"),
    ({"planner.u_maxx": 1.0}, "planner.u_maxx"),
    ({"agents.1.position": [1.0, 2.0]}, "agents.1.position"),
    ({"agents.1.position": [1e6, 0.0, 0.0]}, "agents.1.position"),
    ({"agents.1.position.3": 1e6}, "agents.1.position.3"),
    ({"agents.1.position": None}, "agents.1.position"),
    ({"agents.9.range": 1.0}, "agents.9.range"),
    ({"agents.0.range": 1.0}, "agents.0.range"),
    ({"agents.x.range": 1.0}, "agents.x.range"),
    ({"seed.x": 1}, "seed.x"),
    ({"seed": 2**70}, "seed"),
    ({"seed": -1}, "seed"),
    ({"time": {"dt": -1.0}}, "time"),
    ({"planner..u_max": 1.0}, "planner..u_max"),
    ({"": 1.0}, ""),
    ({"agents.1.gamma": [1.0, None, 0, 0, 0]}, "agents.1.gamma.2"),
    ({3: 1.0}, "overrides"),
]


@pytest.mark.parametrize("over,key", OVERRIDE_ERRORS, ids=[repr(o) for o, _ in OVERRIDE_ERRORS])
def test_bad_overrides_raise_value_error_naming_the_key(over, key):
    base = covsim.Scene.from_file(SCENES / "quick.toml")
    with pytest.raises(ValueError) as e:
        base.with_overrides(over)
    assert isinstance(e.value, covsim.InputError)
    assert e.value.key == key, str(e.value)
    assert f": {key}: " in f": {e.value}" or str(e.value).startswith(f"argument {key}:")


def test_other_bad_arguments_raise_and_nothing_panics():
    base = covsim.Scene.from_file(SCENES / "quick.toml")
    with pytest.raises(TypeError):
        base.with_overrides({"planner.u_max": object()})
    with pytest.raises(ValueError, match="overrides"):
        base.with_overrides([("planner.u_max", 1.0)])
    with pytest.raises(ValueError, match="backend"):
        covsim.Simulation(base, backend="tpu")
    with pytest.raises(ValueError, match="record_every"):
        covsim.Simulation(base, record_every=0.0)
    with pytest.raises(ValueError, match="scene"):
        covsim.Simulation(42)
    sim = covsim.Simulation(base)
    sim.step(3)
    for bad in (-1.0, float("nan"), float("inf"), 0.1):
        with pytest.raises(ValueError, match="t_max"):
            sim.run(t_max=bad)
    for k in (0, 65):
        with pytest.raises(ValueError, match="k"):
            sim.patches(k)
    with pytest.raises(ValueError, match="extent"):
        sim.patches(3, extent=-1.0)
    sim.decide()
    with pytest.raises(ValueError, match="commands"):
        sim.override_commands(np.zeros((2, 5)))
    with pytest.raises(covsim.SimulationError, match="non-finite"):
        sim.override_commands(np.array([[0.0, np.inf, 0, 0, 0, 0], [0.0] * 6]))
    # Other numeric dtypes are converted (issue 32), not refused.
    sim.override_commands(np.zeros((2, 6), dtype=np.float32))
    sim.override_commands(np.zeros((2, 6), dtype=np.int64))
    with pytest.raises(ValueError, match="--at"):
        sim.render_slice(axis="z", at=1e6)
    with pytest.raises(ValueError, match="--size"):
        sim.render_slice(width=10, height=10)
    # Still usable after all of that.
    sim.advance()
    assert sim.step(2) is None and sim.steps == 6


def test_initial_field_is_resolved_against_the_scene_file(tmp_path):
    q = np.full((20, 40, 40), 0.25, dtype=np.float32)
    np.save(tmp_path / "start.npy", q)
    text = QUICK.replace("target = 0.5", 'target = 0.5\ninitial = "start.npy"')
    (tmp_path / "s.toml").write_text(text)
    sim = covsim.Simulation(covsim.Scene.from_file(tmp_path / "s.toml"))
    assert np.array_equal(sim.field, q)
    with pytest.raises(covsim.InputError, match="coverage.initial"):
        covsim.Simulation(covsim.Scene.from_toml(text, origin=str(ROOT / "x.toml")))
