//! Occlusion on the GPU (issue 27 item 7, docs/model.md §12): the occluded
//! kernels against the CPU backend given the same `Clutter` (itself tested
//! against the plain reference loops in `tests/occlusion.rs`), at the
//! tolerances of `tests/gpu_parity.rs`:
//!
//! - the GPU's `V` bit for bit: its table of `V` (the WGSL DDA,
//!   shaders/visibility.wgsl) equals `model::visibility::visible_fixed` on
//!   every voxel it holds, from apexes anywhere, on lattice planes and at
//!   voxel centres included;
//! - the local terms under both quadratures, the deposits, `E` (incremental
//!   and full), the subdomain sums and the orientation scores on cluttered
//!   grids (h = 1 and h = 0.5 far from the origin with an inexact target),
//!   with agents beside, behind and above solids, open agents among them,
//!   augmentation balls, under both workgroup spreads and with the field in
//!   several bindings;
//! - solid voxels and voxels no pose sees hold exactly 0 on both backends;
//! - rays too long for the exact `u32` DDA are refused, naming the agent.
//!
//! Without an adapter the tests print why they skip; with
//! `COVSIM_REQUIRE_GPU=1` they fail.
#![allow(clippy::needless_range_loop)] // index loops over x/y/z read like the math

use std::f64::consts::{FRAC_PI_2, PI};
use std::sync::Arc;

use covsim::field::cpu::CpuField;
use covsim::field::gpu::{test_adapter_or_skip, GpuField, GpuOptions, WorkgroupSpread};
use covsim::field::occlusion::Occluder;
use covsim::field::reference::{centre_of, deficit, grad_weight, in_grid, Sight};
use covsim::field::{AgentView, Ball, CoverageField, Grid, StepTerms};
use covsim::model::clutter::Clutter;
use covsim::model::coverage::{penalty_prime, penalty_second};
use covsim::model::lloyd::Site;
use covsim::model::quadrature::{by_parts_terms, pitch_axis, Quadrature};
use covsim::model::sensing::{sensing, sensing_grad, Sensor};
use covsim::model::visibility::{fixed_point, visible_fixed};
use covsim::model::voxel_mask::VoxelMask;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The tolerances of tests/gpu_parity.rs.
const RTOL_TERMS: f64 = 1e-6;
const RTOL_L1: f64 = 5e-5;
const RTOL_E: f64 = 1e-6;
const RTOL_COVERED: f64 = 2e-6;
const RTOL_SCORES: f64 = 2e-6;

/// Two boxes, a thin wall, a floating slab and scattered voxels, in voxel
/// units of `n`; a region that leaves out a slab of free voxels (not
/// active, but seen and deposited on).
fn clutter(n: [usize; 3], seed: u64) -> Clutter {
    let mut s = seed | 1;
    let f = |a: usize, x: f64| (x * n[a] as f64) as usize;
    let solid = VoxelMask::from_fn(n, |i, j, k| {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (f(0, 0.27)..f(0, 0.4)).contains(&i) && (f(1, 0.2)..f(1, 0.5)).contains(&j) && k < f(2, 0.6)
            || (f(0, 0.6)..f(0, 0.9)).contains(&i)
                && j == f(1, 0.61)
                && (f(2, 0.15)..f(2, 0.8)).contains(&k)
            || (f(0, 0.1)..f(0, 0.2)).contains(&i)
                && (f(1, 0.7)..f(1, 0.9)).contains(&j)
                && (f(2, 0.4)..f(2, 0.6)).contains(&k)
            || s.is_multiple_of(41) && k >= f(2, 0.5)
    });
    let mut active = solid.complement();
    active.and_not(&VoxelMask::from_fn(n, |_, j, k| {
        j < n[1] / 10 && k > n[2] / 2
    }));
    Clutter::new(solid, active).unwrap()
}

/// Covered and uncovered voxels mixed (so ∇u ≠ 0 at covered voxels next to
/// uncovered ones), values in the solid voxels too (both backends set them
/// to 0).
fn start_field(rng: &mut ChaCha8Rng, g: &Grid, target: f64) -> Vec<f32> {
    (0..g.len())
        .map(|_| {
            if rng.random_bool(0.3) {
                1.2 * target as f32
            } else {
                rng.random_range(0.0..target as f32)
            }
        })
        .collect()
}

