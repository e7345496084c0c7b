//! Many simulations on one GPU with one submission per round: each
//! simulation runs on its own thread against a [`BatchedField`], a
//! [`CoverageField`] that hands its queries to one server thread. The server
//! owns the [`GpuField`]s (all on one [`GpuContext`]) and waits until every
//! live simulation is blocked on a query; then it encodes all of them — local
//! terms, subdomain sums, orientation scores, with the deposits recorded since
//! — into one [`Recording`], submits it once, reads back once, and answers.
//!
//! Each field answers exactly what it answers alone (a recording gives every
//! field the same dispatches as a solo query; `tests/gpu_context.rs`), so a
//! simulation's result does not depend on how many others share the GPU, nor
//! on the order in which their queries arrive.
//!
//! Deposits, quadrature changes, full re-sums and field read-backs are
//! answered at once, without waiting for a round: the deposit is only
//! recorded on the host, and the others are rare. A deposit is not even
//! answered: the member sends it and steps on, and a failure is the answer
//! to its next request (a member-step is one round trip to the server).

use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::Arc;
use std::thread::JoinHandle;

use super::context::{GpuContext, Recording};
use super::field::{GpuField, LocalTermsTicket, OrientationScoresTicket, SubdomainSumsTicket};
use crate::error::Error;
use crate::field::{AgentView, BackendInfo, Ball, CoverageField, StepTerms, SubdomainSum};
use crate::model::grid::Grid;
use crate::model::quadrature::Quadrature;
use crate::model::sensing::Sensor;

/// A query from a [`BatchedField`].
enum Request {
    LocalTerms(Vec<AgentView>),
    SubdomainSums(Vec<Ball>),
    OrientationScores(Sensor, Vec<Ball>, Vec<(f64, f64)>),
    Deposit(Vec<Sensor>, f64),
    SetQuadrature(Quadrature),
    RecomputeError,
    ReadField,
    /// The simulation is done with its field.
    Leave,
}

/// The server's answer.
enum Reply {
    Terms(Result<StepTerms, Error>),
    Sums(Result<Vec<SubdomainSum>, Error>),
    Scores(Result<Vec<f64>, Error>),
    Error(Result<f64, Error>),
    Field(Result<Vec<f32>, Error>),
}

/// A message: the member, its query, and where to answer.
struct Message {
    member: usize,
    request: Request,
    reply: Sender<Reply>,
}

/// What the server did, for benchmarks.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BatchStats {
    /// Submissions made for batched queries (one per round).
    pub rounds: u64,
    /// Batched queries answered (local terms, sums, scores).
    pub queries: u64,
    /// CPU time of the server thread, ns: answering requests (deposits
    /// recorded, queries queued), encoding rounds and collecting their
    /// answers, but not the submissions and their read-backs. One thread
    /// does it for every member, so it bounds a batch's rate whatever the
    /// GPU. It is the thread's CPU time over its life less that spent in
    /// submissions, so waiting for members and being descheduled while they
    /// step do not count. 0 where the thread clock is unavailable (off Unix).
    pub host_nanos: u64,
}

impl BatchStats {
    /// Mean batched queries per submission.
    pub fn mean_batch(&self) -> f64 {
        self.queries as f64 / self.rounds.max(1) as f64
    }
}

/// The field a simulation of a batch sees: a [`CoverageField`] whose queries
/// are answered by the batch's server. `Send`, so each simulation can run on
/// its own thread.
pub struct BatchedField {
    member: usize,
    grid: Grid,
    info: BackendInfo,
    quadrature: Quadrature,
    tx: Sender<Message>,
    reply_tx: Sender<Reply>,
    reply_rx: Receiver<Reply>,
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
    let (tx, rx) = channel::<Message>();
    let proxies = fields
        .iter()
        .enumerate()
        .map(|(member, f)| {
            let (reply_tx, reply_rx) = channel();
            BatchedField {
                member,
                grid: f.grid().clone(),
                info: f.info(),
                quadrature: f.quadrature(),
                tx: tx.clone(),
                reply_tx,
                reply_rx,
            }
        })
        .collect();
    drop(tx);
    let handle = std::thread::Builder::new()
        .name("covsim-gpu-batch".into())
        .spawn(move || Server::new(ctx, fields).run(rx))
        .map_err(|e| Error::Gpu(format!("starting the GPU batch server: {e}")))?;
    Ok((proxies, BatchServer { handle }))
}

