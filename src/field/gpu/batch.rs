//! Many simulations on one GPU with one submission per round: each
//! simulation runs on its own thread against a [`BatchedField`], a
//! [`CoverageField`] that owns its [`GpuField`] (all on one [`GpuContext`])
//! and encodes its own queries — the deposits recorded since, the local
//! terms, subdomain sums or orientation scores — into a [`Recording`] of its
//! own, on its own thread. It hands the [`Finished`] recording to one server
//! thread, which waits until every live member has handed one, submits them
//! all in one `queue.submit`, maps every read-back buffer, waits for the
//! device once and hands each member its [`Mapped`] read-back. The member
//! reads its bytes and collects its answer.
//!
//! So the wgpu work of a round (uploads, encoding, read-backs) is spread over
//! the members' threads, and the server does a few operations per member.
//! Each field answers exactly what it answers alone (a recording gives every
//! field the same dispatches as a solo query; `tests/gpu_context.rs`), so a
//! simulation's result does not depend on how many others share the GPU, nor
//! on the order in which their recordings arrive.
//!
//! Deposits only record on the host, and quadrature changes, full re-sums and
//! field read-backs are rare: a member does them on its own field without the
//! server (the last two with a submission of their own).

use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::Arc;
use std::thread::JoinHandle;

use super::context::{Finished, GpuContext, Mapped, Readback, Recording};
use super::field::GpuField;
use crate::error::Error;
use crate::field::{AgentView, BackendInfo, Ball, CoverageField, StepTerms, SubdomainSum};
use crate::model::grid::Grid;
use crate::model::quadrature::Quadrature;
use crate::model::sensing::Sensor;

/// What a member hands the server.
enum Request {
    /// A finished recording, to go into the next round.
    Submit(Finished),
    /// The simulation is done with its field.
    Leave,
}

/// A message: the member, its request, and where to answer.
struct Message {
    member: usize,
    request: Request,
    reply: Sender<Mapped>,
}

/// What the server did, for benchmarks.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BatchStats {
    /// Submissions made for batched queries (one per round).
    pub rounds: u64,
    /// Batched queries answered (local terms, sums, scores).
    pub queries: u64,
    /// CPU time of the server thread, ns: taking the members' finished
    /// recordings and answering them, but not the submissions (one
    /// `queue.submit`, the mapping of every read-back buffer and the wait).
    /// One thread does it for every member, so it bounds a batch's rate
    /// whatever the GPU. It is the thread's CPU time over its life less that
    /// spent in submissions, so waiting for members does not count. 0 where
    /// the thread clock is unavailable (off Unix).
    pub host_nanos: u64,
    /// CPU time of the server thread in the submissions, ns: wgpu's
    /// `queue.submit` of every member's command buffer, the mapping of their
    /// read-back buffers and the wait (in which a software adapter may run
    /// kernels on this thread). 0 off Unix.
    pub submit_nanos: u64,
}

impl BatchStats {
    /// Mean batched queries per submission.
    pub fn mean_batch(&self) -> f64 {
        self.queries as f64 / self.rounds.max(1) as f64
    }
}

/// The field a simulation of a batch sees: a [`CoverageField`] that owns its
/// [`GpuField`] and hands its queries' recordings to the batch's server.
/// `Send`, so each simulation can run on its own thread.
pub struct BatchedField {
    member: usize,
    field: GpuField,
    tx: Sender<Message>,
    reply_tx: Sender<Mapped>,
    reply_rx: Receiver<Mapped>,
}

/// The server thread of a batch; [`BatchServer::join`] waits for it after
/// every [`BatchedField`] is dropped.
pub struct BatchServer {
    handle: JoinHandle<BatchStats>,
}

impl BatchServer {
    /// Wait for the server (it stops when every member has left) and return
    /// what it did.
    pub fn join(self) -> Result<BatchStats, Error> {
        self.handle
            .join()
            .map_err(|_| Error::Gpu("the GPU batch server panicked".into()))
    }
}

/// Serve `fields` (all on `ctx`) to one simulation each: returns the fields
/// the simulations use, in the same order, and the server.
///
/// A round waits for every live member, so each returned field must be
/// driven on its own thread (or dropped): a field parked on a thread that is
/// busy elsewhere stalls the batch.
pub fn serve(
    ctx: Arc<GpuContext>,
    fields: Vec<GpuField>,
) -> Result<(Vec<BatchedField>, BatchServer), Error> {
    if fields.iter().any(|f| !Arc::ptr_eq(f.context(), &ctx)) {
        return Err(Error::Gpu(
            "every field of a batch must be on the batch's context".into(),
        ));
    }
    let n = fields.len();
    let (tx, rx) = channel::<Message>();
    let proxies = fields
        .into_iter()
        .enumerate()
        .map(|(member, field)| {
            let (reply_tx, reply_rx) = channel();
            BatchedField {
                member,
                field,
                tx: tx.clone(),
                reply_tx,
                reply_rx,
            }
        })
        .collect();
    drop(tx);
    let handle = std::thread::Builder::new()
        .name("covsim-gpu-batch".into())
        .spawn(move || Server::new(ctx, n).run(rx))
        .map_err(|e| Error::Gpu(format!("starting the GPU batch server: {e}")))?;
    Ok((proxies, BatchServer { handle }))
}

