//! Determinism (issue 6): the same scene, seed and backend give identical
//! outputs on the CPU, and a checkpoint round-trips every bit of the state.

use crate::trust_util;

use std::sync::atomic::AtomicBool;

use covsim::field::{open_backend, BackendKind};
use covsim::output::run::{run, RunOptions};
use covsim::scene::Scene;
use covsim::sim::checkpoint::{scene_fingerprint, Checkpoint};
use trust_util::*;

#[test]
fn two_runs_of_the_quick_scene_are_identical() {
    let tmp = tempfile::tempdir().unwrap();
    let q = scene("quick.toml");
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    run_ok(&q, &a, &[]);
    run_ok(&q, &b, &[]);
    assert_eq!(summary(&a)["stop_reason"], "full_coverage");
    assert_same_outputs(&a, &b);
}

#[test]
fn the_seed_matters_and_is_honoured() {
    // A different seed is a different scene (fingerprint); the same text is the same.
    let q = scene("quick.toml");
    let text = std::fs::read_to_string(&q).unwrap();
    let a = covsim::scene::parse_scene(&text, &q).unwrap();
    let b = covsim::scene::parse_scene(&text.replace("seed = 7", "seed = 70"), &q).unwrap();
    let c = covsim::scene::parse_scene(
        &format!("\n# x\n{text}"),
        std::path::Path::new("elsewhere.toml"),
    )
    .unwrap();
    assert_ne!(scene_fingerprint(&a), scene_fingerprint(&b));
    assert_eq!(scene_fingerprint(&a), scene_fingerprint(&c));
}

#[test]
fn a_checkpoint_round_trips_bit_for_bit() {
    let tmp = tempfile::tempdir().unwrap();
    let sc = Scene::load(&scene("quick.toml")).unwrap();
    let mut field = open_backend(
        BackendKind::Cpu,
        sc.domain.grid(),
        sc.target,
        sc.subdomain_side(),
        None,
    )
    .unwrap();
    let mut opts = RunOptions::new(tmp.path().join("r"));
    opts.quiet = true;
    opts.t_max = Some(120.0);
    let stop = AtomicBool::new(false);
    let res = run(&sc, field.as_mut(), &opts, &stop).unwrap();
    let p = opts.out_dir.join("checkpoint");
    let ck = Checkpoint::read(&p).unwrap();
    ck.check_scene(&p, &sc).unwrap();
    // The end checkpoint is the state before the last step's decision phase.
    assert_eq!(ck.state.steps, res.state.steps);
    assert_eq!(ck.state.t, res.state.t);
    for (x, y) in ck.state.agents.iter().zip(&res.state.agents) {
        assert_eq!(x.p, y.p);
        assert_eq!(x.att, y.att);
        assert_eq!(x.effort, y.effort);
    }
    assert_eq!(ck.field, field.read_field().unwrap());
    assert_eq!(ck.sums, field.export_sums());
    assert!(ck.sums.is_some(), "the CPU backend exports its sums");
    // Writing what was read gives the same bytes: every field round-trips.
    let p2 = tmp.path().join("again");
    ck.write(&p2).unwrap();
    assert_eq!(std::fs::read(&p).unwrap(), std::fs::read(&p2).unwrap());
    // The RNG's position too: both draw the same numbers from here on.
    use rand::Rng;
    let (mut r1, mut r2) = (ck.state.rng.clone(), res.state.rng.clone());
    for _ in 0..50 {
        assert_eq!(r1.random::<u64>(), r2.random::<u64>());
    }
}

#[test]
fn outputs_do_not_depend_on_the_thread_count() {
    let tmp = tempfile::tempdir().unwrap();
    let q = scene("quick.toml");
    let mut dirs = Vec::new();
    for threads in ["1", "3"] {
        let out = tmp.path().join(format!("t{threads}"));
        let o = cpu_run(&q)
            .env("RAYON_NUM_THREADS", threads)
            .args(["--t-max", "300", "--out", &out.display().to_string()])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        dirs.push(out);
    }
    // The adapter string names the thread count; every other key must agree.
    for d in &dirs {
        let p = d.join("summary.json");
        let mut s = summary(d);
        s["adapter"] = serde_json::Value::Null;
        std::fs::write(&p, serde_json::to_string_pretty(&s).unwrap()).unwrap();
    }
    assert_same_outputs(&dirs[0], &dirs[1]);
}