/// Agents beside and behind the obstacles, looking at them, one far above
/// (open, on some grids), some with augmentation balls.
fn views(rng: &mut ChaCha8Rng, g: &Grid) -> Vec<AgentView> {
    let ext: [f64; 3] = std::array::from_fn(|a| g.n[a] as f64 * g.h);
    let at = |u: [f64; 3]| -> [f64; 3] { std::array::from_fn(|a| g.min[a] + u[a] * ext[a]) };
    let r = 8.0 * g.h.max(0.7);
    let places = [
        [0.05, 0.4, 0.5],
        [0.5, 0.35, 0.3],
        [0.9, 0.5, 0.3],
        [0.7, 0.85, 0.45],
        [0.12, 0.6, 0.5],
        [0.33, 0.1, 0.75],
    ];
    places
        .iter()
        .enumerate()
        .map(|(a, &u)| {
            let s = Sensor {
                p: at(u),
                theta: rng.random_range(-0.8..0.8),
                psi: if a == 3 {
                    -FRAC_PI_2
                } else {
                    rng.random_range(-PI..PI)
                },
                range: r * [1.0, 0.8, 1.1, 0.9, 0.7, 1.0][a],
                half_angle: [FRAC_PI_2, 1.1, 2.2, 0.7, FRAC_PI_2, 1.4][a],
            };
            let balls = if a % 2 == 0 {
                vec![Ball {
                    centre: [s.p[0] + 0.3 * r, s.p[1] - 0.1 * r, s.p[2]],
                    radius: 0.4 * r,
                }]
            } else {
                Vec::new()
            };
            AgentView { sensor: s, balls }
        })
        .collect()
}

fn moved(rng: &mut ChaCha8Rng, views: &mut [AgentView], step: f64) {
    for v in views {
        for a in 0..3 {
            v.sensor.p[a] += rng.random_range(-step..step);
        }
        v.sensor.theta = (v.sensor.theta + rng.random_range(-0.2..0.2)).clamp(-1.5, 1.5);
        v.sensor.psi += rng.random_range(-0.3..0.3);
    }
}

