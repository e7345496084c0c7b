//! The CPU twin of kernel `deposit`: `Q ← Q + dt Σ S` (eq. 6) from the
//! footprints the last `local_terms` sensed (or sensed again when the poses
//! changed), with the per-subdomain error, coverage and count of uncovered
//! voxels updated as the voxels change; big teams deposit by z-layers of
//! subdomains in parallel, with the same bits as one thread.

use rayon::prelude::*;

use super::{prefetch, CpuField, Footprint};
use crate::error::Error;
use crate::field::footprint::{for_each_ball_row, front_of};
use crate::model::coverage::penalty;
use crate::model::sensing::{sensing_in, Sensor, SensorFrame};

/// How many voxels ahead the deposit prefetches the field.
const PREFETCH_VOXELS: usize = 32;

impl CpuField {
    /// Kernel `deposit` (eq. 6).
    pub(super) fn deposit_now(&mut self, sensors: &[Sensor], dt: f64) -> Result<(), Error> {
        let slabs = self.slabs;
        let fresh = self.cache.len() == sensors.len() * slabs
            && sensors.iter().enumerate().all(|(a, s)| {
                self.cache[a * slabs..(a + 1) * slabs]
                    .iter()
                    .all(|fp| fp.sensor == Some(*s))
            });
        if !fresh && self.occ.is_some() {
            self.resense_occluded(sensors);
        } else if !fresh {
            // Not the poses of the last local_terms: sense again, one slab each.
            self.slabs = 1;
            self.cache.resize_with(sensors.len(), Footprint::default);
            for (a, s) in sensors.iter().enumerate() {
                let fp = &mut self.cache[a];
                let (g, lookup) = (&self.grid, &self.lookup);
                let fr = SensorFrame::new(s);
                let Footprint {
                    idx_u, sub_u, s_u, ..
                } = fp;
                idx_u.clear();
                sub_u.clear();
                s_u.clear();
                for_each_ball_row(
                    g,
                    s.p,
                    s.range,
                    front_of(fr.axis, s.half_angle),
                    (0, usize::MAX),
                    |row| {
                        for i in row.i0..=row.i1 {
                            let x = [g.min[0] + (i as f64 + 0.5) * g.h, row.y, row.z];
                            idx_u.push((row.base + i) as u32);
                            sub_u.push(lookup.of(i, row.j, row.k));
                            s_u.push(sensing_in(&fr, x) as f32);
                        }
                    },
                );
                // Every voxel on the bookkept list: it checks Q < C* itself.
                (fp.n_u, fp.n_c) = (fp.idx_u.len(), 0);
                fp.sensor = Some(*s);
            }
        }
        let (c, dtf) = (self.target, dt as f32);
        if self.parallel && self.cache.len() > 1 && self.big_team {
            // Big teams: z-layers of subdomains in parallel. A layer owns
            // its voxels and its subdomains, and within it the footprints
            // go in order, so every voxel and every subdomain sees exactly
            // the sequence of changes of the sequential loop: same bits.
            let g = &self.grid;
            let side = self.subs.side;
            let layer_voxels = g.n[0] * g.n[1] * side;
            let layer_subs = self.subs.m[0] * self.subs.m[1];
            let cache = &self.cache;
            self.q
                .par_chunks_mut(layer_voxels)
                .zip(self.sub_error.par_chunks_mut(layer_subs))
                .zip(self.sub_covered.par_chunks_mut(layer_subs))
                .zip(self.sub_under.par_chunks_mut(layer_subs))
                .enumerate()
                .for_each(|(l, (((q, se), sc), su))| {
                    let end = ((l + 1) * layer_voxels).min(u32::MAX as usize);
                    let (lo, hi) = ((l * layer_voxels) as u32, end as u32);
                    for fp in cache {
                        // Entries are in row order, so sorted by z.
                        let range = |v: &[u32]| {
                            v.partition_point(|&i| i < lo)..v.partition_point(|&i| i < hi)
                        };
                        let ru = range(&fp.idx_u[..fp.n_u]);
                        let rc = range(&fp.idx_c[..fp.n_c]);
                        let sums = (&mut *se, &mut *sc, &mut *su);
                        let offs = (lo, (l * layer_subs) as u32);
                        deposit_entries(fp, ru, rc, q, sums, offs, c, dtf);
                    }
                });
        } else {
            for fp in &self.cache {
                let sums = (
                    &mut self.sub_error[..],
                    &mut self.sub_covered[..],
                    &mut self.sub_under[..],
                );
                deposit_entries(fp, 0..fp.n_u, 0..fp.n_c, &mut self.q, sums, (0, 0), c, dtf);
            }
        }
        // The cached values stay valid only for unchanged poses: forget them.
        for fp in &mut self.cache {
            fp.sensor = None;
        }
        Ok(())
    }
}

