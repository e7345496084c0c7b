"""covsim.sweep: the same sweep as the CLI, returned as numpy columns."""

import json
import os

import numpy as np
import pytest

import covsim

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def write_sweep(tmp_path, extra=""):
    base = os.path.join(ROOT, "scenes", "quick.toml")
    p = tmp_path / "s.toml"
    p.write_text(
        f'base = "{base}"\nreplicates = 2\n[perturb]\nposition_sigma = 1.0\n'
        f"[time]\nt_max = 20.0\n{extra}"
    )
    return p


def test_sweep_returns_the_members_table(tmp_path):
    p = write_sweep(
        tmp_path,
        '[[vary]]\nkey = "agents.1.gamma"\nvalues = [[0, 0, 0, 0, 0], [1e-4, 0, 0, 0, 0]]\n',
    )
    out = tmp_path / "o"
    t = covsim.sweep(p, out, jobs=2)
    assert list(t["replicate"]) == [0, 1, 0, 1]
    assert list(t["config"]) == [0, 0, 1, 1] and t["config"].dtype == np.int64
    assert "agents.1.gamma" in t
    # Each row is its member's summary.json.
    runs = sorted(os.listdir(out / "runs"))
    assert len(runs) == 4
    for k in range(4):
        member = f"{int(k // 2)}-{k % 2}"
        with open(out / "runs" / member / "summary.json") as f:
            s = json.load(f)
        assert t["effort_1"][k] == pytest.approx(s["agents"][0]["effort"], rel=1e-12)
        assert t["min_separation_margin"][k] == pytest.approx(s["min_separation_margin"], rel=1e-12)
        # 20 s is too short for 90 %: an empty cell, read as nan.
        assert (s["t_90"] is None) == bool(np.isnan(t["t_90"][k]))
    # The same table as `covsim collect` wrote, read again.
    again = covsim.members_table(out)
    assert np.array_equal(again["effort_2"], t["effort_2"])


def test_sweep_bad_key_is_a_value_error(tmp_path):
    p = write_sweep(tmp_path, '[[vary]]\nkey = "agents.1.no_such_key"\nvalues = [1, 2]\n')
    with pytest.raises(ValueError, match="no_such_key"):
        covsim.sweep(p, tmp_path / "o")
    with pytest.raises(ValueError, match="backend"):
        covsim.sweep(write_sweep(tmp_path), tmp_path / "o2", backend="tpu")


def test_gpu_cohorts_change_no_member(tmp_path):
    with pytest.raises(ValueError, match="gpu-cohorts"):
        covsim.sweep(write_sweep(tmp_path), tmp_path / "o0", backend="gpu", gpu_cohorts=0)
    try:
        covsim.Simulation(os.path.join(ROOT, "scenes", "quick.toml"), backend="gpu")
    except covsim.GpuError as e:
        if os.environ.get("COVSIM_REQUIRE_GPU") == "1":
            raise
        pytest.skip(f"no GPU adapter: {e}")
    p = write_sweep(tmp_path)
    one = covsim.sweep(p, tmp_path / "o1", backend="gpu", gpu_batch=2)
    two = covsim.sweep(p, tmp_path / "o2", backend="gpu", gpu_batch=2, gpu_cohorts=2)
    for k in ("effort_1", "effort_2", "min_separation_margin"):
        assert np.array_equal(one[k], two[k]), k


def test_a_bad_instruction_set_stops_a_sweep_before_it_starts(tmp_path, monkeypatch):
    monkeypatch.setenv("COVSIM_ISA", "sse9")
    with pytest.raises(covsim.InputError, match="COVSIM_ISA"):
        covsim.sweep(write_sweep(tmp_path), tmp_path / "o")
    assert not (tmp_path / "o").exists()


def test_a_paired_sweep_plots_and_reports_from_python(tmp_path):
    p = write_sweep(tmp_path, '[[vary]]\nkey = "planner.u_max"\nvalues = [1.0, 2.0]\n')
    text = 'names = ["slow", "fast"]\n' + p.read_text()
    text = text.replace("position_sigma = 1.0\n", "position_sigma = 1.0\ncommon = true\n")
    text = text.replace("t_max = 20.0", "t_max = 250.0")  # past t_90 (~150 s)
    p.write_text(text)
    out = tmp_path / "o"
    t = covsim.sweep(p, out)
    stats = covsim.sweep_stats(out)
    assert [c["name"] for c in stats["configs"]] == ["slow", "fast"]
    d = stats["t_90_differences"][0]
    assert d["paired"] is True
    # Paired: the mean of the per-replicate differences of the table.
    t90 = {(int(c), int(r)): v for c, r, v in zip(t["config"], t["replicate"], t["t_90"])}
    diffs = [t90[(1, r)] - t90[(0, r)] for r in range(2) if not np.isnan(t90[(1, r)] - t90[(0, r)])]
    assert len(diffs) == 2
    if diffs:
        assert d["mean_b_minus_a"] == pytest.approx(np.mean(diffs), rel=1e-12)
    files = covsim.plot(out)
    assert [os.path.basename(f) for f in files] == ["times.png", "effort.png", "error.png"]
    assert all(os.path.getsize(f) > 10_000 for f in files)
    md = covsim.report_sweep(out, tmp_path / "doc" / "ens.md")
    text = open(md).read()
    assert text.startswith("# Ensemble report: o")
    assert "| slow | t_90 |" in text and "| fast | t_90 |" in text
    assert (tmp_path / "doc" / "img" / "ensembles" / "times.png").is_file()
    with pytest.raises(covsim.InputError, match="plan.json"):
        covsim.report_sweep(tmp_path, tmp_path / "x.md")
