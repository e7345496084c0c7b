//! The CPU backend among obstacles (docs/model.md §12, `field::occlusion`):
//! the clutter-aware twins of the footprint gathers, the deposit's
//! re-sensing, the orientation search and the sums, beside the open-box
//! paths, which run unchanged (same bits, same speed) when the field has no
//! clutter, and for an agent whose footprint is far from every solid and
//! inactive voxel (there `V = A = 1` and they are exact).
//!
//! Per step, each agent's visibility `V` is computed once over its
//! footprint padded by one voxel (a [`VisTable`], kept while its fixed-point
//! position does not change) and read by the local terms of every slab and,
//! through the sensed values the gather leaves, by the deposit. The
//! gathers here are portable scalar loops; `S` and the sums run in the
//! vectorized kernels of `batch_kernel` and `byparts_kernel`.

use rayon::prelude::*;

use super::byparts::face_terms_masked;
use super::{in_any, CpuField, Footprint, Scratch, SubLookup};
use crate::field::batch_kernel::{direction_scores, footprint_s, footprint_terms, Directions, Isa};
use crate::field::byparts_kernel::footprint_terms_by_parts;
use crate::field::footprint::{for_each_ball_row, for_each_in_ball_rows, front_of, Row};
use crate::field::occlusion::{Occluder, VisTable};
use crate::field::{AgentView, Ball, Grid};
use crate::model::clutter::Clutter;
use crate::model::coverage::{penalty, penalty_prime, LocalIntegrals};
use crate::model::quadrature::Quadrature;
use crate::model::sensing::{sensing_in, Sensor, SensorFrame};

/// The subdomain of a deposit entry that is not active: the deposit moves
/// its `Q` but no sum (`deposit_entries` skips this subdomain).
pub(super) const NO_SUB: u32 = u32::MAX;

/// What a field keeps of its clutter between calls.
#[derive(Debug)]
pub(super) struct OccState {
    pub(super) occ: Occluder,
    /// Per agent of the last `local_terms`: `V` of its pose.
    tables: Vec<VisTable>,
    /// `V` of the last orientation search's position.
    orient: VisTable,
}

impl OccState {
    pub(super) fn new(clutter: std::sync::Arc<Clutter>) -> OccState {
        OccState {
            occ: Occluder::new(clutter),
            tables: Vec::new(),
            orient: VisTable::default(),
        }
    }
}

/// How far (voxels) from the apex a footprint's by-parts stencil reads `V`:
/// the range, the stencil's voxel and rounding.
fn reach(grid: &Grid, s: &Sensor) -> f64 {
    s.range / grid.h + 2.0
}

/// Fill `tab` with `V` of the pose `s` over its footprint (the ball cut to
/// the camera's half-space) padded by one voxel along each axis: every
/// voxel the by-parts stencil of `local_terms_one_occluded` reads.
fn fill_footprint(occ: &Occluder, grid: &Grid, s: &Sensor, pad: bool, tab: &mut VisTable) {
    tab.prepare(occ, grid, s.p, reach(grid, s));
    if tab.all_visible() {
        return;
    }
    let front = front_of(
        crate::model::sensing::camera_axis(s.theta, s.psi),
        s.half_angle,
    );
    for_each_ball_row(grid, s.p, s.range, front, (0, usize::MAX), |r| {
        if !pad {
            tab.fill_line(occ, r.i0, r.i1, r.j, r.k);
            return;
        }
        tab.fill_line(occ, r.i0.saturating_sub(1), r.i1 + 1, r.j, r.k);
        for (dj, dk) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)] {
            let (j, k) = (r.j as i64 + dj, r.k as i64 + dk);
            if j >= 0 && k >= 0 {
                tab.fill_line(occ, r.i0, r.i1, j as usize, k as usize);
            }
        }
    });
}

