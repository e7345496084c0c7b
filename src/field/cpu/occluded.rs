//! The CPU backend among obstacles (docs/model.md §12, `field::occlusion`):
//! the clutter-aware twins of the footprint gathers, the deposit's
//! re-sensing, the orientation search and the sums, beside the open-box
//! paths, which run unchanged (same bits, same speed) when the field has no
//! clutter, and for an agent whose footprint is far from every solid and
//! inactive voxel (there `V = A = 1` and they are exact).
//!
//! Per step, each agent's visibility `V` is computed once over its
//! footprint padded by one voxel (a [`VisTable`], kept while its fixed-point
//! position does not change), and read by the local terms of every slab and,
//! through the sensed values the gather leaves, by the deposit. The local
//! terms then run on the open box's own kernels (gathers, SIMD one-pass
//! rows, by-parts kernel, face terms) over a [`Local`] copy of the voxels
//! around the pose in which every voxel that does not count (`V A = 0`) is
//! covered: `h'(C* − Q_local) = V A h'(C* − Q)` there, which is the weight
//! `u` of docs/model.md §12, and the ghost layer outside `D` is where it was.
//! Their deposit lists are mapped back to the field, with `S V` (zero where
//! the voxel is not seen) and no sums for an inactive voxel.

use rayon::prelude::*;

use super::{in_any, CpuField, Footprint, SubLookup};
use crate::field::batch_kernel::{direction_scores, Directions};
use crate::field::footprint::{for_each_ball_row, for_each_in_ball_rows, front_of, Row};
use crate::field::occlusion::{Occluder, VisTable};
use crate::field::{AgentView, Ball, Grid};
use crate::model::clutter::Clutter;
use crate::model::coverage::{penalty, penalty_prime, LocalIntegrals};
use crate::model::sensing::{sensing_in, Sensor, SensorFrame};

/// The subdomain of a deposit entry that is not active: the deposit moves
/// its `Q` but no sum (`deposit_entries` skips this subdomain).
pub(super) const NO_SUB: u32 = u32::MAX;

/// What a field keeps of its clutter between calls.
#[derive(Debug)]
pub(super) struct OccState {
    pub(super) occ: Occluder,
    /// Per agent of the last `local_terms`: its window.
    locals: Vec<Local>,
    /// `V` of the last orientation search's position.
    orient: VisTable,
}

impl OccState {
    pub(super) fn new(grid: &Grid, clutter: std::sync::Arc<Clutter>) -> OccState {
        OccState {
            occ: Occluder::new(grid, clutter),
            locals: Vec::new(),
            orient: VisTable::default(),
        }
    }
}

/// How far (voxels) from the apex a footprint's by-parts stencil reads `V`:
/// the range, the stencil's voxel and rounding.
fn reach(grid: &Grid, s: &Sensor) -> f64 {
    s.range / grid.h + 2.0
}

/// One agent's footprint among obstacles as the open kernels see it: the
/// voxels within `R + h` of the pose along each axis (the box of its ball,
/// padded by one voxel, clipped to `D`) as a grid of their own, the field
/// there with each voxel that does not count covered, the subdomain lookup
/// of the window, and `V` of the pose over the box.
#[derive(Debug)]
pub(super) struct Local {
    grid: Grid,
    lo: [usize; 3],
    q: Vec<f32>,
    lookup: SubLookup,
    vis: VisTable,
    /// Per line `(j, k)` of the window: the voxels the stencil reads.
    need: Vec<(usize, usize)>,
    /// The lines that have some, with their extent.
    lines: Vec<(usize, usize, usize)>,
}

impl Default for Local {
    fn default() -> Local {
        Local {
            grid: Grid {
                min: [0.0; 3],
                h: 1.0,
                n: [0; 3],
            },
            lo: [0; 3],
            q: Vec::new(),
            lookup: SubLookup {
                x: Vec::new(),
                y: Vec::new(),
                z: Vec::new(),
                mx: 0,
                my: 0,
            },
            vis: VisTable::default(),
            need: Vec::new(),
            lines: Vec::new(),
        }
    }
}

/// How many lines ahead a window's build prefetches the field.
const PREFETCH_LINES: usize = 8;

