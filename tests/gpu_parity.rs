//! Kernel parity: every GPU kernel against its CPU twin (`src/field/cpu.rs`) on
//! random fields and random agent states, with map-augmentation balls and
//! overlapping footprints, at h = 1 and h = 0.5, on a grid whose origin is far
//! from 0 (f32 coordinates), with a target that f32 cannot hold exactly, and
//! with the field split across several bindings.
//!
//! Tolerances (the GPU computes in f32 and sums workgroup partials in f64; the
//! CPU computes in f64), each with the worst value seen on llvmpipe:
//! - local terms, the 7 reductions, under each quadrature (`Quadrature::ALL`,
//!   the same tolerance): |Δ| ≤ 1e-6 |value| + 5e-5 Σ|term| (7e-6; by parts
//!   4e-6), against the CPU kernel run on exactly the GPU's field (a1..a5 are
//!   sums with cancellation, docs/model.md §8, so they are judged against Σ|term|, the
//!   sum of the absolute values of the quadrature's own integrands: `h'∇_pS`
//!   etc. for midpoint, `S∇h'` etc. over D and its ghost layer for by parts);
//!   with footprints across faces of D and augmentation balls cutting them;
//! - field after several deposits: per voxel |ΔQ| ≤ 1e-6 + 2e-6 |Q| (1e-6 abs.);
//! - E, incremental each step and full: relative 1e-6 (5e-8), including a field
//!   at E/E0 ≈ 4e-11;
//! - subdomain sums: covered relative 2e-6 (2e-7), full flags identical;
//! - orientation scores, a 19 × 36 batch: |Δ| ≤ 2e-6 × the batch's best (1e-7);
//! - Lloyd's cell moments (`voronoi_moments`), whole cells and limited
//!   ranges: |Δ| ≤ 2e-5 of the cell's need times its extent (masses: of the
//!   need), and the nearest need's distance within 1e-4 m.
//!
//! Without an adapter the tests print why they skip (see
//! `covsim::field::gpu::test_adapter_or_skip`); with `COVSIM_REQUIRE_GPU=1` they fail.

use std::f64::consts::PI;

use covsim::field::cpu::CpuField;
use covsim::field::footprint::for_each_in_ball;
use covsim::field::gpu::{test_adapter_or_skip, GpuField, GpuOptions, WorkgroupSpread};
use covsim::field::reference::{centre_of, deficit, grad_h_prime, in_grid};
use covsim::field::{AgentView, Ball, CoverageField, Grid, StepTerms};
use covsim::model::coverage::{penalty_prime, penalty_second, LocalIntegrals};
use covsim::model::lloyd::{CellMoments, Site};
use covsim::model::quadrature::{by_parts_terms, pitch_axis, Quadrature};
use covsim::model::sensing::{sensing, sensing_grad, Sensor};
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
/// Lloyd's moments, relative to the cell's need (and its extent for first
/// moments).
const RTOL_VORONOI: f64 = 2e-5;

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
    li.to_array()
}

/// `Σ |term|` of each of the 7 reductions of `quad` over the footprint
/// (times h³): the scale of the f32 rounding of the GPU's terms.
fn l1_terms(g: &Grid, q: &[f32], target: f64, v: &AgentView, quad: Quadrature) -> [f64; 7] {
    match quad {
        Quadrature::Midpoint => l1_midpoint(g, q, target, v),
        Quadrature::ByParts => l1_by_parts(g, q, target, v, false),
    }
}

/// [`l1_terms`] of the midpoint form (`local_terms_one`): `Σ|h'∇_pS|`, ….
fn l1_midpoint(g: &Grid, q: &[f32], target: f64, v: &AgentView) -> [f64; 7] {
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
        let h1 = penalty_prime(w);
        let t = [
            h1 * d.dp[0],
            h1 * d.dp[1],
            h1 * d.dp[2],
            h1 * d.dtheta,
            h1 * d.dpsi,
            penalty_second(w) * d.s * d.s,
            h1 * d.s,
        ];
        for k in 0..7 {
            m[k] += t[k].abs();
        }
    });
    m.map(|x| x * g.cell_volume())
}

