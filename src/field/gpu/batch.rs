//! Many simulations on one GPU with one submission per round. Each
//! simulation sees a [`CoverageField`] that keeps its field's host half
//! ([`FieldHost`]: the per-subdomain sums, the records of each query) on
//! the simulation's side and hands the server an [`Ask`] per query: the
//! deposit it recorded since, and the local terms, subdomain sums,
//! orientation scores, a full re-sum or the field (`member.rs`). The
//! simulations run as coroutines of one driver thread per core ([`drive`],
//! `drive.rs`), or each on a thread of its own against its
//! [`BatchedField`]. The fields live in the server's [`GpuGroup`]s (one per
//! grid, target and spread, each its members' fields in one set of
//! buffers). The server waits until every live member has asked, encodes
//! the round with one dispatch per kernel for all the members of a group
//! (plus one per member for sums and scores), submits it once, reads it
//! back once, and hands each member its bytes.
//!
//! Among obstacles a group's members share one clutter (its masks live in
//! the group's buffers): members with different clutters, or none, are in
//! different groups. A member given its clutter after it was served
//! (`CoverageField::set_clutter` before its first query, as a simulation
//! does) reads its field back, zeroes its solid voxels and asks the server
//! to move it, with that field, into a group of its clutter
//! ([`Query::SetClutter`](super::group::Query)); the members that ask in one
//! round share the new groups, and a group left without members is freed.
//!
//! So a round costs a few wgpu calls and one command buffer whatever the
//! number of members, and the host work per member (its records and
//! answers) is done where the member runs. Each member answers exactly
//! what its field answers alone (the same records, spreads and partials;
//! `tests/gpu_batch.rs`), so a simulation's result does not depend on how
//! many others share the GPU, how they are driven, nor on the order in
//! which they ask.

mod drive;
mod live;
mod member;

use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::Arc;
use std::thread::JoinHandle;

pub use drive::{drive, drive_collect, driver_threads};
pub use live::LiveBatch;
pub use member::BatchedField;

use super::context::GpuContext;
use super::field::GpuField;
use super::group::{Ask, GpuGroup, Query, Reply, Shape};
use super::source::Variant;
use super::store::FieldStore;
use super::GpuOptions;
use crate::error::Error;
use crate::field::{Backend, BackendInfo};
use member::Member;

/// What members hand the server.
enum Request {
    /// Queries of members (each at most one per round), to go into the
    /// next round; answered in one message, in the same order.
    Asks(Vec<(usize, Box<Ask>)>),
    /// The member is done with its field.
    Leave(usize),
    /// The member will not ask until it is woken ([`LiveBatch`]): rounds
    /// stop waiting for it, and an ask it makes meanwhile rides along with
    /// the next round (alone, if no member is awake).
    Idle(usize),
    /// The members will ask: rounds wait for them again.
    Wake(Vec<usize>),
    /// A member joins the running batch ([`LiveBatch::join`]), awake.
    Join(Box<live::Joining>),
}

/// The replies to a [`Request::Asks`], in its order.
type Replies = Vec<Result<Reply, Error>>;

/// A request and where to answer it.
struct Message {
    request: Request,
    reply: Option<Sender<Replies>>,
}
/// What the server did, for benchmarks.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BatchStats {
    /// Submissions made for batched queries (one per round).
    pub rounds: u64,
    /// Batched queries answered (local terms, sums, scores).
    pub queries: u64,
    /// CPU time of the server thread, ns: taking the members' asks,
    /// encoding the round and answering them, but not the submission (one
    /// `queue.submit`, the mapping of the read-back buffer and the wait).
    /// One thread does it for every member, so it bounds a batch's rate
    /// whatever the GPU. It is the thread's CPU time over its life less that
    /// spent in submissions, so waiting for members does not count. 0 where
    /// the thread clock is unavailable (off Unix).
    pub host_nanos: u64,
    /// CPU time of the server thread in the submissions, ns: wgpu's
    /// `queue.submit` of the round's command buffer, the mapping of its
    /// read-back buffer and the wait (in which a software adapter may run
    /// kernels on this thread). 0 off Unix.
    pub submit_nanos: u64,
}