impl CpuField {
    /// The clutter-aware `local_terms_where` (the field has a clutter).
    pub(super) fn local_terms_occluded(
        &mut self,
        views: &[AgentView],
        need: &[bool],
    ) -> Vec<LocalIntegrals> {
        let tasks = self.slab_tasks(views);
        let big = self.big_team(views);
        let parallel = self.parallel && big;
        let (grid, q, target, isa) = (&self.grid, &self.q[..], self.target, self.isa);
        let (lookup, quadrature) = (&self.lookup, self.quadrature);
        let st = self.occ.as_mut().expect("a clutter");
        // Phase 1: per agent, whether the open path is exact for it, else V
        // over its padded footprint.
        st.tables.resize_with(views.len(), VisTable::default);
        let occ = &st.occ;
        let open: Vec<bool> = views
            .iter()
            .map(|v| occ.open_around(grid, v.sensor.p, reach(grid, &v.sensor)))
            .collect();
        let fill = |(tab, (v, &op)): (&mut VisTable, (&AgentView, &bool))| {
            if !op {
                fill_footprint(occ, grid, &v.sensor, true, tab);
            }
        };
        if parallel {
            st.tables
                .par_iter_mut()
                .zip(views.par_iter().zip(open.par_iter()))
                .for_each(fill);
        } else {
            st.tables
                .iter_mut()
                .zip(views.iter().zip(open.iter()))
                .for_each(fill);
        }
        let tables = &st.tables;
        let run = |(fp, &(a, ks)): (&mut Footprint, &(usize, (usize, usize)))| {
            super::SCRATCH.with(|sc| {
                let sc = &mut sc.borrow_mut();
                let view = &views[a];
                if open[a] {
                    super::open_terms(
                        grid, q, target, view, lookup, ks, isa, sc, fp, quadrature, need[a],
                    )
                } else {
                    let args = (grid, q, target, view, lookup, ks);
                    let how = (quadrature, need[a], isa);
                    local_terms_one_occluded(args, how, occ, &tables[a], sc, fp)
                }
            })
        };
        let parts: Vec<LocalIntegrals> = if parallel && tasks.len() > 1 {
            self.cache
                .par_iter_mut()
                .zip(tasks.par_iter())
                .map(run)
                .collect()
        } else {
            self.cache.iter_mut().zip(tasks.iter()).map(run).collect()
        };
        self.big_team = big;
        parts
    }

    /// The deposit's footprints sensed again for `sensors` (poses other
    /// than those of the last `local_terms`), with `S V`: one slab each.
    pub(super) fn resense_occluded(&mut self, sensors: &[Sensor]) {
        self.slabs = 1;
        self.cache.resize_with(sensors.len(), Footprint::default);
        let st = self.occ.as_mut().expect("a clutter");
        st.tables.resize_with(sensors.len(), VisTable::default);
        let (g, lookup, occ) = (&self.grid, &self.lookup, &st.occ);
        for (a, s) in sensors.iter().enumerate() {
            let tab = &mut st.tables[a];
            fill_footprint(occ, g, s, false, tab);
            let fp = &mut self.cache[a];
            let fr = SensorFrame::new(s);
            let Footprint {
                idx_u, sub_u, s_u, ..
            } = fp;
            idx_u.clear();
            sub_u.clear();
            s_u.clear();
            let front = front_of(fr.axis, s.half_angle);
            for_each_ball_row(g, s.p, s.range, front, (0, usize::MAX), |row| {
                for i in row.i0..=row.i1 {
                    if !tab.get(occ, [i, row.j, row.k]) {
                        continue;
                    }
                    let idx = row.base + i;
                    let x = [g.min[0] + (i as f64 + 0.5) * g.h, row.y, row.z];
                    idx_u.push(idx as u32);
                    sub_u.push(if occ.active(idx) {
                        lookup.of(i, row.j, row.k)
                    } else {
                        NO_SUB
                    });
                    s_u.push(sensing_in(&fr, x) as f32);
                }
            });
            (fp.n_u, fp.n_c) = (fp.idx_u.len(), 0);
            fp.sensor = Some(*s);
        }
    }

