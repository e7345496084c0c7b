//! Kernel parity: every GPU kernel against its CPU twin (`src/field/cpu.rs`) on
//! random fields and random agent states, with map-augmentation balls and
//! overlapping footprints, at h = 1 and h = 0.5, on a grid whose origin is far
//! from 0 (f32 coordinates), with a target that f32 cannot hold exactly, and
//! with the field split across several bindings.
//!
//! Tolerances (the GPU computes in f32 and sums workgroup partials in f64; the
//! CPU computes in f64), each with the worst value seen on llvmpipe:
//! - local terms, the 7 reductions: |Δ| ≤ 1e-6 |value| + 5e-5 Σ|term| (7e-6),
//!   against the CPU kernel run on exactly the GPU's field (a1..a5 are sums
//!   with cancellation, SPEC §2, so they are judged against Σ|term|);
//! - field after several deposits: per voxel |ΔQ| ≤ 1e-6 + 2e-6 |Q| (1e-6 abs.);
//! - E, incremental each step and full: relative 1e-6 (5e-8), including a field
//!   at E/E0 ≈ 4e-11;
//! - subdomain sums: covered relative 2e-6 (2e-7), full flags identical;
//! - orientation scores, a 19 × 36 batch: |Δ| ≤ 2e-6 × the batch's best (1e-7).
//!
//! Without an adapter the tests print why they skip (see
//! `covsim::field::gpu::test_adapter_or_skip`); with `COVSIM_REQUIRE_GPU=1` they fail.

use std::f64::consts::PI;

