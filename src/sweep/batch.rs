//! [`GpuBatchExecutor`]: a sweep's members batched on one GPU context, up
//! to `batch` at a time, run as coroutines of one driver thread per core
//! ([`drive`]): the members' local terms, deposits, subdomain sums and
//! orientation scores of a round go into one submission with one read-back
//! (`field::gpu::batch`).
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
use crate::field::gpu::batch::{drive, driver_threads, serve_cohorts};
use crate::field::gpu::{AdapterSelector, GpuContext, GpuField, GpuOptions};

/// Members batched on one GPU context.
#[derive(Clone, Debug)]
pub struct GpuBatchExecutor {
    /// Members stepped together (one submission per round and cohort).
    pub batch: usize,
    /// Cohorts a batch is split into, each with its own server thread and
    /// rounds (`serve_cohorts`).
    pub cohorts: usize,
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
            let (proxies, server) = match serve_cohorts(ctx.clone(), fields, self.cohorts) {
                Ok(x) => x,
                Err(e) => {
                    let msg = e.gpu_message();
                    for (t, _) in runs {
                        done(t, Err(Error::Gpu(msg.clone())));
                    }
                    continue;
                }
            };
            let refused = drive(
                proxies,
                runs,
                driver_threads(self.batch.div_ceil(self.cohorts.max(1))),
                |(t, p), field| (t, run_prepared(t, p, field, &self.member, stop)),
                |(t, r)| done(t, r),
            );
            for ((t, _), e) in refused {
                done(t, Err(e));
            }
            let servers = server.servers();
            let stats = server.join()?;
            if !self.quiet {
                let cohorts = if servers > 1 {
                    format!(" in {servers} cohorts")
                } else {
                    String::new()
                };
                eprintln!(
                    "gpu batch: {} members{cohorts}, {} submissions ({:.2} queries each)",
                    chunk.len(),
                    stats.rounds,
                    stats.mean_batch()
                );
            }
        }
        Ok(())
    }
}