impl BatchStats {
    /// Mean batched queries per submission.
    pub fn mean_batch(&self) -> f64 {
        self.queries as f64 / self.rounds.max(1) as f64
    }

    /// What `self` and `other` (another server of the batch) did together.
    fn add(self, other: BatchStats) -> BatchStats {
        BatchStats {
            rounds: self.rounds + other.rounds,
            queries: self.queries + other.queries,
            host_nanos: self.host_nanos + other.host_nanos,
            submit_nanos: self.submit_nanos + other.submit_nanos,
        }
    }
}

/// The server threads of a batch, one per cohort ([`serve_cohorts`]);
/// [`BatchServer::join`] waits for them after every [`BatchedField`] is
/// dropped.
pub struct BatchServer {
    handles: Vec<JoinHandle<BatchStats>>,
}

impl BatchServer {
    /// Server threads (cohorts) of the batch.
    pub fn servers(&self) -> usize {
        self.handles.len()
    }

    /// Wait for the servers (each stops when every member of its cohort has
    /// left) and return what they did together.
    pub fn join(self) -> Result<BatchStats, Error> {
        let mut total = BatchStats::default();
        let mut panicked = false;
        for h in self.handles {
            match h.join() {
                Ok(s) => total = total.add(s),
                Err(_) => panicked = true,
            }
        }
        if panicked {
            return Err(Error::Gpu("a GPU batch server panicked".into()));
        }
        Ok(total)
    }
}

/// Most members of one group on a CPU adapter (lavapipe). A round runs
/// group after group, so each group's boxes and subdomains stay in the
/// host's caches from its deposit through its re-sum to its local terms;
/// one group of every member streams them all from memory three times.
/// paper-control × 256 on lavapipe (2-vCPU VM, 5 steps, one run each):
/// 317 member-steps/s in groups of 8, 381 of 16, 273 of 32, 123 of 64
/// (one dispatch per member and kernel: 245). A hardware GPU takes every
/// member its buffers hold in one group.
const CPU_ADAPTER_GROUP: usize = 16;

/// The groups of `shapes` (one per member, in order): per group, its
/// shape and its members (indices into `shapes`), in order, each group at
/// most as large as one store holds on `ctx` (and [`CPU_ADAPTER_GROUP`] on a
/// CPU adapter).
fn plan_groups(ctx: &GpuContext, shapes: &[&Shape]) -> Vec<(Shape, Vec<usize>)> {
    let mut keys: Vec<(Shape, Vec<usize>)> = Vec::new();
    for (i, s) in shapes.iter().enumerate() {
        match keys.iter_mut().find(|(k, _)| k.fits(s)) {
            Some((_, members)) => members.push(i),
            None => keys.push(((*s).clone(), vec![i])),
        }
    }
    let mut out = Vec::new();
    for (shape, members) in keys {
        for run in members.chunks(group_cap(ctx, &shape)) {
            out.push((shape.clone(), run.to_vec()));
        }
    }
    out
}

/// Most members of `shape` in one group on `ctx`: as many as one store
/// holds (and [`CPU_ADAPTER_GROUP`] on a CPU adapter).
fn group_cap(ctx: &GpuContext, shape: &Shape) -> usize {
    let variant = Variant::of(shape.clutter.is_some());
    let cap = FieldStore::capacity(ctx, &shape.grid, &GpuOptions::default(), variant).max(1);
    if ctx.adapter().hardware {
        cap
    } else {
        cap.min(CPU_ADAPTER_GROUP)
    }
}

