//! [`GpuBatchExecutor`]: a sweep's members batched on one GPU context, up
//! to `batch` at a time, each on its own thread against a
//! [`BatchedField`](crate::field::gpu::batch::BatchedField): the members'
//! local terms, deposits, subdomain sums and orientation scores of a round go
//! into one submission with one read-back (`field::gpu::batch`).
//!
//! A member's outputs equal those of its solo GPU run on the same adapter,
//! bit for bit (`tests/sweep_gpu.rs`), so they do not depend on `batch`.
//! Members are taken in the list's order, `batch` at a time; a batch ends
//! when its last member does.

use std::sync::atomic::{AtomicBool, Ordering};

use super::exec::{prepare, run_prepared, Done, MemberOutcome, MemberRunOptions, MemberStatus};
use super::exec::{Prepared, SweepExecutor};
use super::MemberTask;
use crate::error::Error;
use crate::field::gpu::batch::serve;
use crate::field::gpu::{AdapterSelector, GpuContext, GpuField, GpuOptions};

/// Members batched on one GPU context.
#[derive(Clone, Debug)]
pub struct GpuBatchExecutor {
    /// Members stepped together (one submission per round).
    pub batch: usize,
    /// The adapter (any for `--backend gpu`, a hardware one for `auto`).
    pub selector: AdapterSelector,
    /// How each member runs (its backend is ignored: the GPU).
    pub member: MemberRunOptions,
    /// No line per batch on stderr.
    pub quiet: bool,
}

impl SweepExecutor for GpuBatchExecutor {
    fn execute(&self, tasks: &[MemberTask], stop: &AtomicBool, done: &Done) -> Result<(), Error> {
        if tasks.is_empty() {
            return Ok(());
        }
        let ctx = GpuContext::new(&self.selector)?;
        for chunk in tasks.chunks(self.batch.max(1)) {
            if stop.load(Ordering::Relaxed) {
                break;
            }
            // Lock and prepare every member of the batch; those finished
            // before, or that cannot start, are done at once.
            let mut runs: Vec<(&MemberTask, Prepared)> = Vec::new();
            let mut fields = Vec::new();
            for t in chunk {
                let mut p = match prepare(t) {
                    Ok(Prepared::Finished(s)) => {
                        done(
                            t,
                            Ok(MemberOutcome {
                                status: MemberStatus::Skipped,
                                summary: *s,
                            }),
                        );
                        continue;
                    }
                    Ok(p) => p,
                    Err(e) => {
                        done(t, Err(e));
                        continue;
                    }
                };
                let sc = &t.scene;
                let field = p.take_start_field(t).and_then(|initial| {
                    GpuField::on(
                        ctx.clone(),
                        sc.domain.grid(),
                        sc.target,
                        sc.subdomain_side(),
                        initial,
                        &GpuOptions::default(),
                    )
                });
                match field {
                    Ok(f) => {
                        fields.push(f);
                        runs.push((t, p));
                    }
                    Err(e) => done(t, Err(e)),
                }
            }
            if runs.is_empty() {
                continue;
            }
            // A batch the device cannot hold fails its members, not the sweep.
            let (proxies, server) = match serve(ctx.clone(), fields) {
                Ok(x) => x,
                Err(e) => {
                    let msg = match &e {
                        Error::Gpu(m) => m.clone(),
                        other => other.to_string(),
                    };
                    for (t, _) in runs {
                        done(t, Err(Error::Gpu(msg.clone())));
                    }
                    continue;
                }
            };
            std::thread::scope(|s| {
                for (i, ((t, p), mut field)) in runs.into_iter().zip(proxies).enumerate() {
                    let spawned = std::thread::Builder::new()
                        .name(format!("covsim-gpu-member-{i}"))
                        .spawn_scoped(s, move || {
                            let r = run_prepared(t, p, &mut field, &self.member, stop);
                            // Leave the batch before reporting, so that the
                            // others' rounds do not wait on this member.
                            drop(field);
                            done(t, r);
                        });
                    if let Err(e) = spawned {
                        // The closure (and its field) is dropped: the member
                        // leaves the batch.
                        done(t, Err(Error::Other(format!("sweep thread: {e}"))));
                    }
                }
            });
            let stats = server.join()?;
            if !self.quiet {
                eprintln!(
                    "gpu batch: {} members, {} submissions ({:.2} queries each)",
                    chunk.len(),
                    stats.rounds,
                    stats.mean_batch()
                );
            }
        }
        Ok(())
    }
}
