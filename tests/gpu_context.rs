//! One `GpuContext` shared by several fields: each field gives exactly (bit
//! for bit) what it gives alone on a context of its own, when the fields'
//! local terms, deposits, subdomain sums and orientation scores go into one
//! recording with one read-back; kernels are compiled once per chunk plan; and
//! misuse of a recording is an error, not a wrong number.
//!
//! Without an adapter the tests print why they skip; with
//! `COVSIM_REQUIRE_GPU=1` they fail.

use std::f64::consts::PI;

use covsim::error::Error;
use covsim::field::gpu::{test_adapter_or_skip, GpuContext, GpuField, GpuOptions};
use covsim::field::{AgentView, Ball, CoverageField, Grid, StepTerms, SubdomainSum};
use covsim::model::sensing::Sensor;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

/// The local terms of several fields of one context, in one submission with
/// one read-back: `fields[i]` gets `views[i]`. Each result equals what
/// `CoverageField::local_terms`
/// gives for that field alone, bit for bit.
fn local_terms_together(
    fields: &mut [&mut GpuField],
    views: &[&[AgentView]],
) -> Result<Vec<StepTerms>, Error> {
    if fields.len() != views.len() {
        return Err(Error::Gpu(format!(
            "{} fields but {} lists of agents",
            fields.len(),
            views.len()
        )));
    }
    let Some(first) = fields.first() else {
        return Ok(Vec::new());
    };
    let ctx: Arc<GpuContext> = first.context().clone();
    let mut rec = ctx.recording();
    let mut tickets = Vec::with_capacity(fields.len());
    let run = || -> Result<Vec<StepTerms>, Error> {
        for (f, v) in fields.iter_mut().zip(views) {
            tickets.push(f.encode_local_terms(&mut rec, v)?);
        }
        let out = rec.submit()?;
        fields
            .iter_mut()
            .zip(tickets)
            .map(|(f, t)| f.collect_local_terms(&out, t))
            .collect()
    };
    let r = run();
    if r.is_err() {
        fields.iter_mut().for_each(|f| f.leave());
    }
    r
}

/// One field's test case: its grid, target, subdomain side and initial field.
struct Case {
    grid: Grid,
    target: f64,
    side: usize,
    q0: Vec<f32>,
    seed: u64,
}

fn cases() -> Vec<Case> {
    let mk = |n: [usize; 3], h: f64, min: [f64; 3], target: f64, side: usize, seed: u64| {
        let grid = Grid { min, h, n };
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let q0 = (0..grid.len())
            .map(|_| rng.random_range(0.0..1.6 * target as f32))
            .collect();
        Case {
            grid,
            target,
            side,
            q0,
            seed,
        }
    };
    vec![
        mk([30, 30, 20], 1.0, [0.0; 3], 0.5, 10, 1),
        // Another grid, so another chunk plan and kernel set.
        mk([24, 24, 16], 0.5, [100.0, -40.0, 3.0], 0.37, 8, 2),
        // The first grid again with another field: shares the first kernel set.
        mk([30, 30, 20], 1.0, [0.0; 3], 0.5, 10, 3),
    ]
}

/// The agents of `case` at `step`: three sensors near the middle, each with
/// a neighbour's ball.
fn views(case: &Case, step: usize) -> Vec<AgentView> {
    let g = &case.grid;
    let mut rng = ChaCha8Rng::seed_from_u64(case.seed * 1000 + step as u64);
    (0..3)
        .map(|_| {
            let p: [f64; 3] = std::array::from_fn(|a| {
                g.min[a] + g.n[a] as f64 * g.h * rng.random_range(0.3..0.7)
            });
            let sensor = Sensor {
                p,
                theta: rng.random_range(-1.0..1.0),
                psi: rng.random_range(-PI..PI),
                range: 6.0 * g.h,
                half_angle: rng.random_range(50.0f64..85.0).to_radians(),
            };
            let centre: [f64; 3] =
                std::array::from_fn(|a| p[a] + rng.random_range(-3.0..3.0) * g.h);
            AgentView {
                sensor,
                balls: vec![Ball {
                    centre,
                    radius: 2.0 * g.h,
                }],
            }
        })
        .collect()
}

fn candidates() -> Vec<(f64, f64)> {
    (0..5)
        .flat_map(|i| (0..8).map(move |j| (-0.8 + 0.4 * i as f64, -PI + j as f64 * PI / 4.0)))
        .collect()
}

/// Everything one field answered, as bits.
#[derive(Debug, Default, PartialEq)]
struct Trace {
    bits: Vec<u64>,
    field: Vec<u32>,
}

impl Trace {
    fn terms(&mut self, t: &StepTerms) {
        self.bits.push(t.error.to_bits());
        for a in &t.agents {
            self.bits.extend(a.to_array().iter().map(|x| x.to_bits()));
        }
    }