    /// Kernel `orientation_scores` among obstacles: eq. 32 over the voxels
    /// of the ball that are seen from `sensor.p`, active, and have `h' > 0`.
    pub(super) fn orientation_scores_occluded(
        &mut self,
        sensor: &Sensor,
        balls: &[Ball],
        candidates: &[(f64, f64)],
    ) -> Vec<f64> {
        let (grid, q, target) = (&self.grid, &self.q, self.target);
        let st = self.occ.as_mut().expect("a clutter");
        let (occ, tab) = (&st.occ, &mut st.orient);
        tab.prepare(occ, grid, sensor.p, reach(grid, sensor));
        let range2 = sensor.range * sensor.range;
        let mut dirs = Directions::default();
        let mut line = (usize::MAX, usize::MAX);
        for_each_in_ball_rows(
            grid,
            sensor.p,
            sensor.range,
            None,
            (0, usize::MAX),
            |idx, i, j, k, x| {
                let w = target - q[idx] as f64;
                if w <= 0.0 || !occ.active(idx) || in_any(balls, x) {
                    return;
                }
                if line != (j, k) {
                    line = (j, k);
                    tab.fill_line(occ, 0, grid.n[0] - 1, j, k);
                }
                if tab.get(occ, [i, j, k]) {
                    let r = [x[0] - sensor.p[0], x[1] - sensor.p[1], x[2] - sensor.p[2]];
                    dirs.push(r, range2, penalty_prime(w));
                }
            },
        );
        dirs.pad();
        let (isa, parallel) = (self.isa, self.parallel);
        let score = |&(theta, psi): &(f64, f64)| -> f64 {
            let cand = SensorFrame::new(&Sensor {
                theta,
                psi,
                ..*sensor
            });
            direction_scores(isa, &cand, &dirs) * grid.cell_volume()
        };
        if parallel && dirs.ux.len() * candidates.len() > 20_000 {
            candidates.par_iter().map(score).collect()
        } else {
            candidates.iter().map(score).collect()
        }
    }

    /// The per-subdomain sums recomputed from the whole field, over the
    /// active voxels (a non-active voxel adds `C*` to the coverage).
    pub(super) fn resync_occluded(&mut self) {
        let (g, c) = (&self.grid, self.target);
        let m = self.subs.len();
        let (mut e, mut cov, mut und) = (vec![0.0; m], vec![0.0; m], vec![0u32; m]);
        let occ = &self.occ.as_ref().expect("a clutter").occ;
        let nx = g.n[0];
        for (r, row) in self.q.chunks_exact(nx).enumerate() {
            let (j, k) = (r % g.n[1], r / g.n[1]);
            let sub_row = self.lookup.row(j, k) as usize;
            for (i, (&v, &xs)) in row.iter().zip(&self.lookup.x).enumerate() {
                let s = sub_row + xs as usize;
                if !occ.active(r * nx + i) {
                    cov[s] += c;
                    continue;
                }
                let q = v as f64;
                e[s] += penalty(c - q);
                cov[s] += c.min(q);
                if q < c {
                    und[s] += 1;
                }
            }
        }
        self.sub_error = e;
        self.sub_covered = cov;
        self.sub_under = und;
    }

    /// Kernel `error_full` over the active voxels.
    pub(super) fn error_full_occluded(&self) -> f64 {
        let occ = &self.occ.as_ref().expect("a clutter").occ;
        let c = self.target;
        let s: f64 = self
            .q
            .par_chunks(1 << 16)
            .enumerate()
            .map(|(b, ch)| {
                ch.iter()
                    .enumerate()
                    .filter(|&(i, _)| occ.active((b << 16) + i))
                    .map(|(_, &v)| penalty(c - v as f64))
                    .sum::<f64>()
            })
            .collect::<Vec<f64>>()
            .iter()
            .sum();
        s * self.grid.cell_volume()
    }
}

/// What an occluded gather reads: grid, field, target, agent, subdomain
/// lookup, slab.
type Args<'a> = (
    &'a Grid,
    &'a [f32],
    f64,
    &'a AgentView,
    &'a SubLookup,
    (usize, usize),
);