/// A batched query waiting for its round.
struct Waiting {
    member: usize,
    request: Request,
    reply: Sender<Reply>,
}

/// A batched query encoded in the round's recording.
enum Ticket {
    Terms(LocalTermsTicket),
    Sums(SubdomainSumsTicket),
    Scores(OrientationScoresTicket),
}

struct Server {
    ctx: Arc<GpuContext>,
    fields: Vec<GpuField>,
    live: Vec<bool>,
    waiting: Vec<Waiting>,
    /// Per member: a deposit's failure, for its next answer.
    failed: Vec<Option<Error>>,
    stats: BatchStats,
    /// The thread's CPU time spent in submissions, ns.
    submit_nanos: u64,
}

impl Server {
    fn new(ctx: Arc<GpuContext>, fields: Vec<GpuField>) -> Server {
        let n = fields.len();
        Server {
            ctx,
            fields,
            live: vec![true; n],
            waiting: Vec::new(),
            failed: (0..n).map(|_| None).collect(),
            stats: BatchStats::default(),
            submit_nanos: 0,
        }
    }

    fn live_count(&self) -> usize {
        self.live.iter().filter(|&&l| l).count()
    }

    fn run(mut self, rx: Receiver<Message>) -> BatchStats {
        let start = thread_cpu_ns();
        // Ends when every proxy (and so every sender) is gone.
        while let Ok(m) = rx.recv() {
            self.handle(m);
            if !self.waiting.is_empty() && self.waiting.len() == self.live_count() {
                self.round();
            }
        }
        if !self.waiting.is_empty() {
            self.round();
        }
        let cpu = thread_cpu_ns().saturating_sub(start);
        self.stats.host_nanos = cpu.saturating_sub(self.submit_nanos);
        self.stats
    }

    /// Answer `m` now, or queue it for the round.
    fn handle(&mut self, m: Message) {
        let f = &mut self.fields[m.member];
        let reply = match m.request {
            // Not answered: the member goes on stepping. A failure is kept
            // and given as the answer to the member's next request.
            Request::Deposit(sensors, dt) => {
                if let Err(e) = f.deposit(&sensors, dt) {
                    self.failed[m.member].get_or_insert(e);
                }
                return;
            }
            Request::SetQuadrature(q) => {
                f.set_quadrature(q);
                return;
            }
            Request::RecomputeError => Reply::Error(f.recompute_error()),
            Request::ReadField => Reply::Field(f.read_field()),
            Request::Leave => {
                self.live[m.member] = false;
                return;
            }
            request => {
                if let Some(e) = self.failed[m.member].take() {
                    let _ = m.reply.send(failure(&request, e));
                    return;
                }
                self.waiting.push(Waiting {
                    member: m.member,
                    request,
                    reply: m.reply,
                });
                return;
            }
        };
        let reply = match self.failed[m.member].take() {
            Some(e) => failure_of(reply, e),
            None => reply,
        };
        let _ = m.reply.send(reply);
    }

    /// Encode every waiting query into one recording, submit, answer.
    fn round(&mut self) {
        let waiting = std::mem::take(&mut self.waiting);
        let mut rec: Recording = self.ctx.recording();
        let mut encoded = Vec::with_capacity(waiting.len());
        for w in waiting {
            let f = &mut self.fields[w.member];
            let t = match &w.request {
                Request::LocalTerms(v) => f.encode_local_terms(&mut rec, v).map(Ticket::Terms),
                Request::SubdomainSums(b) => f.encode_subdomain_sums(&mut rec, b).map(Ticket::Sums),
                Request::OrientationScores(s, b, c) => f
                    .encode_orientation_scores(&mut rec, s, b, c)
                    .map(Ticket::Scores),
                _ => unreachable!("only batched queries wait"),
            };
            encoded.push((w, t));
        }
        self.stats.rounds += 1;
        self.stats.queries += encoded.len() as u64;
        let t0 = thread_cpu_ns();
        let out = rec.submit();
        self.submit_nanos += thread_cpu_ns().saturating_sub(t0);
        for (w, t) in encoded {
            let f = &mut self.fields[w.member];
            let failed = match (t, &out) {
                (Ok(t), Ok(out)) => {
                    let reply = match t {
                        Ticket::Terms(t) => Reply::Terms(f.collect_local_terms(out, t)),
                        Ticket::Sums(t) => Reply::Sums(f.collect_subdomain_sums(out, t)),
                        Ticket::Scores(t) => Reply::Scores(f.collect_orientation_scores(out, t)),
                    };
                    let _ = w.reply.send(reply);
                    continue;
                }
                (Err(e), _) => e.to_string(),
                (Ok(_), Err(e)) => e.to_string(),
            };
            // The round failed: every query in it gets the error.
            f.leave();
            let _ = w.reply.send(failure(&w.request, Error::Gpu(failed)));
        }
    }
}