    fn sums(&mut self, s: &[SubdomainSum]) {
        for x in s {
            self.bits.push(x.covered.to_bits());
            self.bits.push(x.full as u64);
        }
    }

    fn scores(&mut self, s: &[f64]) {
        self.bits.extend(s.iter().map(|x| x.to_bits()));
    }
}

/// One field's answers in one recording: terms, sums, scores.
type Answers = (
    Option<StepTerms>,
    Option<Vec<SubdomainSum>>,
    Option<Vec<f64>>,
);

const STEPS: usize = 4;
const DT: f64 = 0.7;

/// `case` alone on a context of its own, through the `CoverageField` trait.
fn alone(case: &Case, sel: &covsim::field::gpu::AdapterSelector) -> Trace {
    let mut f = GpuField::new(
        case.grid.clone(),
        case.target,
        case.side,
        Some(case.q0.clone()),
        sel,
    )
    .unwrap();
    let mut tr = Trace::default();
    for step in 0..STEPS {
        let v = views(case, step);
        tr.terms(&f.local_terms(&v).unwrap());
        if step % 2 == 1 {
            tr.sums(&f.subdomain_sums(&v[0].balls).unwrap());
        }
        if step == 2 {
            tr.scores(
                &f.orientation_scores(&v[1].sensor, &v[1].balls, &candidates())
                    .unwrap(),
            );
        }
        let sensors: Vec<Sensor> = v.iter().map(|a| a.sensor).collect();
        f.deposit(&sensors, DT).unwrap();
    }
    tr.bits.push(f.recompute_error().unwrap().to_bits());
    tr.field = f
        .read_field()
        .unwrap()
        .iter()
        .map(|x| x.to_bits())
        .collect();
    tr
}

#[test]
fn fields_sharing_a_context_give_what_each_gives_alone() {
    let Some(sel) = test_adapter_or_skip() else {
        return;
    };
    let cases = cases();
    let solo: Vec<Trace> = cases.iter().map(|c| alone(c, &sel)).collect();

    let ctx = GpuContext::new(&sel).unwrap();
    let mut fields: Vec<GpuField> = cases
        .iter()
        .map(|c| {
            GpuField::on(
                ctx.clone(),
                c.grid.clone(),
                c.target,
                c.side,
                Some(c.q0.clone()),
                &GpuOptions::default(),
            )
            .unwrap()
        })
        .collect();
    assert_eq!(ctx.kernel_sets(), 2, "one kernel set per chunk plan");
    let mut traces: Vec<Trace> = cases.iter().map(|_| Trace::default()).collect();
    for step in 0..STEPS {
        let vs: Vec<Vec<AgentView>> = cases.iter().map(|c| views(c, step)).collect();
        // Every field's queries of this step in one recording, one read-back.
        let mut rec = ctx.recording();
        let mut lt = Vec::new();
        let mut sums = Vec::new();
        let mut scores = Vec::new();
        for (f, v) in fields.iter_mut().zip(&vs) {
            lt.push(f.encode_local_terms(&mut rec, v).unwrap());
            sums.push(
                (step % 2 == 1).then(|| f.encode_subdomain_sums(&mut rec, &v[0].balls).unwrap()),
            );
            scores.push((step == 2).then(|| {
                f.encode_orientation_scores(&mut rec, &v[1].sensor, &v[1].balls, &candidates())
                    .unwrap()
            }));
        }
        let out = rec.submit().unwrap();
        // Collected in another order than encoded: the deposit's re-sum is
        // applied by whichever ticket comes first.
        let mut got: Vec<Answers> = (0..fields.len()).map(|_| (None, None, None)).collect();
        for (i, f) in fields.iter_mut().enumerate().rev() {
            if let Some(t) = sums[i].take() {
                got[i].1 = Some(f.collect_subdomain_sums(&out, t).unwrap());
            }
            if let Some(t) = scores[i].take() {
                got[i].2 = Some(f.collect_orientation_scores(&out, t).unwrap());
            }
        }
        for (i, (f, t)) in fields.iter_mut().zip(lt).enumerate() {
            got[i].0 = Some(f.collect_local_terms(&out, t).unwrap());
        }
        for (tr, (t, s, o)) in traces.iter_mut().zip(got) {
            tr.terms(&t.unwrap());
            if let Some(s) = s {
                tr.sums(&s);
            }
            if let Some(o) = o {
                tr.scores(&o);
            }
        }
        for (f, v) in fields.iter_mut().zip(&vs) {
            let sensors: Vec<Sensor> = v.iter().map(|a| a.sensor).collect();
            f.deposit(&sensors, DT).unwrap();
        }
    }
    for (tr, f) in traces.iter_mut().zip(&mut fields) {
        tr.bits.push(f.recompute_error().unwrap().to_bits());
        tr.field = f
            .read_field()
            .unwrap()
            .iter()
            .map(|x| x.to_bits())
            .collect();
    }
    for (i, (a, b)) in solo.iter().zip(&traces).enumerate() {
        assert!(a.bits.len() > 50, "case {i}: too little compared");
        let changed = a
            .field
            .iter()
            .zip(&cases[i].q0)
            .filter(|(x, q)| f32::from_bits(**x) != **q)
            .count();
        assert!(
            changed > 500,
            "case {i}: the deposits changed {changed} voxels"
        );
        assert_eq!(a.bits, b.bits, "case {i}: shared-context answers differ");
        assert!(a.field == b.field, "case {i}: shared-context field differs");
    }
    // The shared context did not change what a field sees of another: the
    // two fields on the same grid started apart and stayed apart.
    assert_ne!(traces[0].field, traces[2].field);
}

