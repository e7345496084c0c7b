//! [`LiveBatch`]: a batch whose members come and go while it runs, for
//! callers that step many simulations one step at a time (the RL batched
//! environment, `python/src/env.rs`), not each to its end as a sweep does.
//!
//! A member [`LiveBatch::join`]s with its start field, which goes into a
//! free slot of a group of its shape (one left by a member that has gone),
//! or into a new group sized for the members still to join. Its field is a
//! [`BatchedField`]: each simulation runs on a thread of its own, as
//! [`super::serve`]'s fields may. Between two steps a member is
//! [`LiveBatch::idle`]: rounds do not wait for it, so the members that are
//! still stepping are served, and a query it makes meanwhile (a read-out
//! from Python) goes in the next round, alone if no member is awake. The
//! caller [`LiveBatch::wake`]s the members it is about to step, before any
//! of them asks, so that a round waits for all of them: one submission per
//! round of queries, whatever the number of members.
//!
//! A joining member's first query must be a full re-sum
//! (`CoverageField::recompute_error`), which sets its host's sums from the
//! start field, as `GpuField::on` does alone.

use std::sync::mpsc::{channel, Sender};
use std::sync::Arc;

use super::member::{BatchedField, Member};
use super::{group_cap, group_store, Message, Request, Server};
use crate::error::Error;
use crate::field::gpu::context::GpuContext;
use crate::field::gpu::dispatch::WorkgroupSpread;
use crate::field::gpu::group::{GpuGroup, Shape};
use crate::field::gpu::host::FieldHost;
use crate::field::occlusion::Occluder;
use crate::field::{Backend, BackendInfo};
use crate::model::clutter::Clutter;
use crate::model::grid::Grid;

/// A member joining: its shape, its start field (solid voxels already 0),
/// the members still to join with it (sizing a new group) and where its
/// number goes.
pub(super) struct Joining {
    shape: Shape,
    field: Vec<f32>,
    room: usize,
    reply: Sender<Result<usize, Error>>,
}

/// A running batch on one context that members join and leave at any time.
pub struct LiveBatch {
    ctx: Arc<GpuContext>,
    tx: Sender<Message>,
    /// The process that started the server thread (a forked child has none).
    pid: u32,
}

impl LiveBatch {
    /// A batch with no member yet, its server thread started.
    pub fn new(ctx: Arc<GpuContext>) -> Result<LiveBatch, Error> {
        let (tx, rx) = channel::<Message>();
        let c = ctx.clone();
        std::thread::Builder::new()
            .name("covsim-gpu-batch-live".into())
            .spawn(move || Server::new(c, Vec::new(), Vec::new(), Vec::new(), 0).run(rx))
            .map_err(|e| Error::Gpu(format!("starting the GPU batch server: {e}")))?;
        Ok(LiveBatch {
            ctx,
            tx,
            pid: std::process::id(),
        })
    }

    /// The context every member's field is on.
    pub fn context(&self) -> &Arc<GpuContext> {
        &self.ctx
    }

    /// An error in a process forked from the one that made the batch: its
    /// server thread did not come along.
    fn check_process(&self) -> Result<(), Error> {
        if std::process::id() != self.pid {
            return Err(Error::Gpu(
                "a GPU batch cannot be used in a forked child (make the environment in the child)"
                    .into(),
            ));
        }
        Ok(())
    }

    /// A new member: a field on `grid` with target `target`, subdomains of
    /// `side` voxels, start field `initial` (zero when `None`) and
    /// obstacles `clutter`, awake; `room` members (this one included) are
    /// about to join, so a new group is made large enough for them. Its
    /// first query must be `recompute_error`.
    pub fn join(
        &self,
        grid: Grid,
        target: f64,
        side: usize,
        initial: Option<Vec<f32>>,
        clutter: Option<Arc<Clutter>>,
        room: usize,
    ) -> Result<BatchedField, Error> {
        self.check_process()?;
        let n = grid.len();
        let mut field = match initial {
            Some(q) if q.len() != n => {
                return Err(Error::Gpu(format!(
                    "initial field has {} values, the grid has {n}",
                    q.len()
                )))
            }
            Some(q) => q,
            None => vec![0.0; n],
        };
        let spread = WorkgroupSpread::for_adapter(self.ctx.adapter().hardware);
        let max_dim = self.ctx.limits.max_compute_workgroups_per_dimension;
        let mut host = FieldHost::new(grid.clone(), target, side, spread, max_dim);
        if let Some(c) = clutter {
            if c.solid().n() != grid.n {
                return Err(Error::Other(format!(
                    "obstacle masks of {:?} voxels for a grid of {:?}",
                    c.solid().n(),
                    grid.n
                )));
            }
            for idx in c.solid().ones() {
                field[idx] = 0.0;
            }
            host.set_occluder(Some(Arc::new(Occluder::new(&grid, c))));
        }
        let (reply, rx) = channel();
        let joining = Joining {
            shape: Shape::of(&host),
            field,
            room,
            reply,
        };
        let stopped = || Error::Gpu("the GPU batch server has stopped".into());
        self.tx
            .send(Message {
                request: Request::Join(Box::new(joining)),
                reply: None,
            })
            .map_err(|_| stopped())?;
        let member = rx.recv().map_err(|_| stopped())??;
        let info = BackendInfo {
            backend: Backend::Gpu,
            adapter: self.ctx.adapter().label(),
        };
        Ok(BatchedField::new(
            Member::new(member, host, info),
            0,
            self.tx.clone(),
        ))
    }

    /// Rounds stop waiting for `member` until it is woken.
    pub fn idle(&self, member: usize) {
        let _ = self.tx.send(Message {
            request: Request::Idle(member),
            reply: None,
        });
    }

    /// Rounds wait for `members` again: call before any of them asks.
    pub fn wake(&self, members: Vec<usize>) -> Result<(), Error> {
        self.check_process()?;
        self.tx
            .send(Message {
                request: Request::Wake(members),
                reply: None,
            })
            .map_err(|_| Error::Gpu("the GPU batch server has stopped".into()))
    }
}

impl Server {
    /// Take in a joining member: a free slot of a group of its shape, or a
    /// new group for it and the `room - 1` members joining after it; its
    /// start field is written there (before the next submission).
    pub(super) fn join(&mut self, j: Joining) {
        let r = self.place(&j.shape, j.room).map(|(g, slot)| {
            if let Some(group) = &self.groups[g] {
                group.write_field(&self.ctx, slot, &j.field);
            }
            self.slot_of.push((g, slot));
            self.live.push(true);
            self.awake.push(true);
            self.live.len() - 1
        });
        // A member that stopped waiting does not read its number.
        let _ = j.reply.send(r);
    }

    fn place(&mut self, shape: &Shape, room: usize) -> Result<(usize, usize), Error> {
        for (g, group) in self.groups.iter().enumerate() {
            let Some(group) = group else {
                continue;
            };
            if !self.shapes[g].fits(shape) {
                continue;
            }
            let used: Vec<usize> = (0..self.live.len())
                .filter(|&m| self.live[m] && self.slot_of[m].0 == g)
                .map(|m| self.slot_of[m].1)
                .collect();
            if let Some(slot) = (0..group.capacity()).find(|s| !used.contains(s)) {
                return Ok((g, slot));
            }
        }
        let size = room.clamp(1, group_cap(&self.ctx, shape));
        let store = group_store(&self.ctx, shape, size)?;
        self.groups.push(Some(GpuGroup::new(
            &self.ctx,
            store,
            shape.n_subs,
            shape.serial,
        )));
        self.shapes.push(shape.clone());
        Ok((self.groups.len() - 1, 0))
    }
}