/// The value of `Q_local` at a voxel that does not count: covered (`w < 0`).
fn covered(target: f64) -> f32 {
    (2.0 * target + 1.0) as f32
}

impl Local {
    /// Build the window of the pose `s` on the field `q`: `V` over the
    /// footprint padded by one voxel along each axis (every voxel the
    /// by-parts stencil reads), then `Q_local = Q` where `V A = 1`, covered
    /// elsewhere. Each line of the padded footprint is visited once.
    #[allow(clippy::too_many_arguments)]
    fn build(
        &mut self,
        occ: &Occluder,
        grid: &Grid,
        q: &[f32],
        target: f64,
        lookup: &SubLookup,
        s: &Sensor,
    ) {
        let h = grid.h;
        let (lo, n) = VisTable::box_around(grid, s.p, s.range + h);
        self.vis.prepare(occ, grid, s.p, (lo, n), reach(grid, s));
        self.lo = lo;
        self.grid = Grid {
            min: [0, 1, 2].map(|a| grid.min[a] + lo[a] as f64 * h),
            h,
            n,
        };
        self.lookup = SubLookup {
            x: lookup.x[lo[0]..lo[0] + n[0]].to_vec(),
            y: lookup.y[lo[1]..lo[1] + n[1]].to_vec(),
            z: lookup.z[lo[2]..lo[2] + n[2]].to_vec(),
            mx: lookup.mx,
            my: lookup.my,
        };
        let cov = covered(target);
        self.q.clear();
        self.q.resize(n[0] * n[1] * n[2], cov);
        // The padded footprint's extent on each line (j, k) of the window.
        let need = &mut self.need;
        need.clear();
        need.resize(n[1] * n[2], (usize::MAX, 0));
        let front = front_of(
            crate::model::sensing::camera_axis(s.theta, s.psi),
            s.half_angle,
        );
        let last = lo[0] + n[0] - 1;
        for_each_ball_row(grid, s.p, s.range, front, (0, usize::MAX), |r| {
            let (jl, kl) = (r.j - lo[1], r.k - lo[2]);
            let c = kl * n[1] + jl;
            let e = &mut need[c];
            *e = (
                e.0.min(r.i0.saturating_sub(1).max(lo[0])),
                e.1.max((r.i1 + 1).min(last)),
            );
            for (dj, dk) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)] {
                let (jj, kk) = (jl as i64 + dj, kl as i64 + dk);
                if jj >= 0 && kk >= 0 && (jj as usize) < n[1] && (kk as usize) < n[2] {
                    let e = &mut need[kk as usize * n[1] + jj as usize];
                    *e = (e.0.min(r.i0), e.1.max(r.i1));
                }
            }
        });
        let lines = &mut self.lines;
        lines.clear();
        lines.extend(
            need.iter()
                .enumerate()
                .filter(|(_, &(a, b))| a <= b)
                .map(|(c, &(a, b))| (c, a, b)),
        );
        let (vis, ql) = (&mut self.vis, &mut self.q);
        let at = |c: usize| grid.index(0, lo[1] + c % n[1], lo[2] + c / n[1]);
        for (t, &(c, a, b)) in lines.iter().enumerate() {
            if let Some(&(ca, aa, bb)) = lines.get(t + PREFETCH_LINES) {
                // Lines jump through the field: ask for a later one now,
                // both ends (a line spans two cache lines or three).
                let g = at(ca);
                for i in [aa, (aa + bb) / 2, bb] {
                    super::prefetch(&q[g + i]);
                }
                occ.prefetch(g + aa);
                occ.prefetch(g + bb);
            }
            let (j, k) = (lo[1] + c % n[1], lo[2] + c / n[1]);
            let dst = c * n[0] - lo[0];
            let src = at(c);
            vis.fill_line_with(occ, (a, b, j, k), |i, seen| {
                ql[dst + i] = if seen && occ.active(src + i) {
                    q[src + i]
                } else {
                    cov
                };
            });
        }
    }

    /// The slab `ks` (of the field's grid) in the window's coordinates.
    fn slab(&self, ks: (usize, usize)) -> (usize, usize) {
        if ks.0 >= ks.1 {
            return (0, 0);
        }
        let top = self.lo[2] + self.grid.n[2];
        let (a, b) = (ks.0.clamp(self.lo[2], top), ks.1.clamp(self.lo[2], top));
        (a - self.lo[2], b - self.lo[2])
    }

    /// Map the deposit lists the open kernels left in `fp` (indices of the
    /// window, rows in `rows`) back to the field: its voxel indices, `S V`
    /// (zero where not seen) and [`NO_SUB`] for an inactive voxel.
    fn map_back(&self, occ: &Occluder, grid: &Grid, rows: &[Row], fp: &mut Footprint) {
        let lo = self.lo;
        let Footprint {
            idx_u,
            sub_u,
            s_u,
            n_u,
            idx_c,
            s_c,
            n_c,
            ..
        } = fp;
        let each = |idx: &mut [u32], s: &mut [f32], mut sub: Option<&mut [u32]>| {
            let mut r = 0;
            for t in 0..idx.len() {
                let l = idx[t] as usize;
                while l > rows[r].base + rows[r].i1 {
                    r += 1;
                }
                let row = &rows[r];
                let v = [l - row.base + lo[0], row.j + lo[1], row.k + lo[2]];
                let g = grid.index(v[0], v[1], v[2]);
                idx[t] = g as u32;
                // The window and the table share one box: `l` is its slot.
                if !self.vis.get_slot(occ, l, v) {
                    s[t] = 0.0;
                }
                if let Some(sub) = sub.as_deref_mut() {
                    if !occ.active(g) {
                        sub[t] = NO_SUB;
                    }
                }
            }
        };
        each(
            &mut idx_u[..*n_u],
            &mut s_u[..*n_u],
            Some(&mut sub_u[..*n_u]),
        );
        each(&mut idx_c[..*n_c], &mut s_c[..*n_c], None);
    }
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
        // Phase 1, per agent: whether the open kernels are exact for it on
        // the field itself, else its window.
        st.locals.resize_with(views.len(), Local::default);
        let occ = &st.occ;
        let open: Vec<bool> = views
            .iter()
            .map(|v| occ.open_around(grid, v.sensor.p, reach(grid, &v.sensor)))
            .collect();
        let build = |(loc, (v, &op)): (&mut Local, (&AgentView, &bool))| {
            if !op {
                loc.build(occ, grid, q, target, lookup, &v.sensor);
            }
        };
        if parallel {
            st.locals
                .par_iter_mut()
                .zip(views.par_iter().zip(open.par_iter()))
                .for_each(build);
        } else {
            st.locals
                .iter_mut()
                .zip(views.iter().zip(open.iter()))
                .for_each(build);
        }
        let locals = &st.locals;
        let run = |(fp, &(a, ks)): (&mut Footprint, &(usize, (usize, usize)))| {
            super::SCRATCH.with(|sc| {
                let sc = &mut sc.borrow_mut();
                let (view, need) = (&views[a], need[a]);
                if open[a] {
                    return super::open_terms(
                        grid, q, target, view, lookup, ks, isa, sc, fp, quadrature, need,
                    );
                }
                let loc = &locals[a];
                let lks = loc.slab(ks);
                let (lg, lq, ll) = (&loc.grid, &loc.q[..], &loc.lookup);
                let t =
                    super::open_terms(lg, lq, target, view, ll, lks, isa, sc, fp, quadrature, need);
                loc.map_back(occ, grid, &sc.rows, fp);
                t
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
        st.locals.resize_with(sensors.len(), Local::default);
        let (g, lookup, occ) = (&self.grid, &self.lookup, &st.occ);
        for (a, s) in sensors.iter().enumerate() {
            let tab = &mut st.locals[a].vis;
            let bx = VisTable::box_around(g, s.p, s.range + g.h);
            tab.prepare(occ, g, s.p, bx, reach(g, s));
            let front = front_of(
                crate::model::sensing::camera_axis(s.theta, s.psi),
                s.half_angle,
            );
            for_each_ball_row(g, s.p, s.range, front, (0, usize::MAX), |r| {
                tab.fill_line(occ, r.i0, r.i1, r.j, r.k);
            });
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
        let bx = VisTable::box_around(grid, sensor.p, sensor.range);
        tab.prepare(occ, grid, sensor.p, bx, reach(grid, sensor));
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