/// [`l1_terms`] of the by-parts form (`local_terms_reference`): `Σ|S g|`,
/// `Σ|S ω_Θ·(r⃗ × g)|`, `Σ|S ẑ·(r⃗ × g)|` over the voxels of D and its ghost
/// layer, `Σ|h''S²|`, `Σ|h'S|` over D; with `ghost_only` the first five over
/// the ghost layer alone (and the last two zero).
fn l1_by_parts(g: &Grid, q: &[f32], target: f64, v: &AgentView, ghost_only: bool) -> [f64; 7] {
    let s = &v.sensor;
    let pitch = pitch_axis(s.psi);
    let span = |a: usize| {
        let lo = ((s.p[a] - s.range - g.min[a]) / g.h).floor() as i64 - 1;
        let hi = ((s.p[a] + s.range - g.min[a]) / g.h).ceil() as i64 + 1;
        let n = g.n[a] as i64;
        lo.clamp(-1, n)..=hi.clamp(-1, n)
    };
    let mut m = [0.0f64; 7];
    for k in span(2) {
        for j in span(1) {
            for i in span(0) {
                let u = [i, j, k];
                let x = centre_of(g, u);
                let sv = sensing(s, x);
                let inside = in_grid(g, u);
                if sv <= 0.0 || (ghost_only && inside) {
                    continue;
                }
                if inside {
                    let w = deficit(g, q, target, &v.balls, u);
                    if w > 0.0 {
                        m[5] += (penalty_second(w) * sv * sv).abs();
                        m[6] += (penalty_prime(w) * sv).abs();
                    }
                }
                let gr = grad_h_prime(g, q, target, &v.balls, u);
                let r = [x[0] - s.p[0], x[1] - s.p[1], x[2] - s.p[2]];
                let (gp, th, ps) = by_parts_terms(sv, gr, r, pitch);
                for a in 0..3 {
                    m[a] += gp[a].abs();
                }
                m[3] += th.abs();
                m[4] += ps.abs();
            }
        }
    }
    m.map(|x| x * g.cell_volume())
}

const NAMES: [&str; 7] = [
    "grad_x", "grad_y", "grad_z", "d_theta", "d_psi", "a0", "h1_s",
];

/// Worst errors seen: of each local term relative to its `Σ|term|`, per
/// quadrature (in `Quadrature::ALL` order), and the relative error of E.
#[derive(Clone, Copy, Debug, Default)]
struct Worst {
    terms: [[f64; 7]; 2],
    e: f64,
}

impl Worst {
    fn merge(&mut self, o: &Worst) {
        for (a, b) in self.terms.iter_mut().zip(&o.terms) {
            for (x, y) in a.iter_mut().zip(b) {
                *x = x.max(*y);
            }
        }
        self.e = self.e.max(o.e);
    }

    /// The worst over the terms of every quadrature.
    fn terms_max(&self) -> f64 {
        self.terms.iter().flatten().cloned().fold(0.0, f64::max)
    }

    /// Per quadrature and component, for the log.
    fn report(&self) -> String {
        Quadrature::ALL
            .iter()
            .zip(&self.terms)
            .map(|(q, t)| {
                let c: Vec<String> = NAMES
                    .iter()
                    .zip(t)
                    .map(|(n, x)| format!("{n} {x:.1e}"))
                    .collect();
                format!("{q}: {}", c.join(", "))
            })
            .collect::<Vec<_>>()
            .join("; ")
    }
}

fn quad_index(q: Quadrature) -> usize {
    Quadrature::ALL.iter().position(|&x| x == q).unwrap()
}

