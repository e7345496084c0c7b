//! `EnvCore` with `backend="gpu"` and several sub-environments: their
//! fields are members of one [`LiveBatch`], each sub-environment stepped
//! (or started) on a thread of its own, so that the batch's server puts the
//! queries of all of them into one submission per round.

use covsim::env::EnvSpec;
use covsim::field::gpu::batch::{BatchedField, LiveBatch};
use covsim::field::CoverageField;
use covsim::scene::Scene;
use covsim::Error;

use super::{step_one, Stepped};
use crate::simulation::Stepper;

/// Sends the batch that its member is idle when the member's thread is
/// done with its step (however it ended).
struct IdleAfter<'a>(Option<(&'a LiveBatch, usize)>);

impl Drop for IdleAfter<'_> {
    fn drop(&mut self) {
        if let Some((batch, m)) = self.0 {
            batch.idle(m);
        }
    }
}

/// Every job on a thread of its own; their results in order.
fn on_threads<T: Send>(
    jobs: Vec<Box<dyn FnOnce() -> Result<T, Error> + Send + '_>>,
) -> Vec<Result<T, Error>> {
    std::thread::scope(|s| {
        let handles: Vec<_> = jobs.into_iter().map(|j| s.spawn(j)).collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(Error::Other("a sub-environment panicked".into())))
            })
            .collect()
    })
}

/// One step of every sub-environment (`members[b]`: its field's member,
/// none for a field of its own), each on a thread of its own, after the
/// members are woken: a round waits for all of them.
#[allow(clippy::too_many_arguments)]
pub(super) fn step_all(
    spec: &EnvSpec,
    batch: &LiveBatch,
    members: &[Option<usize>],
    steppers: &mut [&mut Stepper],
    obs: &mut [f32],
    rewards: &mut [f64],
    actions: &[f64],
) -> Result<Vec<Result<Stepped, Error>>, Error> {
    let b = steppers.len().max(1);
    let (n, nd) = (rewards.len() / b, obs.len() / b);
    batch.wake(members.iter().flatten().copied().collect())?;
    let jobs: Vec<Box<dyn FnOnce() -> Result<Stepped, Error> + Send + '_>> = steppers
        .iter_mut()
        .zip(obs.chunks_mut(nd))
        .zip(rewards.chunks_mut(n))
        .zip(actions.chunks(n * 5))
        .zip(members)
        .map(|((((st, o), r), act), m)| {
            Box::new(move || {
                let _idle = IdleAfter(m.map(|m| (batch, m)));
                step_one(spec, st, act, o, r)
            }) as Box<dyn FnOnce() -> Result<Stepped, Error> + Send + '_>
        })
        .collect();
    Ok(on_threads(jobs))
}

/// A new episode on a field that joined `batch` (awake): its sums first
/// (as `GpuField::on` computes them alone), then the simulation, decided
/// at its first instant, and its observation into `obs`; the member is
/// idle after.
fn start_one(
    spec: &EnvSpec,
    batch: &LiveBatch,
    scene: Scene,
    mut field: BatchedField,
    obs: &mut [f32],
) -> Result<Stepper, Error> {
    let _idle = IdleAfter(Some((batch, field.member())));
    field.recompute_error()?;
    let mut st = Stepper::on(scene, Box::new(field), 1.0)?;
    st.sim.set_t_max(spec.t_max);
    st.decide()?;
    spec.observe(&mut st.sim, obs)?;
    Ok(st)
}

/// New episodes `jobs` (seed, episode) on fields that join `batch`, their
/// observations into `rows`, with each simulation's member: the members
/// join in order (from this thread, so that each round waits for all of
/// them), then each episode starts on a thread of its own.
pub(super) fn start_all(
    spec: &EnvSpec,
    batch: &LiveBatch,
    jobs: &[(u64, u64)],
    perturb: bool,
    rows: &mut [Vec<f32>],
) -> Vec<Result<(Stepper, Option<usize>), Error>> {
    let joined: Vec<Result<(Scene, BatchedField), Error>> = jobs
        .iter()
        .enumerate()
        .map(|(k, &(seed, ep))| {
            let scene = spec.episode_scene(seed, ep, perturb)?;
            let field = batch.join(
                scene.domain.grid(),
                scene.target,
                scene.subdomain_side(),
                scene.load_initial()?,
                scene.clutter()?,
                jobs.len() - k,
            )?;
            Ok((scene, field))
        })
        .collect();
    type Job<'a> = Box<dyn FnOnce() -> Result<(Stepper, Option<usize>), Error> + Send + 'a>;
    let work: Vec<Job<'_>> = joined
        .into_iter()
        .zip(rows.iter_mut())
        .map(|(j, row)| {
            Box::new(move || {
                let (scene, field) = j?;
                let m = field.member();
                start_one(spec, batch, scene, field, row).map(|st| (st, Some(m)))
            }) as Job<'_>
        })
        .collect();
    on_threads(work)
}