/// A store for `members` fields of `shape` on `ctx`.
fn group_store(ctx: &GpuContext, shape: &Shape, members: usize) -> Result<FieldStore, Error> {
    FieldStore::new(
        ctx,
        &shape.grid,
        shape.target,
        shape.side,
        members,
        &GpuOptions::default(),
        shape.clutter.clone(),
    )
}

/// Serve `fields` (all on `ctx`) to one simulation each: returns the fields
/// the simulations use, in the same order, and the server. Each field's `Q`
/// and sums move into the server's groups (on the GPU: a copy).
///
/// A round waits for every live member, so the returned fields must be
/// run by [`drive`], or each on a thread of its own (or dropped): a field
/// parked on a thread that is busy elsewhere stalls the batch.
pub fn serve(
    ctx: Arc<GpuContext>,
    fields: Vec<GpuField>,
) -> Result<(Vec<BatchedField>, BatchServer), Error> {
    serve_cohorts(ctx, fields, 1)
}

/// [`serve`] in `cohorts` cohorts: the members, in order, split into that
/// many runs of (nearly) equal size, each run with a server thread and
/// groups of its own. A cohort's round waits only for its own members, so
/// while one cohort's submission is on the GPU (its round trip) the others'
/// members compute and their servers encode: up to `cohorts` rounds are in
/// flight, and the servers' host work runs on as many threads. [`drive`]
/// gives every cohort drivers of its own. A member answers the same bits in
/// any cohort (its records and partials are its own), so the split changes
/// no result (`tests/gpu_batch.rs`). `cohorts` is at least 1 and at most
/// the number of fields.
pub fn serve_cohorts(
    ctx: Arc<GpuContext>,
    fields: Vec<GpuField>,
    cohorts: usize,
) -> Result<(Vec<BatchedField>, BatchServer), Error> {
    if fields.iter().any(|f| !Arc::ptr_eq(f.context(), &ctx)) {
        return Err(Error::Gpu(
            "every field of a batch must be on the batch's context".into(),
        ));
    }
    let n = fields.len();
    let k = cohorts.clamp(1, n.max(1));
    let mut rest = fields.into_iter();
    let mut all = Vec::with_capacity(n);
    let mut handles = Vec::with_capacity(k);
    for c in 0..k {
        // Cohort c: members [c n / k, (c + 1) n / k).
        let run: Vec<GpuField> = rest.by_ref().take((c + 1) * n / k - c * n / k).collect();
        let (mut proxies, handle) = serve_one(ctx.clone(), run, c)?;
        all.append(&mut proxies);
        handles.push(handle);
    }
    Ok((all, BatchServer { handles }))
}

/// One cohort's fields and its server thread.
fn serve_one(
    ctx: Arc<GpuContext>,
    fields: Vec<GpuField>,
    cohort: usize,
) -> Result<(Vec<BatchedField>, JoinHandle<BatchStats>), Error> {
    let label = ctx.adapter().label();
    let mut parts = Vec::with_capacity(fields.len());
    for f in fields {
        let (_, store, host) = f.into_parts()?;
        let shape = Shape::of(&host);
        parts.push((Some(store), host, shape));
    }
    // Members of one shape (clutter included), in order, in groups as large
    // as the adapter holds.
    let shapes: Vec<&Shape> = parts.iter().map(|p| &p.2).collect();
    let plan = plan_groups(&ctx, &shapes);
    let mut groups: Vec<Option<GpuGroup>> = Vec::new();
    let mut shapes: Vec<Shape> = Vec::new();
    let mut slot_of = vec![(0usize, 0usize); parts.len()];
    for (shape, run) in plan {
        let store = group_store(&ctx, &shape, run.len())?;
        let mut enc = ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("covsim batch fields"),
            });
        for (slot, &i) in run.iter().enumerate() {
            if let Some(src) = &parts[i].0 {
                store.copy_in(&mut enc, src, slot);
            }
            slot_of[i] = (groups.len(), slot);
        }
        ctx.submit_counted([enc.finish()]);
        // The fields' own buffers go once copied: at most one group's
        // worth of fields is held twice.
        ctx.wait()?;
        for &i in &run {
            parts[i].0 = None;
        }
        groups.push(Some(GpuGroup::new(&ctx, store, shape.n_subs, shape.serial)));
        shapes.push(shape);
    }
    ctx.wait()?;
    ctx.check()?;
    let n = parts.len();
    let (tx, rx) = channel::<Message>();
    let proxies = parts
        .into_iter()
        .enumerate()
        .map(|(member, (_, host, _))| {
            let info = BackendInfo {
                backend: Backend::Gpu,
                adapter: label.clone(),
            };
            BatchedField::new(Member::new(member, host, info), cohort, tx.clone())
        })
        .collect();
    drop(tx);
    let handle = std::thread::Builder::new()
        .name(format!("covsim-gpu-batch-{cohort}"))
        .spawn(move || Server::new(ctx, groups, shapes, slot_of, n).run(rx))
        .map_err(|e| Error::Gpu(format!("starting the GPU batch server: {e}")))?;
    Ok((proxies, handle))
}

