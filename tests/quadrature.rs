//! The gradient quadratures (`model::quadrature`, issue 10): the by-parts
//! default converges to the continuous integrals of eq. 15–21 (a voxel-free
//! reference, agents inside `D` and across a face), vanishes on a uniform
//! field at any sub-voxel offset, equals the central difference of the
//! discrete objective it integrates, and its fast CPU path matches the plain
//! reference loop bit for bit up to rounding on every instruction set.
#![allow(clippy::needless_range_loop)] // index loops over x/y/z read like the math

use crate::common;
use crate::continuum;

use continuum::{continuum_terms, sample};
use covsim::field::batch_kernel::Isa;
use covsim::field::cpu::CpuField;
use covsim::field::reference::local_terms_reference;
use covsim::field::{AgentView, Ball, CoverageField, Grid};
use covsim::model::control::local_command;
use covsim::model::coverage::{command_coefficients, LocalIntegrals};
use covsim::model::quadrature::{pitch_axis, Quadrature};
use covsim::model::sensing::{sensing, sensing_grad, Sensor};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The paper's gains `k_u k_v k_w k_r k_s`.
const GAINS: [f64; 5] = [0.07, 0.07, 0.07, 0.015, 0.015];
const HALF_PI: f64 = std::f64::consts::FRAC_PI_2;