struct Server {
    ctx: Arc<GpuContext>,
    live: Vec<bool>,
    /// Finished recordings waiting for the round, and where to answer.
    waiting: Vec<(Finished, Sender<Mapped>)>,
    stats: BatchStats,
}

impl Server {
    fn new(ctx: Arc<GpuContext>, members: usize) -> Server {
        Server {
            ctx,
            live: vec![true; members],
            waiting: Vec::new(),
            stats: BatchStats::default(),
        }
    }

    fn live_count(&self) -> usize {
        self.live.iter().filter(|&&l| l).count()
    }

    fn run(mut self, rx: Receiver<Message>) -> BatchStats {
        let start = thread_cpu_ns();
        // Ends when every proxy (and so every sender) is gone.
        while let Ok(m) = rx.recv() {
            match m.request {
                Request::Submit(f) => self.waiting.push((f, m.reply)),
                Request::Leave => self.live[m.member] = false,
            }
            if !self.waiting.is_empty() && self.waiting.len() >= self.live_count() {
                self.round();
            }
        }
        if !self.waiting.is_empty() {
            self.round();
        }
        let cpu = thread_cpu_ns().saturating_sub(start);
        self.stats.host_nanos = cpu.saturating_sub(self.stats.submit_nanos);
        self.stats
    }

    /// Submit every waiting recording at once and hand back the read-backs.
    fn round(&mut self) {
        let (list, replies): (Vec<Finished>, Vec<Sender<Mapped>>) =
            std::mem::take(&mut self.waiting).into_iter().unzip();
        self.stats.rounds += 1;
        self.stats.queries += list.len() as u64;
        let t0 = thread_cpu_ns();
        let mapped = self.ctx.submit_all(list);
        self.stats.submit_nanos += thread_cpu_ns().saturating_sub(t0);
        for (m, reply) in mapped.into_iter().zip(replies) {
            // A member that is gone: its read-back buffer is freed with the reply.
            let _ = reply.send(m);
        }
    }
}

/// CPU time of the calling thread, ns (0 off Unix).
pub fn thread_cpu_ns() -> u64 {
    #[cfg(unix)]
    {
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: clock_gettime writes the timespec it is given, nothing else.
        let r = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
        if r == 0 {
            return ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64;
        }
    }
    0
}

impl BatchedField {
    /// Encode a query into a recording of this field's own, hand it to the
    /// server for the round, and collect the answer from its read-back; the
    /// field leaves the recording whether this succeeds or not.
    fn batched<T, K>(
        &mut self,
        encode: impl FnOnce(&mut GpuField, &mut Recording) -> Result<K, Error>,
        collect: impl FnOnce(&mut GpuField, &Readback, K) -> Result<T, Error>,
    ) -> Result<T, Error> {
        let mut rec = self.field.context().recording();
        let r = encode(&mut self.field, &mut rec).and_then(|k| {
            let out = self.submit(rec.finish()?)?;
            collect(&mut self.field, &out, k)
        });
        if r.is_err() {
            self.field.leave();
        }
        r
    }

    /// Hand `f` to the server and wait for its read-back.
    fn submit(&self, f: Finished) -> Result<Readback, Error> {
        let stopped = || Error::Gpu("the GPU batch server has stopped".into());
        self.tx
            .send(Message {
                member: self.member,
                request: Request::Submit(f),
                reply: self.reply_tx.clone(),
            })
            .map_err(|_| stopped())?;
        self.reply_rx.recv().map_err(|_| stopped())?.read()
    }
}

impl CoverageField for BatchedField {
    fn info(&self) -> BackendInfo {
        self.field.info()
    }

    fn grid(&self) -> &Grid {
        self.field.grid()
    }

    fn quadrature(&self) -> Quadrature {
        self.field.quadrature()
    }

    fn set_quadrature(&mut self, q: Quadrature) {
        self.field.set_quadrature(q);
    }

    fn local_terms(&mut self, views: &[AgentView]) -> Result<StepTerms, Error> {
        self.batched(
            |f, rec| f.encode_local_terms(rec, views),
            |f, out, t| f.collect_local_terms(out, t),
        )
    }

    fn deposit(&mut self, sensors: &[Sensor], dt: f64) -> Result<(), Error> {
        self.field.deposit(sensors, dt)
    }

    fn recompute_error(&mut self) -> Result<f64, Error> {
        self.field.recompute_error()
    }

    fn subdomain_sums(&mut self, balls: &[Ball]) -> Result<Vec<SubdomainSum>, Error> {
        self.batched(
            |f, rec| f.encode_subdomain_sums(rec, balls),
            |f, out, t| f.collect_subdomain_sums(out, t),
        )
    }

    fn orientation_scores(
        &mut self,
        sensor: &Sensor,
        balls: &[Ball],
        candidates: &[(f64, f64)],
    ) -> Result<Vec<f64>, Error> {
        self.batched(
            |f, rec| f.encode_orientation_scores(rec, sensor, balls, candidates),
            |f, out, t| f.collect_orientation_scores(out, t),
        )
    }

    fn read_field(&mut self) -> Result<Vec<f32>, Error> {
        self.field.read_field()
    }
}

impl Drop for BatchedField {
    fn drop(&mut self) {
        let _ = self.tx.send(Message {
            member: self.member,
            request: Request::Leave,
            reply: self.reply_tx.clone(),
        });
    }
}