/// Kernel `local_terms` among obstacles for the slab `ks` of one agent's
/// footprint (docs/model.md §12): the twin of
/// `field::reference::local_terms_reference_in`, and the deposit lists
/// with `S V`. A voxel weighs with `u = V A h'` (its weight `w` is −1 where
/// it does not count); by parts, `∇u` comes from the product `V·h'` on the
/// lines around the slab, and every footprint voxel with `∇u ≠ 0` weighs,
/// seen or not. The deposit lists: the voxels that weigh or are seen,
/// active and uncovered (their sums change) in the first, the others that
/// are seen in the second; a non-active voxel's subdomain is [`NO_SUB`].
fn local_terms_one_occluded(
    args: Args,
    how: (Quadrature, bool, Isa),
    occ: &Occluder,
    vis: &VisTable,
    scratch: &mut Scratch,
    fp: &mut Footprint,
) -> LocalIntegrals {
    let (grid, q, target, view, lookup, ks) = args;
    let (quadrature, need, isa) = how;
    let s = &view.sensor;
    let fr = SensorFrame::new(s);
    fp.sensor = Some(*s);
    let grads_on = quadrature == Quadrature::ByParts && need;
    let Scratch {
        rows,
        pts,
        cov,
        near,
        grads,
        hp,
        aug: seen,
        ..
    } = scratch;
    rows.clear();
    for_each_ball_row(
        grid,
        s.p,
        s.range,
        front_of(fr.axis, s.half_angle),
        ks,
        |r| rows.push(r),
    );
    if grads_on {
        hp.build(grid, q, target, &view.balls, rows);
        hp.mask(grid, |i, j, k| {
            occ.active(grid.index(i, j, k)) && vis.get(occ, [i, j, k])
        });
    }
    let Footprint {
        idx_u,
        sub_u,
        idx_c,
        ..
    } = fp;
    for v in [&mut *idx_u, &mut *sub_u, &mut *idx_c] {
        v.clear();
    }
    pts.clear();
    grads.clear();
    cov.clear();
    seen.clear();
    let h = grid.h;
    let inv = 0.5 / h; // central_gradient's factor
    for row in rows.iter() {
        near_balls(&view.balls, row, near);
        let (dy, dz) = (row.y - s.p[1], row.z - s.p[2]);
        for i in row.i0..=row.i1 {
            let idx = row.base + i;
            let xc = grid.min[0] + (i as f64 + 0.5) * h;
            let r = [xc - s.p[0], dy, dz];
            let w = target - q[idx] as f64;
            let v = vis.get(occ, [i, row.j, row.k]);
            let a = occ.active(idx);
            let counts = v && a && !in_any(near, [xc, row.y, row.z]);
            let g = if grads_on {
                let (c, vals) = (hp.index(i, row.j, row.k), hp.values());
                let (sy, sz) = (hp.sy(), hp.sz());
                [
                    (vals[c + 1] - vals[c - 1]) * inv,
                    (vals[c + sy] - vals[c - sy]) * inv,
                    (vals[c + sz] - vals[c - sz]) * inv,
                ]
            } else {
                [0.0; 3]
            };
            let weighs = g != [0.0; 3] || (v && a && w > 0.0);
            if weighs {
                pts.push(r[0], r[1], r[2], if counts { w } else { -1.0 });
                grads.push_point([g[0], g[1], g[2], 0.0]);
                idx_u.push(idx as u32);
                sub_u.push(if a {
                    lookup.of(i, row.j, row.k)
                } else {
                    NO_SUB
                });
                seen.push(v);
            } else if v {
                cov.push(r, fr.range2);
                idx_c.push(idx as u32);
            }
        }
    }
    fp.n_u = idx_u.len();
    fp.n_c = idx_c.len();
    let far = 2.0 * s.range + h;
    pts.pad(far);
    grads.pad_with([0.0; 4]);
    cov.pad(far, fr.range2);
    let Footprint { s_u, s_c, .. } = fp;
    s_u.resize(pts.len(), 0.0);
    s_c.resize(cov.len(), 0.0);
    let mut terms = if grads_on {
        footprint_terms_by_parts(isa, &fr, pts, grads, s_u)
    } else {
        let t = footprint_terms(isa, &fr, pts, s_u);
        if quadrature == Quadrature::ByParts {
            // ê and a0 only (the agent needs no gradient terms).
            LocalIntegrals {
                grad_p: [0.0; 3],
                d_theta: 0.0,
                d_psi: 0.0,
                ..t
            }
        } else {
            t
        }
    };
    footprint_s(isa, &fr, cov, s_c);
    // The deposit adds S V: nothing where the voxel is not seen.
    for (sv, &v) in s_u.iter_mut().zip(seen.iter()) {
        if !v {
            *sv = 0.0;
        }
    }
    if grads_on {
        terms.add(&face_terms_masked(
            grid,
            q,
            target,
            view,
            &fr,
            ks,
            |idx, v| occ.active(idx) && vis.get(occ, v),
        ));
    }
    terms.scaled(grid.cell_volume())
}

/// The balls of `balls` that can hold a voxel of `row` (exact: a ball holds
/// a voxel only if it holds the row's foot `(c_x, y, z)`).
fn near_balls(balls: &[Ball], row: &Row, near: &mut Vec<Ball>) {
    near.clear();
    near.extend(balls.iter().filter(|b| {
        let (by, bz) = (row.y - b.centre[1], row.z - b.centre[2]);
        by * by + bz * bz <= b.radius * b.radius
    }));
}