struct Server {
    ctx: Arc<GpuContext>,
    /// The groups; `None` once every member has left or moved out.
    groups: Vec<Option<GpuGroup>>,
    /// The shape of each group's members.
    shapes: Vec<Shape>,
    /// Per member: its group and its slot there.
    slot_of: Vec<(usize, usize)>,
    live: Vec<bool>,
    /// Per member: whether rounds wait for it (all, but for members of a
    /// [`LiveBatch`] between its steps).
    awake: Vec<bool>,
    /// Asks waiting for the round, by member.
    waiting: Vec<(usize, Box<Ask>)>,
    /// Where to answer them: a channel per message and its number of asks,
    /// in the order of `waiting`.
    answer: Vec<(Sender<Replies>, usize)>,
    stats: BatchStats,
}

impl Server {
    fn new(
        ctx: Arc<GpuContext>,
        groups: Vec<Option<GpuGroup>>,
        shapes: Vec<Shape>,
        slot_of: Vec<(usize, usize)>,
        members: usize,
    ) -> Server {
        Server {
            ctx,
            groups,
            shapes,
            slot_of,
            live: vec![true; members],
            awake: vec![true; members],
            waiting: Vec::new(),
            answer: Vec::new(),
            stats: BatchStats::default(),
        }
    }

    /// Whether every live, awake member has an ask waiting (one at most
    /// each: a member waits for its reply).
    fn all_asked(&self) -> bool {
        let awake = |m: usize| self.live[m] && self.awake[m];
        let asking = self.waiting.iter().filter(|(m, _)| awake(*m)).count();
        asking >= (0..self.live.len()).filter(|&m| awake(m)).count()
    }