/// `Σ |term|` of each of the 7 reductions among obstacles (the reference's
/// integrands: `u = V A h'`, by parts `S ∇u` on every footprint voxel).
fn l1_terms(
    g: &Grid,
    q: &[f32],
    target: f64,
    v: &AgentView,
    quad: Quadrature,
    c: &Clutter,
) -> [f64; 7] {
    let s = &v.sensor;
    let sight = Sight::new(g, c, s.p);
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
                let inside = in_grid(g, u);
                let counts = inside && sight.counts(g, u.map(|c| c as usize));
                let w = if counts {
                    deficit(g, q, target, &v.balls, u)
                } else {
                    -1.0
                };
                match quad {
                    Quadrature::Midpoint => {
                        if w <= 0.0 {
                            continue;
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
                    }
                    Quadrature::ByParts => {
                        let sv = sensing(s, x);
                        if sv <= 0.0 {
                            continue;
                        }
                        if w > 0.0 {
                            m[5] += penalty_second(w) * sv * sv;
                            m[6] += penalty_prime(w) * sv;
                        }
                        let gr = grad_weight(g, q, target, &v.balls, Some(&sight), u);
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
        }
    }
    m.map(|x| x * g.cell_volume())
}

const NAMES: [&str; 7] = [
    "grad_x", "grad_y", "grad_z", "d_theta", "d_psi", "a0", "h1_s",
];

/// The local terms on the GPU against the CPU backend holding exactly the
/// GPU's field (kernel parity), under `quad`; the worst error relative to
/// `Σ|term|`.
fn compare_terms(
    what: &str,
    g: &Grid,
    target: f64,
    c: &Arc<Clutter>,
    gpu: &mut GpuField,
    views: &[AgentView],
) -> f64 {
    let mut worst = 0.0f64;
    let q = gpu.read_field().unwrap();
    let mut cpu = CpuField::new(g.clone(), target, gpu_side(g), Some(q.clone())).unwrap();
    cpu.set_clutter(Some(c.clone())).unwrap();
    for quad in Quadrature::ALL {
        gpu.set_quadrature(quad);
        cpu.set_quadrature(quad);
        let tg: StepTerms = gpu.local_terms(views).unwrap();
        let tc: StepTerms = cpu.local_terms(views).unwrap();
        for (a, (x, y)) in tc.agents.iter().zip(&tg.agents).enumerate() {
            let l1 = l1_terms(g, &q, target, &views[a], quad, c);
            let (x, y) = (x.to_array(), y.to_array());
            for k in 0..7 {
                let diff = (x[k] - y[k]).abs();
                worst = worst.max(diff / l1[k].max(1e-300));
                assert!(
                    diff <= RTOL_TERMS * x[k].abs() + RTOL_L1 * l1[k],
                    "{what} ({quad}): agent {a} {}: cpu {} gpu {} (Σ|term| {})",
                    NAMES[k],
                    x[k],
                    y[k],
                    l1[k]
                );
            }
        }
        let e = (tg.error - tc.error).abs() / tc.error;
        assert!(e <= RTOL_E, "{what}: E cpu {} gpu {}", tc.error, tg.error);
    }
    worst
}

/// Subdomains of 2 voxels on every test grid.
fn gpu_side(_g: &Grid) -> usize {
    2
}

fn open_gpu(g: &Grid, target: f64, q: &[f32], opts: &GpuOptions) -> Option<GpuField> {
    let sel = test_adapter_or_skip()?;
    Some(
        GpuField::with_options(g.clone(), target, gpu_side(g), Some(q.to_vec()), &sel, opts)
            .expect("GPU field"),
    )
}

/// The simulation's pattern (terms, deposit) for a few steps with a double
/// deposit at other poses, then every query, on both backends given `c`.
fn run_parity(what: &str, g: &Grid, target: f64, c: Clutter, seed: u64, opts: &GpuOptions) {
    let c = Arc::new(c);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let q0 = start_field(&mut rng, g, target);
    let Some(mut gpu) = open_gpu(g, target, &q0, opts) else {
        return;
    };
    gpu.set_clutter(Some(c.clone())).unwrap();
    let side = gpu_side(g);
    let mut cpu = CpuField::new(g.clone(), target, side, Some(q0.clone())).unwrap();
    cpu.set_clutter(Some(c.clone())).unwrap();
    let e0c = cpu.recompute_error().unwrap();
    let e0g = gpu.recompute_error().unwrap();
    assert!((e0g - e0c).abs() <= RTOL_E * e0c, "{what}: E0 {e0c} {e0g}");

    let mut v = views(&mut rng, g);
    // Some agents must see through the clutter, at least one not.
    let occ = Occluder::new(g, c.clone());
    let open: Vec<bool> = v
        .iter()
        .map(|v| occ.open_around(g, v.sensor.p, v.sensor.range / g.h + 2.0))
        .collect();
    assert!(
        open.iter().filter(|&&o| !o).count() >= 4,
        "{what}: {open:?}"
    );
    let mut worst: f64 = 0.0;
    for step in 0..5 {
        worst = worst.max(compare_terms(
            &format!("{what} step {step}"),
            g,
            target,
            &c,
            &mut gpu,
            &v,
        ));
        let tc = cpu.local_terms(&v).unwrap();
        let tg = gpu.local_terms(&v).unwrap();
        let e = (tg.error - tc.error).abs() / tc.error;
        assert!(e <= RTOL_E, "{what} step {step}: E of the twins {e:.2e}");
        let sensors: Vec<Sensor> = v.iter().map(|v| v.sensor).collect();
        cpu.deposit(&sensors, 0.4).unwrap();
        gpu.deposit(&sensors, 0.4).unwrap();
        if step == 2 {
            moved(&mut rng, &mut v, 1.0);
            let sensors: Vec<Sensor> = v.iter().map(|v| v.sensor).collect();
            cpu.deposit(&sensors, 1.3).unwrap();
            gpu.deposit(&sensors, 1.3).unwrap();
        }
        moved(&mut rng, &mut v, 1.5 * g.h);
    }
    let fc = cpu.read_field().unwrap();
    let fg = gpu.read_field().unwrap();
    let mut changed = 0;
    let mut worst_q = 0.0f64;
    for i in 0..g.len() {
        let (a, b) = (fc[i], fg[i]);
        let d = (a as f64 - b as f64).abs();
        worst_q = worst_q.max(d);
        assert!(
            d <= 1e-6 + 2e-6 * a.abs() as f64,
            "{what}: voxel {i}: {a} {b}"
        );
        if c.solid().get(i) {
            assert_eq!(
                (a.to_bits(), b.to_bits()),
                (0, 0),
                "{what}: solid voxel {i}"
            );
        }
        changed += (a != q0[i] && !c.solid().get(i)) as usize;
    }
    assert!(changed > 500, "{what}: only {changed} voxels changed");
    let ec = cpu.recompute_error().unwrap();
    let eg = gpu.recompute_error().unwrap();
    assert!((eg - ec).abs() <= RTOL_E * ec, "{what}: full E {ec} {eg}");
    assert!(ec < e0c);
    // Subdomain sums, without and with balls.
    let balls: Vec<Ball> = v[0].balls.iter().chain(&v[2].balls).cloned().collect();
    for bs in [&[][..], &balls[..]] {
        let sc = cpu.subdomain_sums(bs).unwrap();
        let sg = gpu.subdomain_sums(bs).unwrap();
        assert!(sc.iter().any(|s| s.full) && sc.iter().any(|s| !s.full));
        for (j, (a, b)) in sc.iter().zip(&sg).enumerate() {
            assert_eq!(a.full, b.full, "{what}: subdomain {j} full flag");
            let rel = (a.covered - b.covered).abs() / a.covered.abs().max(1e-12);
            assert!(rel <= RTOL_COVERED, "{what}: subdomain {j}: {a:?} {b:?}");
        }
    }
    // Orientation scores of the agents the clutter matters for.
    let cands: Vec<(f64, f64)> = (0..19)
        .flat_map(|i| {
            (0..36).map(move |j| {
                let t = 89f64.to_radians() * (i as f64 / 9.0 - 1.0);
                (t, -PI + 2.0 * PI * j as f64 / 36.0)
            })
        })
        .collect();
    let mut worst_s = 0.0f64;
    for (a, view) in v.iter().enumerate() {
        let sc = cpu
            .orientation_scores(&view.sensor, &view.balls, &cands)
            .unwrap();
        let sg = gpu
            .orientation_scores(&view.sensor, &view.balls, &cands)
            .unwrap();
        let max = sc.iter().cloned().fold(0.0, f64::max);
        if max == 0.0 {
            continue;
        }
        for (k, (x, y)) in sc.iter().zip(&sg).enumerate() {
            let rel = (x - y).abs() / max;
            worst_s = worst_s.max(rel);
            assert!(
                rel <= RTOL_SCORES,
                "{what}: agent {a} candidate {k}: {x} {y}"
            );
        }
    }
    let worst_v = compare_voronoi(what, g, &c, &mut cpu, &mut gpu, &v);
    eprintln!(
        "{what}: worst rel. local terms {worst:.2e}, |ΔQ| {worst_q:.2e}, scores {worst_s:.2e}, \
         Lloyd {worst_v:.2e}; {changed} voxels changed; chunks {:?}",
        gpu.chunk_plan()
    );
}

/// Lloyd's assignment among obstacles (the occluded `voronoi_moments`):
/// GPU against CPU, whole cells and limited ranges, and no solid or
/// inactive voxel the nearest need; the worst relative difference.
fn compare_voronoi(
    what: &str,
    g: &Grid,
    c: &Clutter,
    cpu: &mut CpuField,
    gpu: &mut GpuField,
    v: &[AgentView],
) -> f64 {
    let sites: Vec<Site> = v
        .iter()
        .map(|v| Site {
            p: v.sensor.p,
            near: v.sensor.range,
            view: v.sensor.range,
        })
        .collect();
    let mut worst = 0.0f64;
    for whole in [true, false] {
        let mc = cpu.voronoi_moments(&sites, whole).unwrap();
        let mg = gpu.voronoi_moments(&sites, whole).unwrap();
        assert!(
            mc.iter().any(|m| m.near_mass > 0.0),
            "{what}: no need near a site"
        );
        for (i, (a, b)) in mc.iter().zip(&mg).enumerate() {
            let ext = a.mass.max(a.near_mass) + 1e-9;
            let pairs = [
                (a.mass, b.mass, ext),
                (a.near_mass, b.near_mass, ext),
                (a.view[0], b.view[0], ext),
                (a.view[2], b.view[2], ext),
                (a.first[0], b.first[0], 100.0 * ext),
                (a.near_first[1], b.near_first[1], 100.0 * ext),
                (a.near_first[2], b.near_first[2], 100.0 * ext),
            ];
            for (k, (x, y, scale)) in pairs.into_iter().enumerate() {
                let rel = (x - y).abs() / scale;
                worst = worst.max(rel);
                assert!(
                    rel <= 2e-6,
                    "{what}: site {i} moment {k} (whole {whole}): {x} {y}"
                );
            }
            for x in [a.nearest, b.nearest].into_iter().flatten() {
                let k = |d: usize| ((x[d] - g.min[d]) / g.h).floor() as usize;
                assert!(
                    c.active().get(g.index(k(0), k(1), k(2))),
                    "{what}: site {i}: nearest need {x:?} inactive"
                );
            }
        }
    }
    worst
}

fn grid(n: [usize; 3], h: f64, min: [f64; 3]) -> Grid {
    Grid { min, h, n }
}

#[test]
fn occluded_parity_h1() {
    let g = grid([30, 28, 24], 1.0, [-3.0, 2.0, 1.0]);
    run_parity("h=1", &g, 0.5, clutter(g.n, 7), 21, &GpuOptions::default());
}

#[test]
fn occluded_parity_h_half_far_origin_inexact_target() {
    let g = grid([40, 36, 30], 0.5, [100.0, -57.0, 20.0]);
    run_parity(
        "h=0.5",
        &g,
        0.3,
        clutter(g.n, 9),
        22,
        &GpuOptions::default(),
    );
}

#[test]
fn occluded_parity_under_both_spreads_and_in_chunks() {
    let g = grid([30, 28, 24], 1.0, [0.0, 0.0, 0.0]);
    for (what, opts) in [
        (
            "hardware spread",
            GpuOptions {
                spread: Some(WorkgroupSpread::HARDWARE),
                ..GpuOptions::default()
            },
        ),
        (
            "CPU-adapter spread",
            GpuOptions {
                spread: Some(WorkgroupSpread::CPU_ADAPTER),
                ..GpuOptions::default()
            },
        ),
        (
            // Bindings of 5 z-slabs: the 24 slabs span 5 chunk buffers.
            "chunked",
            GpuOptions {
                max_binding_bytes: Some(4 * 30 * 28 * 5 + 100),
                ..GpuOptions::default()
            },
        ),
    ] {
        run_parity(what, &g, 0.5, clutter(g.n, 11), 23, &opts);
    }
}

/// The GPU's `V` is the reference's, bit for bit: every voxel of the table
/// the orientation search fills (the sight region's free voxels, all under
/// `C*` here) against `visible_fixed`, from random apexes, apexes on lattice
/// planes, at voxel centres and on the faces of `D`.
#[test]
fn the_gpu_sees_what_the_reference_sees() {
    let g = grid([28, 26, 22], 1.0, [0.0, 0.0, 0.0]);
    let c = Arc::new(clutter(g.n, 5));
    let solid = c.solid().clone();
    let everything = Arc::new(Clutter::new(solid.clone(), solid.complement()).unwrap());
    let Some(mut gpu) = open_gpu(&g, 0.5, &vec![0.0; g.len()], &GpuOptions::default()) else {
        return;
    };
    gpu.set_clutter(Some(everything)).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (mut checked, mut seen, mut tables) = (0usize, 0usize, 0usize);
    for t in 0..60 {
        let mut p: [f64; 3] = std::array::from_fn(|a| rng.random_range(0.0..g.n[a] as f64));
        match t % 4 {
            // On lattice planes along one or two axes.
            0 => p[t % 3] = p[t % 3].floor(),
            1 => {
                p[0] = p[0].floor();
                p[2] = p[2].floor();
            }
            // At a voxel centre, and on a face of D.
            2 => p = p.map(|x| x.floor() + 0.5),
            _ => p[1] = if t % 8 == 3 { 0.0 } else { g.n[1] as f64 },
        }
        let s = Sensor {
            p,
            theta: 0.0,
            psi: 0.0,
            range: rng.random_range(4.0..11.0),
            half_angle: FRAC_PI_2,
        };
        let Some(tab) = gpu.visibility_table(&s).unwrap() else {
            continue;
        };
        tables += 1;
        let apex = fixed_point(&g, p);
        let mut i = 0;
        for z in 0..tab.bn[2] {
            for y in 0..tab.bn[1] {
                for x in 0..tab.bn[0] {
                    let v = [tab.b0[0] + x, tab.b0[1] + y, tab.b0[2] + z].map(|c| c as usize);
                    let d: i64 = (0..3)
                        .map(|a| (v[a] as i64 - tab.anchor[a] as i64).pow(2))
                        .sum();
                    let free = !solid.get3(v[0], v[1], v[2]);
                    let want = d <= tab.sight_r2 as i64 && free && visible_fixed(&solid, apex, v);
                    assert_eq!(tab.seen[i], want, "apex {p:?} voxel {v:?}");
                    checked += 1;
                    seen += want as usize;
                    i += 1;
                }
            }
        }
    }
    eprintln!("{tables} tables, {checked} voxels, {seen} seen");
    assert!(tables > 40, "only {tables} tables");
    assert!(seen > checked / 5 && seen < checked * 4 / 5);
}

#[test]
fn solids_and_unseen_voxels_hold_exact_zeros_on_the_gpu() {
    // The wall of tests/occlusion.rs: x ∈ [10, 12) m across the domain, the
    // agents on its low side; nothing beyond it is ever seen.
    let g = grid([24, 20, 16], 1.0, [0.0; 3]);
    let solid = VoxelMask::from_fn(g.n, |i, _, _| (10..12).contains(&i));
    let c = Arc::new(Clutter::new(solid.clone(), solid.complement()).unwrap());
    let q0: Vec<f32> = (0..g.len())
        .map(|i| if solid.get(i) { 0.1 } else { 0.0 })
        .collect();
    let Some(mut f) = open_gpu(&g, 0.5, &q0, &GpuOptions::default()) else {
        return;
    };
    f.set_clutter(Some(c.clone())).unwrap();
    let e0 = f.local_terms(&[]).unwrap().error;
    let active = c.active().count() as f64;
    assert!((e0 - active * 0.125).abs() <= 1e-6 * e0, "E(0) {e0}");
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for quad in Quadrature::ALL {
        f.set_quadrature(quad);
        for _ in 0..100 {
            let views: Vec<AgentView> = (0..3)
                .map(|_| AgentView {
                    sensor: Sensor {
                        p: [
                            rng.random_range(0.5..9.5),
                            rng.random_range(0.0..20.0),
                            rng.random_range(0.0..16.0),
                        ],
                        theta: rng.random_range(-0.5..0.5),
                        psi: rng.random_range(-0.6..0.6),
                        range: 10.0,
                        half_angle: FRAC_PI_2,
                    },
                    balls: vec![],
                })
                .collect();
            let t = f.local_terms(&views).unwrap();
            assert!(t.agents.iter().all(|a| a.is_finite()));
            let s: Vec<Sensor> = views.iter().map(|v| v.sensor).collect();
            f.deposit(&s, 0.5).unwrap();
        }
    }
    let q = f.read_field().unwrap();
    let mut seen = 0;
    for k in 0..16 {
        for j in 0..20 {
            for i in 0..24 {
                let v = q[g.index(i, j, k)];
                if i >= 10 {
                    assert_eq!(v.to_bits(), 0, "({i},{j},{k}) holds {v}");
                } else {
                    seen += (v > 0.0) as usize;
                }
            }
        }
    }
    assert!(seen > 1500, "only {seen} voxels gained coverage");
}

#[test]
fn rays_too_long_for_the_exact_dda_are_refused() {
    // R/h = 280 along x from a camera next to a solid voxel: the u32 DDA
    // would overflow, so the field refuses (exit 2), naming the agent.
    let g = grid([300, 4, 4], 1.0, [0.0; 3]);
    let solid = VoxelMask::from_fn(g.n, |i, j, k| i == 2 && j == 1 && k == 1);
    let c = Arc::new(Clutter::new(solid.clone(), solid.complement()).unwrap());
    let Some(mut f) = open_gpu(&g, 0.5, &vec![0.0; g.len()], &GpuOptions::default()) else {
        return;
    };
    f.set_clutter(Some(c)).unwrap();
    let far = Sensor {
        p: [0.5, 2.0, 2.0],
        theta: 0.0,
        psi: 0.0,
        range: 280.0,
        half_angle: FRAC_PI_2,
    };
    let views = [
        AgentView {
            sensor: Sensor { range: 4.0, ..far },
            balls: vec![],
        },
        AgentView {
            sensor: far,
            balls: vec![],
        },
    ];
    let e = f.local_terms(&views).unwrap_err();
    assert!(e.is_input(), "{e}");
    let msg = e.to_string();
    assert!(
        msg.contains("agent 2") && msg.contains("255 voxels"),
        "{msg}"
    );
    assert!(f.deposit(&[far], 0.1).is_err());
    // A range it can follow still runs, on the same field.
    let near = Sensor {
        range: 200.0,
        ..far
    };
    assert!(f.deposit(&[near], 0.1).is_ok());
    assert!(f.local_terms(&views[..1]).is_ok());
}