use covsim::field::cpu::CpuField;
use covsim::field::footprint::for_each_in_ball;
use covsim::field::gpu::{test_adapter_or_skip, GpuField, GpuOptions};
use covsim::field::{AgentView, Ball, CoverageField, Grid, StepTerms};
use covsim::model::coverage::{h_prime, h_second, LocalIntegrals};
use covsim::model::sensing::{sensing_grad, Sensor};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Local terms: |Δ| ≤ RTOL_TERMS |value| + RTOL_L1 Σ|term| (worst seen on
/// llvmpipe: 7e-6 of Σ|term|, at voxels next to the sensing sphere where ∇S jumps).
const RTOL_TERMS: f64 = 1e-6;
const RTOL_L1: f64 = 5e-5;
/// E, incremental and full (worst seen: 5e-8).
const RTOL_E: f64 = 1e-6;
/// Subdomain coverage sums (worst seen: 2e-7).
const RTOL_COVERED: f64 = 2e-6;
/// Orientation scores, relative to the best score of the batch (worst seen: 1e-7).
const RTOL_SCORES: f64 = 2e-6;

fn grid(n: [usize; 3], h: f64, min: [f64; 3]) -> Grid {
    Grid { min, h, n }
}

fn random_field(rng: &mut ChaCha8Rng, g: &Grid, lo: f32, hi: f32) -> Vec<f32> {
    (0..g.len()).map(|_| rng.random_range(lo..hi)).collect()
}

/// `count` agents clustered so that footprints overlap, a few near the boundary.
fn agents(rng: &mut ChaCha8Rng, g: &Grid, count: usize, spread: f64) -> Vec<(Sensor, f64)> {
    let ext: [f64; 3] = std::array::from_fn(|a| g.n[a] as f64 * g.h);
    let centre: [f64; 3] =
        std::array::from_fn(|a| g.min[a] + ext[a] * rng.random_range(0.35..0.65));
    let ranges = [10.0, 7.3, 8.6];
    let alphas = [90.0f64, 60.0, 75.0];
    (0..count)
        .map(|i| {
            let p: [f64; 3] = std::array::from_fn(|a| {
                (centre[a] + rng.random_range(-spread..spread))
                    .clamp(g.min[a] - 2.0, g.min[a] + ext[a] + 2.0)
            });
            let s = Sensor {
                p,
                theta: rng.random_range(-1.3..1.3),
                psi: rng.random_range(-PI..PI),
                range: ranges[i % 3] * if g.h < 1.0 { 0.7 } else { 1.0 },
                half_angle: alphas[(i / 3) % 3].to_radians(),
            };
            (s, rng.random_range(1.0..3.5))
        })
        .enumerate()
        .map(|(i, (mut s, r))| {
            if i == 0 {
                // Parked exactly on a voxel centre: the apex voxel counts (S on the axis).
                s.p = std::array::from_fn(|a| {
                    let u = ((s.p[a] - g.min[a]) / g.h - 0.5)
                        .round()
                        .clamp(0.0, g.n[a] as f64 - 1.0);
                    g.min[a] + (u + 0.5) * g.h
                });
            }
            (s, r)
        })
        .collect()
}

/// Views with augmentation balls: the paper's neighbours (within R_i, radius
/// R_i + r_i + r_j), scaled down so that they cover only part of a footprint,
/// plus a random ball inside the footprint.
fn views(rng: &mut ChaCha8Rng, ag: &[(Sensor, f64)]) -> Vec<AgentView> {
    ag.iter()
        .enumerate()
        .map(|(i, (s, ri))| {
            let mut balls = Vec::new();
            for (j, (o, rj)) in ag.iter().enumerate() {
                let d = (0..3)
                    .map(|a| (s.p[a] - o.p[a]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                if j != i && d <= s.range {
                    balls.push(Ball {
                        centre: o.p,
                        radius: 0.35 * (s.range + ri + rj),
                    });
                }
            }
            if i % 2 == 0 {
                let c: [f64; 3] =
                    std::array::from_fn(|a| s.p[a] + rng.random_range(-0.5..0.5) * s.range);
                balls.push(Ball {
                    centre: c,
                    radius: rng.random_range(0.2..0.4) * s.range,
                });
            }
            AgentView { sensor: *s, balls }
        })
        .collect()
}

fn moved(rng: &mut ChaCha8Rng, ag: &mut [(Sensor, f64)], step: f64) {
    for (s, _) in ag.iter_mut() {
        for a in 0..3 {
            s.p[a] += rng.random_range(-step..step);
        }
        s.theta = (s.theta + rng.random_range(-0.2..0.2)).clamp(-1.5, 1.5);
        s.psi += rng.random_range(-0.3..0.3);
    }
}

fn comps(li: &LocalIntegrals) -> [f64; 7] {
    [
        li.grad_p[0],
        li.grad_p[1],
        li.grad_p[2],
        li.d_theta,
        li.d_psi,
        li.a0,
        li.h1_s,
    ]
}

/// `Σ |term|` of each of the 7 reductions of `local_terms_one` over the
/// footprint (times h³): the scale of the f32 rounding of the GPU's terms.
fn l1_terms(g: &Grid, q: &[f32], target: f64, v: &AgentView) -> [f64; 7] {
    let s = &v.sensor;
    let mut m = [0.0f64; 7];
    for_each_in_ball(g, s.p, s.range, |idx, x| {
        if v.balls.iter().any(|b| b.contains(x)) {
            return;
        }
        let w = target - q[idx] as f64;
        if w <= 0.0 {
            return;
        }
        let d = sensing_grad(s, x);
        let h1 = h_prime(w);
        let t = [
            h1 * d.dp[0],
            h1 * d.dp[1],
            h1 * d.dp[2],
            h1 * d.dtheta,
            h1 * d.dpsi,
            h_second(w) * d.s * d.s,
            h1 * d.s,
        ];
        for k in 0..7 {
            m[k] += t[k].abs();
        }
    });
    m.map(|x| x * g.cell_volume())
}

const NAMES: [&str; 7] = [
    "grad_x", "grad_y", "grad_z", "d_theta", "d_psi", "a0", "h1_s",
];

/// Compares the local terms and E; returns the worst error of the terms
/// relative to `Σ|term|` and the relative error of E; panics beyond the tolerances.
fn compare_terms(what: &str, cpu: &StepTerms, gpu: &StepTerms, l1: &[[f64; 7]]) -> (f64, f64) {
    assert_eq!(cpu.agents.len(), gpu.agents.len());
    let mut worst = 0.0f64;
    for (a, (c, g)) in cpu.agents.iter().zip(&gpu.agents).enumerate() {
        let (c, g) = (comps(c), comps(g));
        for k in 0..7 {
            let diff = (g[k] - c[k]).abs();
            let rel = diff / l1[a][k].max(1e-300);
            worst = worst.max(rel);
            assert!(
                diff <= RTOL_TERMS * c[k].abs() + RTOL_L1 * l1[a][k],
                "{what}: agent {a} {}: cpu {} gpu {} (Σ|term| {}, rel. to it {rel:.2e})",
                NAMES[k],
                c[k],
                g[k],
                l1[a][k]
            );
        }
    }
    let e_rel = (gpu.error - cpu.error).abs() / cpu.error.abs().max(1e-300);
    assert!(
        e_rel <= RTOL_E,
        "{what}: E cpu {} gpu {} (rel {e_rel:.2e})",
        cpu.error,
        gpu.error
    );
    (worst, e_rel)
}

/// The local terms of `v` on the GPU, compared with the CPU kernel on exactly
/// the GPU's field (kernel parity, tight), and E with that of the CPU twin
/// `cpu`, which ran the same deposits on its own f64-rounded field.
fn terms_both(
    what: &str,
    target: f64,
    side: usize,
    cpu: &mut CpuField,
    gpu: &mut GpuField,
    v: &[AgentView],
) -> (StepTerms, (f64, f64)) {
    let g = cpu.grid().clone();
    let tg = gpu.local_terms(v).unwrap();
    let tc = cpu.local_terms(v).unwrap();
    let q = gpu.read_field().unwrap();
    let mut reference = CpuField::new(g.clone(), target, side, Some(q));
    let l1: Vec<[f64; 7]> = v
        .iter()
        .map(|v| l1_terms(&g, reference.values(), target, v))
        .collect();
    let tr = reference.local_terms(v).unwrap();
    let w = compare_terms(what, &tr, &tg, &l1);
    let e_rel = (tg.error - tc.error).abs() / tc.error;
    assert!(
        e_rel <= RTOL_E,
        "{what}: E of the CPU twin {} gpu {} (rel {e_rel:.2e})",
        tc.error,
        tg.error
    );
    (tc, (w.0, w.1.max(e_rel)))
}

fn compare_fields(what: &str, cpu: &[f32], gpu: &[f32]) -> f64 {
    assert_eq!(cpu.len(), gpu.len());
    let mut worst = 0.0f64;
    for (i, (&c, &g)) in cpu.iter().zip(gpu).enumerate() {
        let d = (c as f64 - g as f64).abs();
        worst = worst.max(d);
        assert!(
            d <= 1e-6 + 2e-6 * c.abs() as f64,
            "{what}: voxel {i}: cpu {c} gpu {g}"
        );
    }
    worst
}

fn open_gpu(g: &Grid, target: f64, side: usize, q: &[f32], opts: &GpuOptions) -> Option<GpuField> {
    let sel = test_adapter_or_skip()?;
    Some(
        GpuField::with_options(g.clone(), target, side, Some(q.to_vec()), &sel, opts)
            .expect("GPU field"),
    )
}

/// The simulation's step pattern (terms, deposit) for a few steps, plus a
/// double deposit, then every query; returns the worst errors seen.
fn run_parity(what: &str, g: &Grid, target: f64, side: usize, seed: u64, opts: &GpuOptions) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let q0 = random_field(&mut rng, g, 0.0, 0.8 * target as f32 * 2.0);
    let Some(mut gpu) = open_gpu(g, target, side, &q0, opts) else {
        return;
    };
    let mut cpu = CpuField::new(g.clone(), target, side, Some(q0.clone()));
    let e0c = cpu.recompute_error().unwrap();
    let e0g = gpu.recompute_error().unwrap();
    assert!(
        (e0g - e0c).abs() <= RTOL_E * e0c,
        "{what}: E0 cpu {e0c} gpu {e0g}"
    );

    let mut ag = agents(&mut rng, g, 5, 6.0 * g.h.max(0.7));
    let dt = 0.4;
    let (mut wt, mut we) = (0.0f64, 0.0f64);
    for step in 0..5 {
        let v = views(&mut rng, &ag);
        let (tc, (a, b)) = terms_both(
            &format!("{what} step {step}"),
            target,
            side,
            &mut cpu,
            &mut gpu,
            &v,
        );
        assert!(tc.agents.iter().any(|a| a.h1_s > 0.0 && a.grad_p[0] != 0.0));
        wt = wt.max(a);
        we = we.max(b);
        let sensors: Vec<Sensor> = ag.iter().map(|(s, _)| *s).collect();
        cpu.deposit(&sensors, dt).unwrap();
        gpu.deposit(&sensors, dt).unwrap();
        if step == 2 {
            // A second deposit without terms in between, at other poses.
            moved(&mut rng, &mut ag, 1.0);
            let sensors: Vec<Sensor> = ag.iter().map(|(s, _)| *s).collect();
            cpu.deposit(&sensors, 1.3).unwrap();
            gpu.deposit(&sensors, 1.3).unwrap();
        }
        moved(&mut rng, &mut ag, 1.5 * g.h);
    }
    let v = views(&mut rng, &ag);
    let (_, (a, b)) = terms_both(
        &format!("{what} final"),
        target,
        side,
        &mut cpu,
        &mut gpu,
        &v,
    );
    wt = wt.max(a);
    we = we.max(b);

    let fc = cpu.read_field().unwrap();
    let fg = gpu.read_field().unwrap();
    let changed = fc.iter().zip(&q0).filter(|(a, b)| a != b).count();
    assert!(
        changed > 1000,
        "{what}: deposits changed only {changed} voxels"
    );
    let wf = compare_fields(what, &fc, &fg);

    let ec = cpu.recompute_error().unwrap();
    let eg = gpu.recompute_error().unwrap();
    let wef = (eg - ec).abs() / ec;
    assert!(wef <= RTOL_E, "{what}: full E cpu {ec} gpu {eg}");
    assert!(ec < e0c, "{what}: the deposits did not lower E");

    let balls: Vec<Ball> = v[0].balls.iter().chain(&v[1].balls).cloned().collect();
    let ws = compare_sums(what, &mut cpu, &mut gpu, &balls);
    let wo = compare_orientation(what, &mut cpu, &mut gpu, &v[1].sensor, &v[1].balls);
    eprintln!(
        "{what}: worst rel. local terms {wt:.2e}, E {we:.2e} (full {wef:.2e}), |ΔQ| {wf:.2e}, \
         covered {ws:.2e}, orientation {wo:.2e}; chunks {:?}",
        gpu.chunk_plan()
    );
}

fn compare_sums(what: &str, cpu: &mut CpuField, gpu: &mut GpuField, balls: &[Ball]) -> f64 {
    let mut worst = 0.0f64;
    for bs in [&[][..], balls] {
        let c = cpu.subdomain_sums(bs).unwrap();
        let g = gpu.subdomain_sums(bs).unwrap();
        assert_eq!(c.len(), g.len());
        for (j, (c, g)) in c.iter().zip(&g).enumerate() {
            assert_eq!(
                c.full,
                g.full,
                "{what}: subdomain {j} full flag ({} balls)",
                bs.len()
            );
            let rel = (c.covered - g.covered).abs() / c.covered.abs().max(1e-12);
            worst = worst.max(rel);
            assert!(
                rel <= RTOL_COVERED,
                "{what}: subdomain {j} covered cpu {} gpu {} ({} balls)",
                c.covered,
                g.covered,
                bs.len()
            );
        }
    }
    worst
}

fn candidates(nt: usize, np: usize) -> Vec<(f64, f64)> {
    let tmax = 89f64.to_radians();
    let mut out = Vec::new();
    for i in 0..nt {
        for j in 0..np {
            let t = -tmax + 2.0 * tmax * i as f64 / (nt - 1) as f64;
            out.push((t, -PI + 2.0 * PI * j as f64 / np as f64));
        }
    }
    out
}

fn compare_orientation(
    what: &str,
    cpu: &mut CpuField,
    gpu: &mut GpuField,
    s: &Sensor,
    balls: &[Ball],
) -> f64 {
    let cands = candidates(19, 36);
    let c = cpu.orientation_scores(s, balls, &cands).unwrap();
    let g = gpu.orientation_scores(s, balls, &cands).unwrap();
    assert_eq!(g.len(), 684);
    let max = c.iter().cloned().fold(0.0f64, f64::max);
    let min = c.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(
        max > 0.0 && max > 1.5 * min,
        "{what}: degenerate scores {min}..{max}"
    );
    let mut worst = 0.0f64;
    for (k, (c, g)) in c.iter().zip(&g).enumerate() {
        let rel = (c - g).abs() / max;
        worst = worst.max(rel);
        assert!(
            rel <= RTOL_SCORES,
            "{what}: candidate {k}: cpu {c} gpu {g} (max {max})"
        );
    }
    // The GPU's choice scores within tolerance of the CPU's best.
    let best_g = (0..g.len()).max_by(|&a, &b| g[a].total_cmp(&g[b])).unwrap();
    assert!(
        c[best_g] >= max * (1.0 - 2e-4),
        "{what}: GPU argmax {best_g} scores {} of {max}",
        c[best_g]
    );
    worst
}

#[test]
fn parity_h1() {
    let g = grid([42, 36, 30], 1.0, [-3.0, 2.0, 1.0]);
    run_parity("h=1", &g, 0.5, 6, 11, &GpuOptions::default());
}

#[test]
fn parity_h_half_far_origin_inexact_target() {
    // Origin 100 m away (world coordinates lose f32 digits) and C* = 0.3.
    let g = grid([40, 36, 30], 0.5, [100.0, -57.0, 20.0]);
    run_parity("h=0.5", &g, 0.3, 2, 12, &GpuOptions::default());
}

#[test]
fn parity_chunked_bindings() {
    // Force bindings of 7 z-slabs: the 30 slabs span 5 chunk buffers.
    let g = grid([40, 36, 30], 1.0, [0.0, 0.0, 0.0]);
    let opts = GpuOptions {
        max_binding_bytes: Some(4 * 40 * 36 * 7 + 100),
    };
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let q = random_field(&mut rng, &g, 0.0, 1.0);
    let Some(f) = open_gpu(&g, 0.5, 2, &q, &opts) else {
        return;
    };
    assert_eq!(f.chunk_plan().chunks, 5);
    assert_eq!(f.chunk_plan().chunk_len, 40 * 36 * 7);
    drop(f);
    run_parity("chunked", &g, 0.5, 2, 13, &opts);
}

#[test]
fn refuses_a_slab_larger_than_a_binding() {
    let g = grid([40, 36, 30], 1.0, [0.0; 3]);
    let Some(sel) = test_adapter_or_skip() else {
        return;
    };
    let opts = GpuOptions {
        max_binding_bytes: Some(4 * 40 * 36 - 4),
    };
    let e = GpuField::with_options(g, 0.5, 2, None, &sel, &opts)
        .err()
        .expect("refused")
        .to_string();
    assert!(e.contains("5760 bytes"), "{e}");
}

/// E stays meaningful near full coverage: a field within 2e-4 of C* (40 % of
/// the voxels already covered), E/E0 ≈ 1e-11, compared through several deposits.
#[test]
fn small_error_incremental_and_full() {
    let g = grid([42, 36, 30], 1.0, [0.0; 3]);
    let target = 0.3;
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let q0: Vec<f32> = (0..g.len())
        .map(|_| {
            if rng.random_bool(0.4) {
                (target + rng.random_range(0.0..0.1)) as f32
            } else {
                (target - rng.random_range(0.0..2e-4)) as f32
            }
        })
        .collect();
    let Some(mut gpu) = open_gpu(&g, target, 6, &q0, &GpuOptions::default()) else {
        return;
    };
    let mut cpu = CpuField::new(g.clone(), target, 6, Some(q0));
    let e_empty = g.volume() * target.powi(3);
    let mut ag = agents(&mut rng, &g, 3, 8.0);
    for step in 0..6 {
        let v = views(&mut rng, &ag);
        // Kernel parity of the terms on a nearly covered field, then E.
        let (tc, _) = terms_both(
            &format!("small E step {step}"),
            target,
            6,
            &mut cpu,
            &mut gpu,
            &v,
        );
        // Asking again, with no deposit in between, gives the same terms.
        let tg = gpu.local_terms(&v).unwrap();
        let rel = (tg.error - tc.error).abs() / tc.error;
        eprintln!(
            "step {step}: E/E0 cpu {:.6e} gpu {:.6e} (rel {rel:.1e})",
            tc.error / e_empty,
            tg.error / e_empty
        );
        assert!(tc.error / e_empty < 1e-9);
        assert!(
            rel <= RTOL_E,
            "step {step}: E cpu {} gpu {}",
            tc.error,
            tg.error
        );
        let sensors: Vec<Sensor> = ag.iter().map(|(s, _)| *s).collect();
        // Tiny deposits: most touched voxels stay just under C*.
        cpu.deposit(&sensors, 1e-5).unwrap();
        gpu.deposit(&sensors, 1e-5).unwrap();
        moved(&mut rng, &mut ag, 2.0);
    }
    let ec = cpu.recompute_error().unwrap();
    let eg = gpu.recompute_error().unwrap();
    eprintln!(
        "full: E/E0 cpu {:.6e} gpu {:.6e}",
        ec / e_empty,
        eg / e_empty
    );
    assert!(ec / e_empty < 1e-10);
    assert!((eg - ec).abs() <= RTOL_E * ec, "full E cpu {ec} gpu {eg}");
    let v = views(&mut rng, &ag);
    let (tc, tg) = (cpu.local_terms(&v).unwrap(), gpu.local_terms(&v).unwrap());
    assert!((tg.error - tc.error).abs() <= RTOL_E * tc.error);
    // E is a function of Q alone: a field restarted from the saved Q agrees bit for bit.
    let q = gpu.read_field().unwrap();
    let mut again = open_gpu(&g, target, 6, &q, &GpuOptions::default()).unwrap();
    let ta = again.local_terms(&v).unwrap();
    assert_eq!(ta.error.to_bits(), tg.error.to_bits());
    assert_eq!(ta.agents, tg.agents);
}

/// Subdomain sums with full subdomains (by the field and by balls) and partial ones.
#[test]
fn subdomain_sums_full_flags() {
    let g = grid([36, 36, 24], 1.0, [5.0, 5.0, 0.0]);
    let side = 6;
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut q = random_field(&mut rng, &g, 0.0, 0.9);
    // Subdomains with even index along x are made full by the field.
    for k in 0..24 {
        for j in 0..36 {
            for i in 0..36 {
                if (i / side) % 2 == 0 && (j / side) < 2 {
                    q[g.index(i, j, k)] = 0.5 + rng.random_range(0.0..0.3);
                }
            }
        }
    }
    let Some(mut gpu) = open_gpu(&g, 0.5, side, &q, &GpuOptions::default()) else {
        return;
    };
    let mut cpu = CpuField::new(g.clone(), 0.5, side, Some(q));
    let balls = vec![
        Ball {
            centre: [23.0, 23.0, 12.0],
            radius: 11.0,
        },
        Ball {
            centre: [30.0, 12.0, 5.0],
            radius: 4.2,
        },
    ];
    let c = cpu.subdomain_sums(&balls).unwrap();
    let full = c.iter().filter(|s| s.full).count();
    assert!(
        full > 10 && full < c.len() / 2,
        "{full} of {} full",
        c.len()
    );
    compare_sums("sums", &mut cpu, &mut gpu, &balls);
}

/// Adapter listing sees at least the adapter the tests run on, and `info` names it.
#[test]
fn adapters_and_info() {
    let Some(sel) = test_adapter_or_skip() else {
        return;
    };
    let list = covsim::field::gpu::list_adapters();
    assert!(!list.is_empty());
    for a in &list {
        eprintln!("adapter: {a}");
    }
    let g = grid([12, 12, 12], 1.0, [0.0; 3]);
    let f = GpuField::new(g, 0.5, 6, None, &sel).unwrap();
    let info = f.info();
    assert_eq!(info.backend, "gpu");
    assert!(
        info.adapter.ends_with(']') && info.adapter.contains(" ["),
        "{}",
        info.adapter
    );
    assert!(list.iter().any(|a| a.label() == info.adapter));
}

/// A grid beyond u32 voxel indices is refused up front, before any allocation
/// (no adapter needed).
#[test]
fn refuses_more_voxels_than_it_indexes() {
    let g = grid([2000, 2000, 1100], 0.1, [0.0; 3]);
    let sel = covsim::field::gpu::AdapterSelector::any();
    let e = GpuField::new(g, 0.5, 100, None, &sel)
        .err()
        .expect("refused")
        .to_string();
    assert!(e.contains("4400000000 voxels"), "{e}");
}
