//! A batch member's side of its field: [`Member`] keeps the field's host
//! half ([`FieldHost`]: the per-subdomain sums, the records of each query)
//! and the deposit recorded since its last query, and turns every
//! [`CoverageField`] query into one [`Ask`] for the server. How the ask
//! travels is the only difference between the two fields a member can see:
//!
//! - [`BatchedField`] sends it to the server and waits for the reply (a
//!   simulation on a thread of its own);
//! - [`Driven`] suspends the member's coroutine with it, and its driver
//!   (`super::drive`) hands the asks of all its coroutines to the server in
//!   one message.
//!
//! Both answer exactly the same bits: the records, spreads and partials are
//! the member's own either way.

use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::Arc;

use corosensei::Yielder;

use super::{Message, Replies, Request};
use crate::error::Error;
use crate::field::gpu::field::same_clutter;
use crate::field::gpu::group::{Ask, Query, Reply, Shape};
use crate::field::gpu::host::{DepositAsk, FieldHost};
use crate::field::gpu::layout::{BallRec, SubStat};
use crate::field::occlusion::Occluder;
use crate::field::{AgentView, BackendInfo, Ball, CoverageField, StepTerms, SubdomainSum};
use crate::model::clutter::Clutter;
use crate::model::grid::Grid;
use crate::model::quadrature::Quadrature;
use crate::model::sensing::Sensor;

/// How one ask reaches the server and its reply comes back.
type SendAsk<'a> = dyn FnMut(Box<Ask>) -> Result<Reply, Error> + 'a;

fn stopped() -> Error {
    Error::Gpu("the GPU batch server has stopped".into())
}

/// A member's host half of its field and its pending deposit.
pub(super) struct Member {
    pub member: usize,
    host: FieldHost,
    info: BackendInfo,
    /// The deposit recorded since the last query.
    pending: Option<DepositAsk>,
}

impl Member {
    pub fn new(member: usize, host: FieldHost, info: BackendInfo) -> Member {
        Member {
            member,
            host,
            info,
            pending: None,
        }
    }

    /// Ask `query` (with the deposit recorded since) through `send`, whose
    /// reply must carry `bytes` bytes of data; the re-sum of the deposit's
    /// subdomains is applied. A reply of another size (only a fault of the
    /// driver or the server can send one: another member's, or a short
    /// read-back) is an error, before any of it is used.
    fn ask(&mut self, query: Query, bytes: usize, send: &mut SendAsk) -> Result<Reply, Error> {
        let deposit = self.pending.take();
        let full = matches!(query, Query::FullError | Query::SetClutter { .. });
        let touched = deposit.as_ref().map(|d| d.touched.clone());
        let r = send(Box::new(Ask { deposit, query }))?;
        let stats = if full {
            self.host.subs.len()
        } else {
            touched.as_ref().map_or(0, Vec::len)
        };
        if r.resum.len() != stats || r.data.len() != bytes {
            return Err(Error::Gpu(format!(
                "batch member {}: a reply of {} subdomain sums and {} bytes, expected {stats} and {bytes}",
                self.member,
                r.resum.len(),
                r.data.len()
            )));
        }
        if full {
            self.host.set_all(&r.resum);
        } else if let Some(t) = touched {
            self.host.apply_stats(&t, &r.resum);
        }
        Ok(r)
    }

    fn local_terms(&mut self, views: &[AgentView], send: &mut SendAsk) -> Result<StepTerms, Error> {
        let ask = self.host.local_terms_ask(views)?;
        let wg = ask.as_ref().map_or(1, |a| a.wg);
        // 8 f32 per workgroup of each agent.
        let bytes = ask
            .as_ref()
            .map_or(0, |a| a.recs.len() * a.wg as usize * 32);
        let r = self.ask(Query::LocalTerms(ask), bytes, send)?;
        let part: Vec<f32> = bytemuck::pod_collect_to_vec(&r.data);
        Ok(self.host.local_terms_of(&part, views.len(), wg))
    }

    fn deposit(&mut self, sensors: &[Sensor], dt: f64, send: &mut SendAsk) -> Result<(), Error> {
        // Checked before an earlier deposit goes: a refused one leaves the
        // field as it was.
        let ask = self.host.deposit_ask(sensors, dt)?;
        if self.pending.is_some() {
            self.ask(Query::Flush, 0, send)?;
        }
        self.pending = ask;
        Ok(())
    }