    fn run(mut self, rx: Receiver<Message>) -> BatchStats {
        let start = thread_cpu_ns();
        // Ends when every proxy (and so every sender) is gone.
        while let Ok(m) = rx.recv() {
            match m.request {
                Request::Asks(list) => {
                    if let Some(tx) = m.reply {
                        self.answer.push((tx, list.len()));
                    }
                    self.waiting.extend(list);
                }
                Request::Leave(member) => {
                    self.live[member] = false;
                    self.free_empty_groups();
                }
                Request::Idle(member) => self.awake[member] = false,
                Request::Wake(members) => {
                    for m in members {
                        self.awake[m] = true;
                    }
                }
                Request::Join(j) => self.join(*j),
            }
            if !self.waiting.is_empty() && self.all_asked() {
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

    /// Encode every waiting ask into one recording, submit it, and hand
    /// each member its reply.
    fn round(&mut self) {
        let waiting = std::mem::take(&mut self.waiting);
        let answer = std::mem::take(&mut self.answer);
        self.stats.rounds += 1;
        self.stats.queries += waiting.len() as u64;
        match self.encode_submit(&waiting) {
            Ok(replies) => {
                let mut replies = replies.into_iter();
                for (tx, n) in answer {
                    // A member that is gone does not read its reply.
                    let _ = tx.send(replies.by_ref().take(n).map(Ok).collect());
                }
            }
            Err(e) => {
                // Every member of the round gets the error.
                let msg = e.gpu_message();
                for (tx, n) in answer {
                    let _ = tx.send((0..n).map(|_| Err(Error::Gpu(msg.clone()))).collect());
                }
            }
        }
    }

    /// Free the groups no live member is in.
    fn free_empty_groups(&mut self) {
        for (g, group) in self.groups.iter_mut().enumerate() {
            let used = (0..self.live.len()).any(|m| self.live[m] && self.slot_of[m].0 == g);
            if !used {
                *group = None;
            }
        }
    }

    /// Move the members of `waiting` that ask [`Query::SetClutter`] into new
    /// groups of their shapes (those asking in one round share them), their
    /// fields written there; the groups left empty are freed.
    fn regroup(&mut self, waiting: &[(usize, Box<Ask>)]) -> Result<(), Error> {
        let moving: Vec<(usize, &Shape, &[f32])> = waiting
            .iter()
            .filter_map(|(m, a)| match &a.query {
                Query::SetClutter { shape, field } => Some((*m, &**shape, &field[..])),
                _ => None,
            })
            .collect();
        if moving.is_empty() {
            return Ok(());
        }
        let shapes: Vec<&Shape> = moving.iter().map(|x| x.1).collect();
        for (shape, run) in plan_groups(&self.ctx, &shapes) {
            let store = group_store(&self.ctx, &shape, run.len())?;
            let group = GpuGroup::new(&self.ctx, store, shape.n_subs, shape.serial);
            for (slot, &i) in run.iter().enumerate() {
                let (m, _, field) = moving[i];
                group.write_field(&self.ctx, slot, field);
                self.slot_of[m] = (self.groups.len(), slot);
            }
            self.groups.push(Some(group));
            self.shapes.push(shape);
        }
        self.free_empty_groups();
        Ok(())
    }

    fn encode_submit(&mut self, waiting: &[(usize, Box<Ask>)]) -> Result<Vec<Reply>, Error> {
        self.ctx.check()?;
        self.regroup(waiting)?;
        let mut rec = self.ctx.recording();
        let mut encoded = Vec::with_capacity(self.groups.len());
        for (g, group) in self.groups.iter_mut().enumerate() {
            let Some(group) = group else {
                continue;
            };
            let asks: Vec<(usize, usize, &Ask)> = waiting
                .iter()
                .enumerate()
                .filter(|(_, (m, _))| self.slot_of[*m].0 == g)
                .map(|(k, (m, a))| (k, self.slot_of[*m].1, &**a))
                .collect();
            if asks.is_empty() {
                continue;
            }
            let list: Vec<(usize, &Ask)> = asks.iter().map(|&(_, s, a)| (s, a)).collect();
            let e = group.encode(&self.ctx, &mut rec, &list)?;
            encoded.push((asks.iter().map(|a| a.0).collect::<Vec<_>>(), e));
        }
        let finished = rec.finish()?;
        let t0 = thread_cpu_ns();
        let mapped = self.ctx.submit_all(vec![finished]).pop();
        self.stats.submit_nanos += thread_cpu_ns().saturating_sub(t0);
        let out = mapped
            .ok_or_else(|| Error::Gpu("nothing was submitted".into()))?
            .read()?;
        let mut replies: Vec<Reply> = (0..waiting.len()).map(|_| Reply::default()).collect();
        for (ks, e) in encoded {
            for (k, r) in ks.into_iter().zip(GpuGroup::collect(&out, e)) {
                replies[k] = r;
            }
        }
        Ok(replies)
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