/// The deposit `Q += dt·S` of the entries `ru` (uncovered at sensing) and
/// `rc` (covered) of `fp`, on a part of the field: `q` holds the voxels from
/// `offs.0` on, the per-subdomain `sums` (error, covered, under) the
/// subdomains from `offs.1` on. Uncovered voxels also update the sums, each
/// subdomain's changes summed in registers while consecutive voxels share it.
#[allow(clippy::too_many_arguments)]
fn deposit_entries(
    fp: &Footprint,
    ru: std::ops::Range<usize>,
    rc: std::ops::Range<usize>,
    q: &mut [f32],
    sums: (&mut [f64], &mut [f64], &mut [u32]),
    offs: (u32, u32),
    c: f64,
    dtf: f32,
) {
    let (sub_error, sub_covered, sub_under) = sums;
    let (q0, s0) = offs;
    let mut flush = |sub: u32, de: f64, dc: f64, du: u32| {
        if sub == u32::MAX {
            return;
        }
        let sub = (sub - s0) as usize;
        sub_error[sub] += de;
        sub_covered[sub] += dc;
        sub_under[sub] -= du;
        if du > 0 && sub_under[sub] == 0 {
            // Every voxel covered: the sums are exact.
            sub_error[sub] = 0.0;
        }
    };
    let (iu, subs, su) = (&fp.idx_u[ru.clone()], &fp.sub_u[ru.clone()], &fp.s_u[ru]);
    let (mut cur, mut de, mut dc, mut du) = (u32::MAX, 0.0, 0.0, 0u32);
    for (k, ((&idx, &sub), &sv)) in iu.iter().zip(subs).zip(su).enumerate() {
        if let Some(&ahead) = iu.get(k + PREFETCH_VOXELS) {
            prefetch(&q[(ahead - q0) as usize]);
        }
        // S ≥ 0; where S = 0 every change below is exactly 0. A voxel
        // another agent covered this step has Q ≥ C* now.
        let v = &mut q[(idx - q0) as usize];
        let old = *v;
        let new = old + dtf * sv;
        *v = new;
        if sub != cur {
            flush(cur, de, dc, du);
            (cur, de, dc, du) = (sub, 0.0, 0.0, 0);
        }
        let (o, n) = (old as f64, new as f64);
        let under = o < c;
        de += if under {
            penalty(c - n) - penalty(c - o)
        } else {
            0.0
        };
        dc += if under { c.min(n) - o } else { 0.0 };
        du += (under && n >= c) as u32;
    }
    flush(cur, de, dc, du);
    // Covered voxels (Q ≥ C* already): only Q moves.
    let (ic, sc) = (&fp.idx_c[rc.clone()], &fp.s_c[rc]);
    for (k, (&idx, &sv)) in ic.iter().zip(sc).enumerate() {
        if let Some(&ahead) = ic.get(k + PREFETCH_VOXELS) {
            prefetch(&q[(ahead - q0) as usize]);
        }
        q[(idx - q0) as usize] += dtf * sv;
    }
}