    fn recompute_error(&mut self, send: &mut SendAsk) -> Result<f64, Error> {
        self.ask(Query::FullError, 0, send)?;
        Ok(self.host.error())
    }

    fn subdomain_sums(
        &mut self,
        balls: &[Ball],
        send: &mut SendAsk,
    ) -> Result<Vec<SubdomainSum>, Error> {
        let list = self.host.subdomains_of_balls(balls);
        let recs: Vec<BallRec> = balls
            .iter()
            .map(|b| BallRec::new(&self.host.grid, b))
            .collect();
        let (params, dims) = self.host.list_params(list.len(), true, recs.len());
        let bytes = list.len() * std::mem::size_of::<SubStat>();
        let query = Query::SubdomainSums {
            list: list.clone(),
            balls: if recs.is_empty() {
                vec![BallRec::default()]
            } else {
                recs
            },
            params,
            dims,
        };
        let r = self.ask(query, bytes, send)?;
        let stats: Vec<_> = bytemuck::pod_collect_to_vec(&r.data);
        Ok(self.host.subdomain_sums_of(&list, &stats))
    }

    fn orientation_scores(
        &mut self,
        sensor: &Sensor,
        balls: &[Ball],
        candidates: &[(f64, f64)],
        send: &mut SendAsk,
    ) -> Result<Vec<f64>, Error> {
        let ask = self.host.orient_ask(sensor, balls, candidates)?;
        let wg = self.host.orient_wg(sensor, balls.len());
        // One f32 per workgroup of each candidate (none without candidates).
        let bytes = ask
            .as_ref()
            .map_or(0, |_| candidates.len() * wg as usize * 4);
        let r = self.ask(Query::OrientationScores(ask), bytes, send)?;
        let part: Vec<f32> = bytemuck::pod_collect_to_vec(&r.data);
        Ok(self.host.orientation_scores_of(&part, candidates.len(), wg))
    }

    fn voronoi_moments(
        &mut self,
        sites: &[crate::model::lloyd::Site],
        whole: bool,
        send: &mut SendAsk,
    ) -> Result<Vec<crate::model::lloyd::CellMoments>, Error> {
        let ask = self.host.voronoi_ask(sites, whole)?;
        let plan = ask.plan.clone();
        let bytes = ask.items.len() * std::mem::size_of::<crate::field::gpu::layout::MomentRec>();
        let r = self.ask(Query::VoronoiMoments(Box::new(ask)), bytes, send)?;
        let recs: Vec<_> = bytemuck::pod_collect_to_vec(&r.data);
        Ok(self.host.voronoi_of(&plan, &recs, sites))
    }

    fn read_field(&mut self, send: &mut SendAsk) -> Result<Vec<f32>, Error> {
        let bytes = self.host.grid.len() * 4;
        let r = self.ask(Query::ReadField, bytes, send)?;
        Ok(bytemuck::pod_collect_to_vec(&r.data))
    }

    /// `CoverageField::set_clutter` of a served field (as `GpuField::
    /// set_clutter_now`): the field read back with its solid voxels set to
    /// 0 moves into a group of `clutter`, and `E` is summed again. The
    /// clutter it has changes nothing.
    fn set_clutter(
        &mut self,
        clutter: Option<Arc<Clutter>>,
        send: &mut SendAsk,
    ) -> Result<(), Error> {
        let now = self.host.occ.as_ref().map(|o| o.clutter());
        if same_clutter(now, clutter.as_ref()) {
            return Ok(());
        }
        if let Some(c) = &clutter {
            if c.solid().n() != self.host.grid.n {
                return Err(Error::Other(format!(
                    "obstacle masks of {:?} voxels for a grid of {:?}",
                    c.solid().n(),
                    self.host.grid.n
                )));
            }
        }
        let mut field = self.read_field(send)?;
        if let Some(c) = &clutter {
            for idx in c.solid().ones() {
                field[idx] = 0.0;
            }
        }
        let g = self.host.grid.clone();
        self.host
            .set_occluder(clutter.map(|c| Arc::new(Occluder::new(&g, c))));
        let shape = Box::new(Shape::of(&self.host));
        self.ask(Query::SetClutter { shape, field }, 0, send)?;
        Ok(())
    }
}