/// Compares the local terms and E; returns the worst error of each term
/// relative to `Σ|term|` and the relative error of E; panics beyond the tolerances.
fn compare_terms(what: &str, cpu: &StepTerms, gpu: &StepTerms, l1: &[[f64; 7]]) -> ([f64; 7], f64) {
    assert_eq!(cpu.agents.len(), gpu.agents.len());
    let mut worst = [0.0f64; 7];
    for (a, (c, g)) in cpu.agents.iter().zip(&gpu.agents).enumerate() {
        let (c, g) = (comps(c), comps(g));
        for k in 0..7 {
            let diff = (g[k] - c[k]).abs();
            let rel = diff / l1[a][k].max(1e-300);
            worst[k] = worst[k].max(rel);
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

/// The local terms of `v` on the GPU under each quadrature, compared with the
/// CPU kernel under the same quadrature on exactly the GPU's field (kernel
/// parity, tight), and E with that of the CPU twin `cpu`, which ran the same
/// deposits on its own f64-rounded field. Returns the CPU twin's terms under
/// the last quadrature of `Quadrature::ALL`, in which both fields are left.
fn terms_both(
    what: &str,
    target: f64,
    side: usize,
    cpu: &mut CpuField,
    gpu: &mut GpuField,
    v: &[AgentView],
) -> (StepTerms, Worst) {
    let g = cpu.grid().clone();
    let mut reference = None;
    let mut worst = Worst::default();
    let mut last = None;
    for quad in Quadrature::ALL {
        gpu.set_quadrature(quad);
        cpu.set_quadrature(quad);
        let tg = gpu.local_terms(v).unwrap();
        let tc = cpu.local_terms(v).unwrap();
        // The GPU's field once its pending deposit has run.
        let reference = reference.get_or_insert_with(|| {
            let q = gpu.read_field().unwrap();
            CpuField::new(g.clone(), target, side, Some(q)).unwrap()
        });
        reference.set_quadrature(quad);
        let l1: Vec<[f64; 7]> = v
            .iter()
            .map(|v| l1_terms(&g, reference.values(), target, v, quad))
            .collect();
        let tr = reference.local_terms(v).unwrap();
        let (wt, we) = compare_terms(&format!("{what} ({quad})"), &tr, &tg, &l1);
        let e_rel = (tg.error - tc.error).abs() / tc.error;
        assert!(
            e_rel <= RTOL_E,
            "{what}: E of the CPU twin {} gpu {} (rel {e_rel:.2e})",
            tc.error,
            tg.error
        );
        worst.terms[quad_index(quad)] = wt;
        worst.e = worst.e.max(we).max(e_rel);
        last = Some(tc);
    }
    (last.unwrap(), worst)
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
    let mut cpu = CpuField::new(g.clone(), target, side, Some(q0.clone())).unwrap();
    let e0c = cpu.recompute_error().unwrap();
    let e0g = gpu.recompute_error().unwrap();
    assert!(
        (e0g - e0c).abs() <= RTOL_E * e0c,
        "{what}: E0 cpu {e0c} gpu {e0g}"
    );

    let mut ag = agents(&mut rng, g, 5, 6.0 * g.h.max(0.7));
    let dt = 0.4;
    let mut worst = Worst::default();
    for step in 0..5 {
        let v = views(&mut rng, &ag);
        let (tc, w) = terms_both(
            &format!("{what} step {step}"),
            target,
            side,
            &mut cpu,
            &mut gpu,
            &v,
        );
        assert!(tc.agents.iter().any(|a| a.h1_s > 0.0 && a.grad_p[0] != 0.0));
        worst.merge(&w);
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
    let (_, w) = terms_both(
        &format!("{what} final"),
        target,
        side,
        &mut cpu,
        &mut gpu,
        &v,
    );
    worst.merge(&w);
    let (wt, we) = (worst.terms_max(), worst.e);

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
    let wv = compare_voronoi(what, &mut cpu, &mut gpu, &ag);
    eprintln!(
        "{what}: worst rel. local terms {wt:.2e}, E {we:.2e} (full {wef:.2e}), |ΔQ| {wf:.2e}, \
         covered {ws:.2e}, orientation {wo:.2e}, Lloyd {wv:.2e}; chunks {:?}",
        gpu.chunk_plan()
    );
    eprintln!("{what}: worst rel. local terms {}", worst.report());
}

/// Lloyd's assignment with the agents as sites (whole cells and limited
/// ranges), GPU against CPU; returns the worst relative difference.
fn compare_voronoi(
    what: &str,
    cpu: &mut CpuField,
    gpu: &mut GpuField,
    ag: &[(Sensor, f64)],
) -> f64 {
    let sites: Vec<Site> = ag
        .iter()
        .enumerate()
        .map(|(i, (s, _))| Site {
            p: s.p,
            near: s.range * (0.6 + 0.3 * i as f64),
            view: s.range,
        })
        .collect();
    let ext = |m: &CellMoments| m.mass.max(m.near_mass);
    let mut worst = 0.0f64;
    for whole in [true, false] {
        let c = cpu.voronoi_moments(&sites, whole).unwrap();
        let g = gpu.voronoi_moments(&sites, whole).unwrap();
        assert!(
            c.iter().any(|m| m.near_mass > 0.0),
            "{what}: no need near any site"
        );
        for (i, (a, b)) in c.iter().zip(&g).enumerate() {
            let span = 100.0 * ext(a) + 1e-9;
            let pairs = [
                (a.mass, b.mass, ext(a) + 1e-9),
                (a.near_mass, b.near_mass, ext(a) + 1e-9),
                (a.first[0], b.first[0], span),
                (a.first[1], b.first[1], span),
                (a.first[2], b.first[2], span),
                (a.near_first[0], b.near_first[0], span),
                (a.near_first[1], b.near_first[1], span),
                (a.near_first[2], b.near_first[2], span),
                (a.view[0], b.view[0], ext(a) + 1e-9),
                (a.view[1], b.view[1], ext(a) + 1e-9),
                (a.view[2], b.view[2], ext(a) + 1e-9),
            ];
            for (k, (x, y, scale)) in pairs.into_iter().enumerate() {
                let rel = (x - y).abs() / scale;
                worst = worst.max(rel);
                assert!(
                    rel <= RTOL_VORONOI,
                    "{what}: site {i} moment {k} (whole {whole}): cpu {x} gpu {y}"
                );
            }
            match (a.nearest, b.nearest) {
                (Some(x), Some(y)) => {
                    let d = |v: [f64; 3]| {
                        (0..3)
                            .map(|k| (v[k] - sites[i].p[k]).powi(2))
                            .sum::<f64>()
                            .sqrt()
                    };
                    assert!(
                        (d(x) - d(y)).abs() < 1e-4,
                        "{what}: site {i} nearest {x:?} vs {y:?}"
                    );
                }
                (x, y) => assert_eq!(x, y, "{what}: site {i} nearest"),
            }
        }
    }
    worst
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
fn parity_under_both_workgroup_spreads() {
    // The adapter's kind picks one spread; force each, so that both dispatch
    // shapes are checked on any adapter: one workgroup per 256 voxels of a box
    // (each invocation takes one voxel), or 4 per agent and 1 per candidate
    // (each invocation walks several voxels of the box).
    let g = grid([42, 36, 30], 1.0, [-3.0, 2.0, 1.0]);
    for (what, spread) in [
        ("hardware spread", WorkgroupSpread::HARDWARE),
        ("CPU-adapter spread", WorkgroupSpread::CPU_ADAPTER),
    ] {
        let opts = GpuOptions {
            spread: Some(spread),
            ..GpuOptions::default()
        };
        run_parity(what, &g, 0.5, 6, 14, &opts);
    }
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
        ..GpuOptions::default()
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
        ..GpuOptions::default()
    };
    let e = GpuField::with_options(g, 0.5, 2, None, &sel, &opts)
        .err()
        .expect("refused")
        .to_string();
    assert!(e.contains("5760 bytes"), "{e}");
}

/// The local terms of `views` on a GPU field and a CPU field holding the same
/// `q`, under each quadrature; panics beyond the tolerances, returns the worst errors.
fn local_parity(
    what: &str,
    g: &Grid,
    target: f64,
    q: &[f32],
    views: &[AgentView],
) -> Option<(Worst, [StepTerms; 2])> {
    let mut gpu = open_gpu(g, target, 2, q, &GpuOptions::default())?;
    let mut cpu = CpuField::new(g.clone(), target, 2, Some(q.to_vec())).unwrap();
    let mut worst = Worst::default();
    let mut out = Vec::new();
    for quad in Quadrature::ALL {
        gpu.set_quadrature(quad);
        cpu.set_quadrature(quad);
        let tg = gpu.local_terms(views).unwrap();
        let tc = cpu.local_terms(views).unwrap();
        let l1: Vec<[f64; 7]> = views
            .iter()
            .map(|v| l1_terms(g, q, target, v, quad))
            .collect();
        let (wt, we) = compare_terms(&format!("{what} ({quad})"), &tc, &tg, &l1);
        worst.terms[quad_index(quad)] = wt;
        worst.e = worst.e.max(we);
        out.push(tg);
    }
    eprintln!("{what}: worst rel. local terms {}", worst.report());
    let out: [StepTerms; 2] = out.try_into().ok().unwrap();
    Some((worst, out))
}

fn sensor(p: [f64; 3], theta: f64, psi: f64, range: f64, alpha_deg: f64) -> Sensor {
    Sensor {
        p,
        theta,
        psi,
        range,
        half_angle: alpha_deg.to_radians(),
    }
}

/// By parts, footprints across faces, edges and a corner of D: the ghost layer
/// (the jump of the zero-extended `h'` at ∂D) carries a good share of the
/// gradient terms, and the GPU's ghost voxels agree with the reference's. One
/// apex sits just outside D with a single ghost voxel in range, where the
/// midpoint terms vanish and only the by-parts face term is left.
#[test]
fn parity_footprint_across_faces_of_d() {
    for (h, seed) in [(1.0, 31u64), (0.5, 32)] {
        let min = [10.0, -5.0, 3.0];
        let n = if h < 1.0 { [40, 36, 32] } else { [30, 26, 22] };
        let g = grid(n, h, min);
        let target = 0.5;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut q = random_field(&mut rng, &g, 0.0, 0.8 * target as f32 * 2.0);
        // Under C* next to the lone ghost voxel of the last agent.
        q[g.index(0, 10, 7)] = 0.1;
        let ext: [f64; 3] = std::array::from_fn(|a| n[a] as f64 * h);
        let mid: [f64; 3] = std::array::from_fn(|a| min[a] + 0.5 * ext[a]);
        let r = 8.0 * h.max(0.7);
        let views: Vec<AgentView> = vec![
            // Three voxels inside the face x = min, looking out through it.
            sensor(
                [min[0] + 3.1 * h, mid[1] + 0.3, mid[2] - 0.2],
                0.1,
                PI,
                r,
                60.0,
            ),
            // Outside D below the face y = min, looking in, tilted: a cap in D.
            sensor([mid[0], min[1] - 4.4 * h, mid[2]], 0.3, 0.5 * PI, r, 75.0),
            // Near the far corner, looking out along the diagonal and up.
            sensor(
                [
                    min[0] + ext[0] - 2.3 * h,
                    min[1] + ext[1] - 1.7 * h,
                    min[2] + ext[2] - 2.6 * h,
                ],
                -0.5,
                0.25 * PI,
                r,
                90.0,
            ),
            // On the face z = min, looking along it and a little down, a ball cutting it.
            sensor([mid[0] - 1.0, mid[1], min[2] + 0.2 * h], 0.3, 0.3, r, 60.0),
            // Just outside x = min on a row of voxel centres: one ghost voxel in range.
            sensor(
                [min[0] - 0.6 * h, min[1] + 10.5 * h, min[2] + 7.5 * h],
                0.0,
                0.0,
                0.8 * h,
                60.0,
            ),
        ]
        .into_iter()
        .enumerate()
        .map(|(i, s)| AgentView {
            sensor: s,
            balls: if i == 3 {
                vec![Ball {
                    centre: [s.p[0] + 0.4 * r, s.p[1] - 0.2 * r, s.p[2]],
                    radius: 0.4 * r,
                }]
            } else {
                Vec::new()
            },
        })
        .collect();
        // The case is what it claims: the ghost layer carries a share of Σ|S g|.
        for (i, v) in views.iter().enumerate() {
            let all = l1_by_parts(&g, &q, target, v, false);
            let ghost = l1_by_parts(&g, &q, target, v, true);
            let share = ghost[..3].iter().sum::<f64>() / all[..3].iter().sum::<f64>();
            eprintln!("h={h} agent {i}: ghost share of Σ|S g| {share:.3}");
            assert!(share > 0.02, "h={h} agent {i}: ghost share {share}");
        }
        let what = format!("faces h={h}");
        let Some((_, [by_parts, midpoint])) = local_parity(&what, &g, target, &q, &views) else {
            return;
        };
        assert_eq!(Quadrature::ALL[0], Quadrature::ByParts);
        // The apex outside D with one ghost voxel in range: no midpoint term, and
        // by parts grad_p = S (h'(voxel 0) − 0) / 2h along +x only (times h³).
        let (m, b) = (&midpoint.agents[4], &by_parts.agents[4]);
        assert_eq!(comps(m), [0.0; 7], "{what}");
        let (x, y, z) = (b.grad_p[0], b.grad_p[1], b.grad_p[2]);
        assert!(x > 0.0 && y == 0.0 && z == 0.0, "{what}: {:?}", b.grad_p);
        assert_eq!((b.a0, b.h1_s), (0.0, 0.0), "{what}");
    }
}

/// Augmentation balls whose surfaces cut the footprint (one around the axis
/// half-way out, one holding the apex, one off to a side), under each
/// quadrature: by parts, the cut is a jump of `h'` that the central
/// differences see from both sides.
#[test]
fn parity_augmentation_ball_cuts_the_footprint() {
    let g = grid([40, 36, 30], 1.0, [-20.0, 4.0, 100.0]);
    let target = 0.3;
    let mut rng = ChaCha8Rng::seed_from_u64(41);
    let q = random_field(&mut rng, &g, 0.0, 0.8 * target as f32 * 2.0);
    let c = [0.0, 22.0, 115.0];
    let r = 9.0;
    let axis = |t: f64, p: f64| covsim::model::sensing::camera_axis(t, p);
    // (Θ, Ψ, α, ball centre along the axis and across it in units of R, radius
    // in R): half-way along the axis, at the apex, off the axis.
    let cases = [
        (0.2, 0.4, 75.0, 0.5, [0.0; 3], 0.35),
        (-0.7, 2.0, 60.0, 0.0, [0.0; 3], 0.5),
        (1.0, -2.5, 90.0, 0.4, [0.3, -0.4, 0.2], 0.45),
    ];
    let views: Vec<AgentView> = cases
        .iter()
        .enumerate()
        .map(|(i, &(theta, psi, alpha, along, across, rad))| {
            let p = [
                c[0] + 3.0 * i as f64 - 3.0,
                c[1] + 1.7 * i as f64,
                c[2] - 0.4,
            ];
            let a = axis(theta, psi);
            let centre = std::array::from_fn(|k| p[k] + r * (along * a[k] + across[k]));
            AgentView {
                sensor: sensor(p, theta, psi, r, alpha),
                balls: vec![Ball {
                    centre,
                    radius: rad * r,
                }],
            }
        })
        .collect();
    // Each ball holds part of the footprint's voxels, not all, not none.
    for (i, v) in views.iter().enumerate() {
        let (mut inside, mut total) = (0usize, 0usize);
        for_each_in_ball(&g, v.sensor.p, v.sensor.range, |_, x| {
            if sensing(&v.sensor, x) > 0.0 {
                total += 1;
                inside += v.balls[0].contains(x) as usize;
            }
        });
        let f = inside as f64 / total as f64;
        eprintln!("agent {i}: {inside} of {total} footprint voxels in the ball");
        assert!(
            f > 0.05 && f < 0.8,
            "agent {i}: ball holds {f:.2} of the footprint"
        );
    }
    local_parity("ball cuts", &g, target, &q, &views);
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
    let mut cpu = CpuField::new(g.clone(), target, 6, Some(q0)).unwrap();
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
    for quad in Quadrature::ALL {
        gpu.set_quadrature(quad);
        again.set_quadrature(quad);
        let tg = gpu.local_terms(&v).unwrap();
        let ta = again.local_terms(&v).unwrap();
        assert_eq!(ta.error.to_bits(), tg.error.to_bits());
        assert_eq!(ta.agents, tg.agents, "{quad}");
    }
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
    let mut cpu = CpuField::new(g.clone(), 0.5, side, Some(q)).unwrap();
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
    assert_eq!(info.backend, covsim::field::Backend::Gpu);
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