/// `covsim run SCENE --backend cpu` with `COVSIM_ISA=isa`, into `out`.
fn run_with_isa(
    scene: &std::path::Path,
    out: &std::path::Path,
    isa: &str,
    t_max: &str,
) -> std::process::Output {
    cpu_run(scene)
        .env("COVSIM_ISA", isa)
        .args(["--t-max", t_max, "--out", &out.display().to_string()])
        .output()
        .unwrap()
}

#[test]
fn outputs_do_not_depend_on_the_instruction_set() {
    // Every instruction set this CPU has runs the same kernels to the same
    // bits: quick to full coverage (the one-pass rows, away from the balls)
    // and crowded (six agents whose balls reach the footprints: the
    // three-pass gathers), both quadratures.
    use covsim::field::batch_kernel::Isa;
    let tmp = tempfile::tempdir().unwrap();
    let names: Vec<&str> = Isa::available().iter().map(|i| i.name()).collect();
    assert!(names.contains(&"plain"));
    let midpoint = tmp.path().join("crowded-midpoint.toml");
    let text = std::fs::read_to_string(scene("crowded.toml")).unwrap();
    assert!(!text.contains("[coverage]"));
    std::fs::write(
        &midpoint,
        format!("{text}\n[coverage]\nquadrature = \"midpoint\"\n"),
    )
    .unwrap();
    for (sc, t_max) in [
        (scene("quick.toml"), "30000"),
        (scene("crowded.toml"), "400"),
        (midpoint, "400"),
    ] {
        let mut dirs = Vec::new();
        for isa in &names {
            let stem = sc.file_stem().unwrap().to_string_lossy().into_owned();
            let out = tmp.path().join(format!("{stem}-{isa}"));
            let o = run_with_isa(&sc, &out, isa, t_max);
            assert!(o.status.success(), "{isa}: {}", stderr(&o));
            let adapter = summary(&out)["adapter"].as_str().unwrap().to_string();
            assert!(adapter.ends_with(&format!(", {isa})")), "{adapter}");
            // The adapter names the instruction set; every other key must agree.
            let mut s = summary(&out);
            s["adapter"] = serde_json::Value::Null;
            std::fs::write(out.join("summary.json"), s.to_string()).unwrap();
            dirs.push(out);
        }
        for d in &dirs[1..] {
            assert_same_outputs(&dirs[0], d);
        }
    }
    eprintln!("instruction sets compared: {names:?}");
}

#[test]
fn an_instruction_set_the_cpu_cannot_run_is_refused() {
    use covsim::field::batch_kernel::Isa;
    let tmp = tempfile::tempdir().unwrap();
    let names: Vec<&str> = Isa::available().iter().map(|i| i.name()).collect();
    let mut bad = vec!["sse9"];
    bad.extend(
        ["avx2", "avx512"]
            .into_iter()
            .filter(|n| !names.contains(n)),
    );
    for isa in bad {
        let out = tmp.path().join(isa);
        let o = run_with_isa(&scene("quick.toml"), &out, isa, "10");
        assert_eq!(o.status.code(), Some(2), "{isa}: {}", stderr(&o));
        let err = stderr(&o);
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(err.contains("COVSIM_ISA"), "{err}");
        assert!(!out.join("summary.json").exists());
    }
    // A sweep is refused before it starts, not member by member.
    let sweep = sweep_file(tmp.path(), "replicates = 2\n[time]\nt_max = 5.0\n");
    let out = tmp.path().join("sweep-out");
    let o = bin()
        .env("COVSIM_ISA", "sse9")
        .args(["sweep", &sweep.display().to_string(), "--backend", "cpu"])
        .args(["--out", &out.display().to_string()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert_eq!(stderr(&o).trim().lines().count(), 1, "{}", stderr(&o));
    assert!(!out.exists());
}
