//! Timing of the GPU backend on the paper's grid (200 × 200 × 100 at h = 1,
//! 3 agents, R = 10, α = 90°): ms per step (local_terms + deposit, one
//! submission and one small read-back) and per planner query, next to the CPU
//! backend. Ignored by default:
//! `cargo test --release --test gpu_timing -- --ignored --nocapture`.

use std::time::Instant;

use covsim::field::cpu::CpuField;
use covsim::field::gpu::{test_adapter_or_skip, GpuField};
use covsim::field::{AgentView, Ball, CoverageField, Grid};
use covsim::model::sensing::Sensor;

fn sensors(t: usize) -> Vec<Sensor> {
    let tt = t as f64 * 0.1;
    [
        [90.0, 100.0, 20.0],
        [110.0, 100.0, 20.0],
        [100.0, 120.0, 30.0],
    ]
    .iter()
    .enumerate()
    .map(|(i, p)| Sensor {
        p: [p[0] + 0.2 * tt, p[1] + 0.1 * tt * i as f64, p[2]],
        theta: 0.3,
        psi: 0.5 * i as f64 + 0.01 * tt,
        range: 10.0,
        half_angle: 90f64.to_radians(),
    })
    .collect()
}

fn views(s: &[Sensor]) -> Vec<AgentView> {
    s.iter()
        .map(|s| AgentView {
            sensor: *s,
            balls: Vec::new(),
        })
        .collect()
}

fn time_steps(f: &mut dyn CoverageField, steps: usize) -> (f64, f64) {
    for t in 0..5 {
        let s = sensors(t);
        f.local_terms(&views(&s)).unwrap();
        f.deposit(&s, 0.1).unwrap();
    }
    let t0 = Instant::now();
    let mut e = 0.0;
    for t in 5..5 + steps {
        let s = sensors(t);
        e = f.local_terms(&views(&s)).unwrap().error;
        f.deposit(&s, 0.1).unwrap();
    }
    (t0.elapsed().as_secs_f64() * 1e3 / steps as f64, e)
}

fn time_queries(f: &mut dyn CoverageField) -> [f64; 4] {
    let s = sensors(0);
    let balls = vec![Ball {
        centre: s[1].p,
        radius: 17.0,
    }];
    let cands: Vec<(f64, f64)> = (0..19)
        .flat_map(|i| {
            (0..36).map(move |j| {
                (
                    (-89.0 + 89.0 * i as f64 / 9.0f64).to_radians(),
                    (-180.0 + 10.0 * j as f64).to_radians(),
                )
            })
        })
        .collect();
    let ms = |t: Instant| t.elapsed().as_secs_f64() * 1e3;
    let t = Instant::now();
    f.recompute_error().unwrap();
    let a = ms(t);
    let t = Instant::now();
    f.subdomain_sums(&balls).unwrap();
    let b = ms(t);
    let t = Instant::now();
    f.orientation_scores(&s[0], &balls, &cands).unwrap();
    let c = ms(t);
    let t = Instant::now();
    f.read_field().unwrap();
    let d = ms(t);
    [a, b, c, d]
}

#[test]
#[ignore = "timing; run with --ignored --nocapture"]
fn paper_grid_step_timing() {
    let Some(sel) = test_adapter_or_skip() else {
        return;
    };
    let g = Grid {
        min: [0.0; 3],
        h: 1.0,
        n: [200, 200, 100],
    };
    let t = Instant::now();
    let mut gpu = GpuField::new(g.clone(), 0.5, 10, None, &sel).unwrap();
    eprintln!(
        "gpu: opened {} in {:.0} ms",
        gpu.info().adapter,
        t.elapsed().as_secs_f64() * 1e3
    );
    let mut cpu = CpuField::new(g, 0.5, 10, None).unwrap();
    let steps = 200;
    let (ms_g, e_g) = time_steps(&mut gpu, steps);
    let (ms_c, e_c) = time_steps(&mut cpu, steps);
    eprintln!("per step (local_terms + deposit), 3 agents R=10 h=1, 200x200x100:");
    eprintln!("  gpu {ms_g:.3} ms   cpu {ms_c:.3} ms   (E gpu {e_g:.6e} cpu {e_c:.6e})");
    assert!((e_g - e_c).abs() <= 1e-6 * e_c);
    let qg = time_queries(&mut gpu);
    let qc = time_queries(&mut cpu);
    for (k, name) in [
        "recompute_error",
        "subdomain_sums (1 ball)",
        "orientation_scores (684)",
        "read_field (16 MB)",
    ]
    .iter()
    .enumerate()
    {
        eprintln!("  {name:26} gpu {:8.2} ms   cpu {:8.2} ms", qg[k], qc[k]);
    }
}

/// The paper's domain at h = 0.25 m: 800 × 800 × 400 voxels, a 1 GiB field,
/// larger than llvmpipe's 128 MiB storage binding: split across chunk
/// bindings. A few steps against the CPU backend, and their cost.
#[test]
#[ignore = "1 GiB field; run with --ignored --nocapture"]
fn quarter_metre_paper_grid_is_chunked() {
    let Some(sel) = test_adapter_or_skip() else {
        return;
    };
    let g = Grid {
        min: [0.0; 3],
        h: 0.25,
        n: [800, 800, 400],
    };
    let t = Instant::now();
    let mut gpu = GpuField::new(g.clone(), 0.5, 40, None, &sel).unwrap();
    eprintln!(
        "gpu: opened in {:.0} ms, {:?}",
        t.elapsed().as_secs_f64() * 1e3,
        gpu.chunk_plan()
    );
    let mut cpu = CpuField::new(g, 0.5, 40, None).unwrap();
    for t in 0..3 {
        let s = sensors(t);
        let tg = gpu.local_terms(&views(&s)).unwrap();
        let tc = cpu.local_terms(&views(&s)).unwrap();
        for (a, (c, g)) in tc.agents.iter().zip(&tg.agents).enumerate() {
            let rel = (g.h1_s - c.h1_s).abs() / c.h1_s;
            assert!(rel < 1e-5, "agent {a}: h1_s cpu {} gpu {}", c.h1_s, g.h1_s);
        }
        assert!(
            (tg.error - tc.error).abs() <= 1e-6 * tc.error,
            "t {t}: E gpu {} cpu {}",
            tg.error,
            tc.error
        );
        gpu.deposit(&s, 0.1).unwrap();
        cpu.deposit(&s, 0.1).unwrap();
    }
    let (ms_g, e_g) = time_steps(&mut gpu, 20);
    let (ms_c, e_c) = time_steps(&mut cpu, 20);
    eprintln!("per step at h = 0.25: gpu {ms_g:.2} ms, cpu {ms_c:.2} ms (E {e_g:.9e} / {e_c:.9e})");
    assert!((e_g - e_c).abs() <= 1e-6 * e_c);
    let t = Instant::now();
    let eg = gpu.recompute_error().unwrap();
    let ec = cpu.recompute_error().unwrap();
    eprintln!(
        "recompute_error: {eg:.9e} / {ec:.9e} in {:.0} ms (both)",
        t.elapsed().as_secs_f64() * 1e3
    );
    assert!((eg - ec).abs() <= 1e-6 * ec);
}
