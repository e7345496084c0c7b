//! `EnvCore`'s step with `COVSIM_LANES=1` and at least as many
//! sub-environments as cores: each lane (a one-thread pool,
//! [`crate::pool::lanes`]) steps a run of them one after the other, each
//! simulation alone on its core.

use covsim::env::EnvSpec;
use covsim::Error;
use rayon::ThreadPool;

use super::{step_one, Stepped};
use crate::simulation::Stepper;

/// One step of every sub-environment on `lanes` (`obs`, `rewards` and
/// `actions` are the batch's `(B, N, …)` arrays, flat).
pub(super) fn step_on_lanes(
    lanes: &[ThreadPool],
    spec: &EnvSpec,
    steppers: &mut [&mut Stepper],
    obs: &mut [f32],
    rewards: &mut [f64],
    actions: &[f64],
) -> Vec<Result<Stepped, Error>> {
    let b = steppers.len();
    let t = lanes.len();
    let (n, nd) = (rewards.len() / b.max(1), obs.len() / b.max(1));
    let mut out: Vec<Option<Result<Stepped, Error>>> = (0..b).map(|_| None).collect();
    let mut jobs: Vec<crate::pool::LaneJob<'_>> = Vec::with_capacity(t);
    let (mut st_rest, mut o_rest, mut r_rest, mut a_rest, mut out_rest) =
        (steppers, obs, rewards, actions, &mut out[..]);
    for k in 0..t {
        let m = (k + 1) * b / t - k * b / t;
        let (st, st_r) = std::mem::take(&mut st_rest).split_at_mut(m);
        let (o, o_r) = std::mem::take(&mut o_rest).split_at_mut(m * nd);
        let (r, r_r) = std::mem::take(&mut r_rest).split_at_mut(m * n);
        let (a, a_r) = a_rest.split_at(m * n * 5);
        let (res, out_r) = std::mem::take(&mut out_rest).split_at_mut(m);
        (st_rest, o_rest, r_rest, a_rest, out_rest) = (st_r, o_r, r_r, a_r, out_r);
        jobs.push(Box::new(move || {
            for (j, s) in st.iter_mut().enumerate() {
                res[j] = Some(step_one(
                    spec,
                    s,
                    &a[j * n * 5..(j + 1) * n * 5],
                    &mut o[j * nd..(j + 1) * nd],
                    &mut r[j * n..(j + 1) * n],
                ));
            }
        }));
    }
    crate::pool::on_lanes(lanes, jobs);
    out.into_iter()
        .map(|r| r.unwrap_or_else(|| Err(Error::Other("a sub-environment was not stepped".into()))))
        .collect()
}