/// The answer to `request` when it fails with `e`.
fn failure(request: &Request, e: Error) -> Reply {
    match request {
        Request::LocalTerms(_) => Reply::Terms(Err(e)),
        Request::SubdomainSums(_) => Reply::Sums(Err(e)),
        Request::OrientationScores(..) => Reply::Scores(Err(e)),
        // Answered at once, never queued: their failure comes from
        // `failure_of`. Deposits, quadrature changes and leaving get none.
        Request::RecomputeError
        | Request::ReadField
        | Request::Deposit(..)
        | Request::SetQuadrature(_)
        | Request::Leave => Reply::Error(Err(e)),
    }
}

/// `reply` made a failure with `e` (an earlier deposit failed).
fn failure_of(reply: Reply, e: Error) -> Reply {
    match reply {
        Reply::Terms(_) => Reply::Terms(Err(e)),
        Reply::Sums(_) => Reply::Sums(Err(e)),
        Reply::Scores(_) => Reply::Scores(Err(e)),
        Reply::Error(_) => Reply::Error(Err(e)),
        Reply::Field(_) => Reply::Field(Err(e)),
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
    /// Hand the server `request`.
    fn send(&self, request: Request) -> Result<(), Error> {
        self.tx
            .send(Message {
                member: self.member,
                request,
                reply: self.reply_tx.clone(),
            })
            .map_err(|_| Error::Gpu("the GPU batch server has stopped".into()))
    }

    /// Ask the server and wait for its answer.
    fn ask(&self, request: Request) -> Result<Reply, Error> {
        self.send(request)?;
        self.reply_rx
            .recv()
            .map_err(|_| Error::Gpu("the GPU batch server has stopped".into()))
    }
}

fn unexpected<T>() -> Result<T, Error> {
    Err(Error::Gpu(
        "the GPU batch server answered another query".into(),
    ))
}

impl CoverageField for BatchedField {
    fn info(&self) -> BackendInfo {
        self.info.clone()
    }

    fn grid(&self) -> &Grid {
        &self.grid
    }

    fn quadrature(&self) -> Quadrature {
        self.quadrature
    }

    fn set_quadrature(&mut self, q: Quadrature) {
        self.quadrature = q;
        // Not answered; a stopped server fails the next query instead.
        let _ = self.send(Request::SetQuadrature(q));
    }

    fn local_terms(&mut self, views: &[AgentView]) -> Result<StepTerms, Error> {
        match self.ask(Request::LocalTerms(views.to_vec()))? {
            Reply::Terms(r) => r,
            _ => unexpected(),
        }
    }

    /// Sent without waiting for an answer (a member-step then costs one
    /// round trip to the server, not two); a failure is the answer to the
    /// member's next query.
    fn deposit(&mut self, sensors: &[Sensor], dt: f64) -> Result<(), Error> {
        self.send(Request::Deposit(sensors.to_vec(), dt))
    }

    fn recompute_error(&mut self) -> Result<f64, Error> {
        match self.ask(Request::RecomputeError)? {
            Reply::Error(r) => r,
            _ => unexpected(),
        }
    }

    fn subdomain_sums(&mut self, balls: &[Ball]) -> Result<Vec<SubdomainSum>, Error> {
        match self.ask(Request::SubdomainSums(balls.to_vec()))? {
            Reply::Sums(r) => r,
            _ => unexpected(),
        }
    }

    fn orientation_scores(
        &mut self,
        sensor: &Sensor,
        balls: &[Ball],
        candidates: &[(f64, f64)],
    ) -> Result<Vec<f64>, Error> {
        let req = Request::OrientationScores(*sensor, balls.to_vec(), candidates.to_vec());
        match self.ask(req)? {
            Reply::Scores(r) => r,
            _ => unexpected(),
        }
    }

    fn read_field(&mut self) -> Result<Vec<f32>, Error> {
        match self.ask(Request::ReadField)? {
            Reply::Field(r) => r,
            _ => unexpected(),
        }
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