/// Tells the server a member has left when dropped, so that no round
/// waits for it.
pub(super) struct Leave {
    member: usize,
    pub tx: Sender<Message>,
}

impl Drop for Leave {
    fn drop(&mut self) {
        let _ = self.tx.send(Message {
            request: Request::Leave(self.member),
            reply: None,
        });
    }
}

/// The field a simulation of a batch sees: a [`CoverageField`] that keeps
/// its field's host half and asks the batch's server for every GPU query,
/// waiting for each reply. `Send`, so each simulation can run on its own
/// thread; [`super::drive`] runs many on a few threads instead.
pub struct BatchedField {
    pub(super) core: Member,
    /// The cohort whose server it asks (`super::serve_cohorts`).
    pub(super) cohort: usize,
    reply_tx: Sender<Replies>,
    reply_rx: Receiver<Replies>,
    pub(super) leave: Leave,
}

impl BatchedField {
    pub(super) fn new(core: Member, cohort: usize, tx: Sender<Message>) -> BatchedField {
        let (reply_tx, reply_rx) = channel();
        BatchedField {
            leave: Leave {
                member: core.member,
                tx,
            },
            core,
            cohort,
            reply_tx,
            reply_rx,
        }
    }

    /// Its number in the batch (what [`super::LiveBatch::idle`] and
    /// [`super::LiveBatch::wake`] name).
    pub fn member(&self) -> usize {
        self.core.member
    }

    /// The member's half and how it asks: send, then wait for the reply.
    fn parts(
        &mut self,
    ) -> (
        &mut Member,
        impl FnMut(Box<Ask>) -> Result<Reply, Error> + '_,
    ) {
        let (member, tx) = (self.core.member, &self.leave.tx);
        let (reply_tx, reply_rx) = (&self.reply_tx, &self.reply_rx);
        let send = move |ask: Box<Ask>| {
            tx.send(Message {
                request: Request::Asks(vec![(member, ask)]),
                reply: Some(reply_tx.clone()),
            })
            .map_err(|_| stopped())?;
            reply_rx
                .recv()
                .map_err(|_| stopped())?
                .pop()
                .unwrap_or_else(|| Err(stopped()))
        };
        (&mut self.core, send)
    }

    /// This member as a coroutine of a driver, suspending with each ask.
    pub(super) fn driven(self, yielder: &Link) -> Driven<'_> {
        Driven {
            core: self.core,
            yielder,
            _leave: self.leave,
        }
    }
}

/// What a driven member's coroutine is resumed with and suspends with.
pub(super) type Link = Yielder<Result<Reply, Error>, Box<Ask>>;

/// A batch member run as a coroutine of a driver: each ask suspends the
/// coroutine, and the driver resumes it with the reply.
pub(super) struct Driven<'y> {
    core: Member,
    yielder: &'y Link,
    _leave: Leave,
}

// SAFETY: a `Driven` holds its coroutine's `Yielder` (not `Sync`, so a
// reference to it is not `Send`), and `CoverageField: Send` asks `Send` of
// it. A `Driven` is private to `field::gpu::batch`; `drive.rs` makes it
// inside the coroutine's body from the yielder that body receives, hands it
// to `Simulation::with_field` on that same stack, and drops it before the body
// returns. Nothing in this module moves it to another thread, and the
// coroutine itself is resumed only by the driver thread that made it.
unsafe impl Send for Driven<'_> {}

impl Driven<'_> {
    /// The member's half and how it asks: suspend, resumed with the reply.
    fn parts(
        &mut self,
    ) -> (
        &mut Member,
        impl FnMut(Box<Ask>) -> Result<Reply, Error> + '_,
    ) {
        let y = self.yielder;
        (&mut self.core, move |ask| y.suspend(ask))
    }
}