/// The first local command `(u, v, w, r, s)` of an agent with these terms (roll 0).
fn command(li: &LocalIntegrals, s: &Sensor) -> [f64; 5] {
    let c = local_command(&command_coefficients(li, [0.0, s.theta, s.psi]), &GAINS);
    [c.lin[0], c.lin[1], c.lin[2], c.rates[1], c.rates[2]]
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

fn rel_error(c: [f64; 5], reference: [f64; 5]) -> f64 {
    norm(&[0, 1, 2, 3, 4].map(|k| c[k] - reference[k])) / norm(&reference)
}

/// A smooth prior field, below `C* = 0.5` everywhere (`h'` smooth).
fn prior(x: [f64; 3]) -> f64 {
    0.2 + 0.1 * (0.15 * x[0] + 0.3).sin() * (0.11 * x[1]).cos()
        + 0.05 * (0.2 * x[2] + 0.1 * x[0]).cos()
}

/// `[0, 40] × [0, 40] × [0, 30]` m at voxel `h`.
fn box_grid(h: f64) -> Grid {
    let n = |l: f64| (l / h).round() as usize;
    Grid {
        min: [0.0; 3],
        h,
        n: [n(40.0), n(40.0), n(30.0)],
    }
}

fn view(s: Sensor) -> AgentView {
    AgentView {
        sensor: s,
        balls: vec![],
    }
}

/// The backend's terms for one agent under `quad`.
fn terms(f: &mut dyn CoverageField, quad: Quadrature, v: &AgentView) -> LocalIntegrals {
    f.set_quadrature(quad);
    f.local_terms(std::slice::from_ref(v)).unwrap().agents[0]
}

#[test]
fn by_parts_converges_to_the_continuum_inside_and_across_a_face() {
    // Inside D; and 4.3 m from the face x = 0, looking straight at it, so
    // that the footprint crosses the face (the ray leaves D below φ_c).
    let cases = [
        (
            "inside",
            Sensor {
                p: [20.3, 19.7, 15.2],
                theta: 0.2,
                psi: 0.7,
                range: 10.0,
                half_angle: HALF_PI,
            },
            vec![],
        ),
        (
            "face",
            Sensor {
                p: [4.3, 20.1, 15.4],
                theta: 0.0,
                psi: std::f64::consts::PI,
                range: 10.0,
                half_angle: HALF_PI,
            },
            vec![(4.3f64 / 10.0).acos()],
        ),
    ];
    for (name, s, cuts) in cases {
        let reference = command(
            &continuum_terms(&box_grid(1.0), &s, 0.5, &prior, &cuts, [12, 20, 128]),
            &s,
        );
        let mut errors = Vec::new();
        for h in [1.0, 0.5, 0.25] {
            let g = box_grid(h);
            let q = sample(&g, &prior);
            let mut f = CpuField::new(g.clone(), 0.5, 1, Some(q.clone())).unwrap();
            let e = rel_error(
                command(&terms(&mut f, Quadrature::ByParts, &view(s)), &s),
                reference,
            );
            let em = rel_error(
                command(&terms(&mut f, Quadrature::Midpoint, &view(s)), &s),
                reference,
            );
            eprintln!("{name}: h = {h} m: by parts {e:.2e}, midpoint {em:.2e}");
            errors.push(e);
            if h == 1.0 {
                assert!(
                    e <= 0.05,
                    "{name}: by parts at h = 1 m is {e:.3} off the continuum"
                );
                // Why by parts is the default: the midpoint sum is not within 5 %.
                assert!(
                    em > 0.05,
                    "{name}: midpoint error {em} (expected the artefact)"
                );
            }
        }
        // Observed (issue 10's study): 4.4e-3, 1.3e-3, 2e-4 inside and
        // 1.1e-2, 3.2e-3, 4e-4 across the face, i.e. order ≈ 1.8 then ≈ 2.6–3.
        let order = |a: f64, b: f64| (a / b).log2();
        let (o1, o2) = (order(errors[0], errors[1]), order(errors[1], errors[2]));
        eprintln!("{name}: observed orders {o1:.2}, {o2:.2}");
        assert!(
            o1 >= 1.5 && o2 >= 1.5,
            "{name}: orders {o1:.2}, {o2:.2} ({errors:?})"
        );
    }
}

#[test]
fn a_uniform_field_gives_no_command_at_any_sub_voxel_offset() {
    let g = Grid {
        min: [0.0; 3],
        h: 1.0,
        n: [40, 40, 40],
    };
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    let sensors: Vec<Sensor> = (0..12)
        .map(|_| Sensor {
            p: [0, 1, 2].map(|_| 20.0 + rng.random_range(-1.0..1.0)),
            theta: rng.random_range(-0.8..0.8),
            psi: rng.random_range(-3.1..3.1),
            range: 10.0,
            half_angle: HALF_PI,
        })
        .collect();
    for (name, mut f) in common::all_backends(&g, 0.5, 4, Some(vec![0.2; g.len()])) {
        let mut midpoint_worst = 0.0f64;
        for s in &sensors {
            let c = command(&terms(f.as_mut(), Quadrature::ByParts, &view(*s)), s);
            assert!(
                c[..3].iter().all(|v| v.abs() <= 0.05) && c[3..].iter().all(|v| v.abs() <= 0.005),
                "{name}: by parts commands {c:?} on a uniform field at {:?}",
                s.p
            );
            let m = command(&terms(f.as_mut(), Quadrature::Midpoint, &view(*s)), s);
            midpoint_worst = midpoint_worst.max(norm(&m[..3]));
        }
        // The artefact the default removes (today: up to 1.4 m/s).
        assert!(midpoint_worst > 0.1, "{name}: midpoint {midpoint_worst}");
    }
}

#[test]
fn by_parts_is_the_central_difference_of_the_discrete_objective() {
    // Σ_{j∈D} S(x_j ± h e_a; p) h'_j summed by parts on the lattice is
    // exactly (F(p + h e_a) − F(p − h e_a)) / 2h with F(p) = Σ_j h'_j S(x_j; p) h³,
    // the midpoint ∫h'S: the translational terms, face (ghost) terms and
    // augmentation balls included, are a finite difference of the quantity
    // they integrate, to rounding.
    let g = Grid {
        min: [0.0; 3],
        h: 0.5,
        n: [40, 36, 32],
    };
    let q = sample(&g, &prior);
    let s = Sensor {
        p: [3.1, 9.3, 8.2], // the footprint crosses the faces x = 0 and z = 16
        theta: -0.4,
        psi: 2.5,
        range: 6.0,
        half_angle: 1.2,
    };
    let balls = vec![Ball {
        centre: [6.0, 12.0, 9.0],
        radius: 3.3,
    }];
    for (name, mut f) in common::all_backends(&g, 0.5, 4, Some(q)) {
        let v = AgentView {
            sensor: s,
            balls: balls.clone(),
        };
        let bp = terms(f.as_mut(), Quadrature::ByParts, &v);
        let tol = if name == "cpu" { 1e-10 } else { 2e-3 };
        for a in 0..3 {
            let (mut plus, mut minus) = (v.clone(), v.clone());
            plus.sensor.p[a] += g.h;
            minus.sensor.p[a] -= g.h;
            let fp = terms(f.as_mut(), Quadrature::Midpoint, &plus).h1_s;
            let fm = terms(f.as_mut(), Quadrature::Midpoint, &minus).h1_s;
            let fd = (fp - fm) / (2.0 * g.h);
            let scale = bp.grad_p.iter().map(|x| x.abs()).fold(0.0, f64::max);
            assert!(scale > 1.0, "{name}: no gradient to test: {bp:?}");
            assert!(
                (bp.grad_p[a] - fd).abs() <= tol * scale,
                "{name}: axis {a}: by parts {} vs central difference {fd}",
                bp.grad_p[a]
            );
        }
    }
}

#[test]
fn rotations_and_translations_are_transports_of_s() {
    // The identities by parts rests on, at random points of random sectors:
    // ∇_p S = −∇_p̃ S, ∂S/∂Θ = (ω_Θ × r⃗)·∇_p S, ∂S/∂Ψ = (ẑ × r⃗)·∇_p S,
    // the first by finite differences of S in the point.
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut checked = 0;
    while checked < 2000 {
        let s = Sensor {
            p: [1.0, -2.0, 0.5],
            theta: rng.random_range(-1.2..1.2),
            psi: rng.random_range(-3.1..3.1),
            range: 10.0,
            half_angle: rng.random_range(0.3..2.0),
        };
        let x = [0, 1, 2].map(|a| s.p[a] + rng.random_range(-9.0..9.0));
        let sg = sensing_grad(&s, x);
        if sg.s <= 1e-3 {
            continue;
        }
        let r = [0, 1, 2].map(|a| x[a] - s.p[a]);
        let cross = |w: [f64; 3]| {
            [
                w[1] * r[2] - w[2] * r[1],
                w[2] * r[0] - w[0] * r[2],
                w[0] * r[1] - w[1] * r[0],
            ]
        };
        let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        let scale = 1.0 + sg.dp.iter().map(|v| v.abs()).sum::<f64>() * 10.0;
        let th = dot(cross(pitch_axis(s.psi)), sg.dp);
        let ps = dot(cross([0.0, 0.0, 1.0]), sg.dp);
        assert!(
            (th - sg.dtheta).abs() <= 1e-9 * scale,
            "{th} vs {}",
            sg.dtheta
        );
        assert!((ps - sg.dpsi).abs() <= 1e-9 * scale, "{ps} vs {}", sg.dpsi);
        let e = 1e-6;
        for a in 0..3 {
            let (mut xp, mut xm) = (x, x);
            xp[a] += e;
            xm[a] -= e;
            let d_point = (sensing(&s, xp) - sensing(&s, xm)) / (2.0 * e);
            assert!(
                (d_point + sg.dp[a]).abs() <= 1e-5 * scale,
                "∂S/∂p̃ {d_point} vs −∂S/∂p {}",
                -sg.dp[a]
            );
        }
        checked += 1;
    }
}

#[test]
fn the_fast_cpu_path_matches_the_reference_loop() {
    let g = Grid {
        min: [-3.0, 2.0, 0.0],
        h: 1.0,
        n: [30, 28, 24],
    };
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    // Covered and uncovered voxels mixed, so that covered voxels next to
    // uncovered ones (∇h' ≠ 0) are exercised.
    let q: Vec<f32> = (0..g.len())
        .map(|_| {
            if rng.random_bool(0.3) {
                0.6
            } else {
                rng.random_range(0.0..0.5)
            }
        })
        .collect();
    let mut views = Vec::new();
    for a in 0..6 {
        let s = Sensor {
            // Some near the faces of D, some inside; the last well inside
            // and away from any ball (the gather's direct path).
            p: [
                -3.0 + [1.2, 14.7, 26.9, 15.1, 2.0, 12.3][a],
                2.0 + [13.3, 0.4, 14.2, 27.5, 26.0, 13.8][a],
                [12.1, 11.7, 0.3, 23.6, 12.0, 11.6][a],
            ],
            theta: rng.random_range(-1.0..1.0),
            psi: rng.random_range(-3.1..3.1),
            range: [8.0, 6.5, 9.0, 7.0, 5.0, 6.0][a],
            half_angle: [HALF_PI, 1.1, 2.2, 0.7, HALF_PI, 1.4][a],
        };
        let balls = if a % 2 == 0 && a < 5 {
            vec![Ball {
                centre: [s.p[0] + 3.0, s.p[1] - 1.0, s.p[2]],
                radius: 4.0,
            }]
        } else {
            vec![]
        };
        views.push(AgentView { sensor: s, balls });
    }
    let comps = |li: &LocalIntegrals| {
        [
            li.grad_p[0],
            li.grad_p[1],
            li.grad_p[2],
            li.d_theta,
            li.d_psi,
            li.a0,
            li.h1_s,
        ]
    };
    for quad in Quadrature::ALL {
        let want: Vec<[f64; 7]> = views
            .iter()
            .map(|v| comps(&local_terms_reference(&g, &q, 0.5, v, quad)))
            .collect();
        let mut bits = Vec::new();
        for isa in Isa::available() {
            // One agent (8 slabs each) and the whole team (2 slabs each).
            for team in [1, views.len()] {
                let mut f = CpuField::new(g.clone(), 0.5, 2, Some(q.clone())).unwrap();
                f.set_isa(isa);
                f.set_quadrature(quad);
                let got = f.local_terms(&views[..team]).unwrap();
                for (a, li) in got.agents.iter().enumerate() {
                    let (c, w) = (comps(li), want[a]);
                    let scale = w.iter().map(|x| x.abs()).fold(1.0, f64::max);
                    for k in 0..7 {
                        assert!(
                            (c[k] - w[k]).abs() <= 1e-11 * scale,
                            "{quad} {isa:?} agent {a} component {k}: fast {} vs reference {}",
                            c[k],
                            w[k]
                        );
                    }
                }
                if team == 1 {
                    bits.push(format!("{:?}", got.agents[0]));
                }
            }
        }
        assert!(bits.windows(2).all(|w| w[0] == w[1]), "{quad}: ISAs differ");
        assert!(want[0][1] != 0.0 && want[2][4] != 0.0, "nothing to test");
    }
}

#[test]
fn no_chatter_in_local_mode() {
    // The quick scene's first 150 s, every step recorded: by parts flies
    // smoothly; the midpoint sum flips the sign of the velocity at voxel
    // faces (the artefact of issue 10: ~50 % of steps on the paper's trial).
    use covsim::viz::study::{chatter_fraction, read_commands};
    let tmp = tempfile::tempdir().unwrap();
    let mut fractions = Vec::new();
    for quad in [Quadrature::ByParts, Quadrature::Midpoint] {
        let out = tmp.path().join(quad.name());
        run_quick(quad, &out, 0.1, Some(150.0));
        let rows = read_commands(&out.join("trajectory.csv")).unwrap();
        let local_steps: usize = rows
            .iter()
            .map(|r| r.iter().filter(|c| c.local).count())
            .sum();
        assert!(
            local_steps > 1000,
            "{quad}: only {local_steps} local-mode rows"
        );
        fractions.push(chatter_fraction(&rows, 150.0, 0.2).unwrap());
    }
    eprintln!(
        "chatter: by parts {:.3}, midpoint {:.3}",
        fractions[0], fractions[1]
    );
    assert!(fractions[0] <= 0.05, "by parts chatters: {}", fractions[0]);
    assert!(
        fractions[1] > 0.1,
        "midpoint: {} (expected the artefact)",
        fractions[1]
    );
}

/// FNV-1a 64.
fn fnv(bytes: &[u8]) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

#[test]
fn midpoint_reproduces_version_0_1_bit_for_bit() {
    // The quick scene to full coverage under `quadrature = "midpoint"`,
    // recorded every 0.1 s: the final field and trajectory.csv hash to what
    // covsim 0.1 (commit 4705387, midpoint only) wrote for the same run.
    let tmp = tempfile::tempdir().unwrap();
    let f = run_quick(Quadrature::Midpoint, tmp.path(), 0.1, None);
    let q: Vec<u8> = f.values().iter().flat_map(|v| v.to_le_bytes()).collect();
    let traj = std::fs::read(tmp.path().join("trajectory.csv")).unwrap();
    assert_eq!(
        fnv(&q),
        0x993f_f943_1314_f0fa,
        "final field differs from 0.1"
    );
    assert_eq!(
        fnv(&traj),
        0xe4f2_7678_3cbd_dd92,
        "trajectory.csv differs from 0.1"
    );
}

/// The quick scene under `quad`, recorded every `record_every` s into `out`
/// (to `t_max` or the scene's end), through the CLI's run loop; the field.
fn run_quick(
    quad: Quadrature,
    out: &std::path::Path,
    record_every: f64,
    t_max: Option<f64>,
) -> CpuField {
    use covsim::output::run::{run, RunOptions};
    use covsim::scene::Scene;
    let mut sc = Scene::load(&common::scene_path("quick.toml")).unwrap();
    sc.quadrature = quad;
    let mut opts = RunOptions::new(out);
    (opts.record_every, opts.quiet, opts.t_max) = (record_every, true, t_max);
    let mut f = CpuField::new(sc.domain.grid(), sc.target, sc.subdomain_side(), None).unwrap();
    run(
        &sc,
        &mut f,
        &opts,
        &std::sync::atomic::AtomicBool::new(false),
    )
    .unwrap();
    f
}