#[test]
fn local_terms_together_equals_one_by_one() {
    let Some(sel) = test_adapter_or_skip() else {
        return;
    };
    let cases = cases();
    let ctx = GpuContext::new(&sel).unwrap();
    let open = |c: &Case| {
        GpuField::on(
            ctx.clone(),
            c.grid.clone(),
            c.target,
            c.side,
            Some(c.q0.clone()),
            &GpuOptions::default(),
        )
        .unwrap()
    };
    let mut a: Vec<GpuField> = cases.iter().map(open).collect();
    let mut b: Vec<GpuField> = cases.iter().map(open).collect();
    for step in 0..2 {
        let vs: Vec<Vec<AgentView>> = cases.iter().map(|c| views(c, step)).collect();
        let refs: Vec<&[AgentView]> = vs.iter().map(|v| v.as_slice()).collect();
        let mut fa: Vec<&mut GpuField> = a.iter_mut().collect();
        let together = local_terms_together(&mut fa, &refs).unwrap();
        for ((f, v), t) in b.iter_mut().zip(&vs).zip(&together) {
            assert_eq!(&f.local_terms(v).unwrap(), t);
        }
        for (fs, v) in [&mut a, &mut b].into_iter().zip([&vs, &vs]) {
            for (f, v) in fs.iter_mut().zip(v) {
                let sensors: Vec<Sensor> = v.iter().map(|x| x.sensor).collect();
                f.deposit(&sensors, DT).unwrap();
            }
        }
    }
}

#[test]
fn misuse_of_a_recording_is_an_error() {
    let Some(sel) = test_adapter_or_skip() else {
        return;
    };
    let c = &cases()[0];
    let ctx = GpuContext::new(&sel).unwrap();
    let mut f = GpuField::on(
        ctx.clone(),
        c.grid.clone(),
        c.target,
        c.side,
        None,
        &GpuOptions::default(),
    )
    .unwrap();
    let v = views(c, 0);
    let sensors: Vec<Sensor> = v.iter().map(|a| a.sensor).collect();

    let mut rec = ctx.recording();
    let t = f.encode_local_terms(&mut rec, &v).unwrap();
    let e = f
        .encode_local_terms(&mut rec, &v)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("one query of each kind"), "{e}");
    let e = f.deposit(&sensors, DT).unwrap_err().to_string();
    assert!(e.contains("not yet collected"), "{e}");
    let mut other = ctx.recording();
    let e = f
        .encode_subdomain_sums(&mut other, &v[0].balls)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("another recording"), "{e}");
    let out_other = other.submit().unwrap();
    let out = rec.submit().unwrap();
    let e = f
        .collect_local_terms(&out_other, t)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("another recording"), "{e}");
    // A field of another context cannot join.
    let ctx2 = GpuContext::new(&sel).unwrap();
    let mut rec2 = ctx2.recording();
    let e = f
        .encode_local_terms(&mut rec2, &v)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("its own context"), "{e}");
    // A recording finished on one context is refused by another's queue,
    // and the others of that submission still come back.
    let foreign = ctx2.recording().finish().unwrap();
    let mine = ctx.recording();
    let id = mine.id();
    let mut back = ctx.submit_all(vec![foreign, mine.finish().unwrap()]);
    assert_eq!(back.pop().unwrap().read().unwrap().id(), id);
    let e = back.pop().unwrap().read().err().unwrap().to_string();
    assert!(e.contains("another context"), "{e}");
    drop(out);
    // After the misuse the field still works: a fresh query answers.
    f.leave();
    let t = f.local_terms(&v).unwrap();
    assert!(t.error > 0.0 && t.agents.iter().all(|a| a.a0 > 0.0));
}