/// [`CoverageField`] for a type whose `parts()` gives its [`Member`] and
/// how it sends an ask.
macro_rules! batched_coverage_field {
    ($ty:ty) => {
        impl CoverageField for $ty {
            fn info(&self) -> BackendInfo {
                self.core.info.clone()
            }

            fn grid(&self) -> &Grid {
                &self.core.host.grid
            }

            fn quadrature(&self) -> Quadrature {
                self.core.host.quadrature
            }

            fn set_quadrature(&mut self, q: Quadrature) {
                self.core.host.quadrature = q;
            }

            fn set_clutter(&mut self, clutter: Option<Arc<Clutter>>) -> Result<(), Error> {
                let (m, mut send) = self.parts();
                m.set_clutter(clutter, &mut send)
            }

            fn local_terms(&mut self, views: &[AgentView]) -> Result<StepTerms, Error> {
                let (m, mut send) = self.parts();
                m.local_terms(views, &mut send)
            }

            fn deposit(&mut self, sensors: &[Sensor], dt: f64) -> Result<(), Error> {
                let (m, mut send) = self.parts();
                m.deposit(sensors, dt, &mut send)
            }

            fn recompute_error(&mut self) -> Result<f64, Error> {
                let (m, mut send) = self.parts();
                m.recompute_error(&mut send)
            }

            fn subdomain_sums(&mut self, balls: &[Ball]) -> Result<Vec<SubdomainSum>, Error> {
                let (m, mut send) = self.parts();
                m.subdomain_sums(balls, &mut send)
            }

            fn orientation_scores(
                &mut self,
                sensor: &Sensor,
                balls: &[Ball],
                candidates: &[(f64, f64)],
            ) -> Result<Vec<f64>, Error> {
                let (m, mut send) = self.parts();
                m.orientation_scores(sensor, balls, candidates, &mut send)
            }

            fn voronoi_moments(
                &mut self,
                sites: &[crate::model::lloyd::Site],
                whole: bool,
            ) -> Result<Vec<crate::model::lloyd::CellMoments>, Error> {
                let (m, mut send) = self.parts();
                m.voronoi_moments(sites, whole, &mut send)
            }

            fn read_field(&mut self) -> Result<Vec<f32>, Error> {
                let (m, mut send) = self.parts();
                m.read_field(&mut send)
            }
        }
    };
}

batched_coverage_field!(BatchedField);
batched_coverage_field!(Driven<'_>);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::gpu::dispatch::WorkgroupSpread;
    use crate::field::Backend;

    /// A member of an 8 × 8 × 8 grid of 4-voxel subdomains (8 of them).
    fn member() -> Member {
        let grid = Grid {
            min: [0.0; 3],
            h: 1.0,
            n: [8, 8, 8],
        };
        let host = FieldHost::new(grid, 1.0, 4, WorkgroupSpread::CPU_ADAPTER, 65_535);
        let info = BackendInfo {
            backend: Backend::Gpu,
            adapter: "none".into(),
        };
        Member::new(3, host, info)
    }

    /// A reply of `stats` subdomain sums and `bytes` bytes, whatever the ask.
    fn reply(stats: usize, bytes: usize) -> impl FnMut(Box<Ask>) -> Result<Reply, Error> {
        move |_| {
            Ok(Reply {
                resum: vec![SubStat::default(); stats],
                data: vec![0; bytes],
            })
        }
    }

    #[test]
    fn a_reply_of_the_wrong_size_is_an_error_not_a_panic() {
        let mut m = member();
        // The field: 512 f32.
        assert_eq!(m.read_field(&mut reply(0, 2048)).unwrap().len(), 512);
        let e = m.read_field(&mut reply(0, 2044)).unwrap_err().to_string();
        assert!(e.contains("batch member 3") && e.contains("2044"), "{e}");
        // A full re-sum must bring every subdomain's sums.
        assert!(m.recompute_error(&mut reply(8, 0)).is_ok());
        assert!(m.recompute_error(&mut reply(7, 0)).is_err());
        // The sums of the subdomains of a ball (16 bytes each): a short
        // reply would leave stale sums in the answer.
        let ball = Ball {
            centre: [2.0, 2.0, 2.0],
            radius: 1.0,
        };
        let n = m.host.subdomains_of_balls(&[ball]).len();
        assert!(n > 0);
        let sums = m.subdomain_sums(&[ball], &mut reply(0, n * 16)).unwrap();
        assert_eq!(sums.len(), 8);
        assert!(m
            .subdomain_sums(&[ball], &mut reply(0, (n - 1) * 16))
            .is_err());
    }
}
