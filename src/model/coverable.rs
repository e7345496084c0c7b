//! What can be covered (docs/model.md §11, Theorem 2): a viewpoint per
//! subdomain and the coverable set.
//!
//! - **Viewpoint** `v_j` of subdomain `D_j`: its centroid `W_j` when the
//!   voxel holding it is a roadmap node of a component some agent starts
//!   in; else, of the nearest such node centre to `W_j` and the nearest one
//!   beyond `W_j` along each of `±x, ±y, ±z` (within the smallest range),
//!   the one that sees the most region voxels of `D_j` (the nearest on a
//!   tie, and the nearest alone when it sees 90 % of them); none when no
//!   node lies within range.
//! - **Coverable**: a region voxel of `D_j` whose centre the camera at
//!   `v_j` sees: within the range less `ε2` (the arrival tolerance), inside
//!   the cone, less `ε3` (the attitude tolerance), of one of eq. 32's
//!   candidate orientations, and in line of sight (`model::visibility`).
//!   Ranges, half-angles and tolerances are the most restrictive of the
//!   agents'. A scan at `v_j` therefore always has a candidate that sees
//!   any coverable voxel of `D_j` left, so `D_j` fills.

use super::grid::{Grid, Subdomains};
use super::pathplan::Roadmap;
use super::sensing::camera_axis;
use super::visibility::{fixed_point, visible_fixed};
use super::voxel_mask::VoxelMask;

/// What a camera at a viewpoint must see of a voxel, for every agent.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewRule {
    /// Smallest range `R`, less the arrival tolerance `ε2`, m.
    pub range: f64,
    /// Smallest half-angle `α`, less the attitude tolerance `ε3`, rad.
    pub half_angle: f64,
    /// Pitch samples of eq. 32 (`planner.orientation_grid[0]`).
    pub n_theta: usize,
    /// Yaw samples of eq. 32.
    pub n_psi: usize,
    /// Pitch limit, rad.
    pub theta_max: f64,
}

impl ViewRule {
    /// Whether the centre `x` lies within range of `v` and inside the cone
    /// of the eq. 32 candidate orientation that points nearest to it (a
    /// point at the apex always does).
    pub fn in_view(&self, v: [f64; 3], x: [f64; 3]) -> bool {
        let r = [x[0] - v[0], x[1] - v[1], x[2] - v[2]];
        let d2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
        if d2 < 1e-18 {
            return true;
        }
        if d2 >= self.range * self.range || self.half_angle <= 0.0 {
            return false;
        }
        let d = d2.sqrt();
        let u = [r[0] / d, r[1] / d, r[2] / d];
        // Without trigonometry where the answer is certain: within the
        // pitch limit, the nearest candidate axis is at most half a grid
        // cell (its half-diagonal, `slack`) away.
        if u[2].abs() <= self.theta_max.sin() && self.slack() < self.half_angle - 1e-9 {
            return true;
        }
        self.best_mu(u) > self.half_angle.cos()
    }

    /// An upper bound on the angle from a direction within the pitch limit
    /// to the nearest candidate axis: the half-diagonal of a grid cell.
    fn slack(&self) -> f64 {
        use std::f64::consts::PI;
        let yaw = PI / self.n_psi as f64;
        let pitch = if self.n_theta > 1 {
            self.theta_max / (self.n_theta - 1) as f64
        } else {
            self.theta_max
        };
        (yaw * yaw + pitch * pitch).sqrt()
    }

    /// `max μ = r̂·x̂_B` over the candidate grid (`model::planner::orientation_candidates`):
    /// the nearest yaw (cos Θ ≥ 0 makes it best at every pitch), then the
    /// grid pitches next to the best continuous pitch and the two ends.
    fn best_mu(&self, u: [f64; 3]) -> f64 {
        use std::f64::consts::PI;
        let psi_d = u[1].atan2(u[0]);
        let step = 2.0 * PI / self.n_psi as f64;
        let k = ((psi_d + PI) / step).round() as i64;
        let psi = -PI + step * (k.rem_euclid(self.n_psi as i64)) as f64;
        let theta_at = |a: i64| {
            if self.n_theta == 1 {
                0.0
            } else {
                -self.theta_max + 2.0 * self.theta_max * a as f64 / (self.n_theta - 1) as f64
            }
        };
        let mu = |theta: f64| {
            let ax = camera_axis(theta, psi);
            ax[0] * u[0] + ax[1] * u[1] + ax[2] * u[2]
        };
        // μ(Θ) = A cos Θ − B sin Θ with A = cos e cos Δψ, B = sin e.
        let horiz = (u[0] * u[0] + u[1] * u[1]).sqrt();
        let a_coef = horiz * (psi_d - psi).cos();
        let b_coef = u[2];
        let star = (-b_coef)
            .atan2(a_coef)
            .clamp(-self.theta_max, self.theta_max);
        let last = self.n_theta as i64 - 1;
        let mut best = mu(theta_at(0)).max(mu(theta_at(last)));
        if last > 0 {
            let f = (star + self.theta_max) / (2.0 * self.theta_max) * last as f64;
            let lo = (f.floor() as i64).clamp(0, last);
            best = best
                .max(mu(theta_at(lo)))
                .max(mu(theta_at((lo + 1).min(last))));
        }
        best
    }
}

/// The viewpoint of every subdomain (see the module docs) and the roadmap
/// node holding it; `None` for a subdomain no agent can see from anywhere.
pub fn viewpoints(
    grid: &Grid,
    subs: &Subdomains,
    roadmap: &Roadmap,
    agent_components: &[u32],
    count_seen: impl Fn(usize, [f64; 3]) -> usize + Sync,
    region_in: impl Fn(usize) -> usize + Sync,
    range: f64,
) -> Vec<Option<([f64; 3], usize)>> {
    use rayon::prelude::*;
    let ok = |idx: usize| {
        let c = roadmap.component(idx);
        c != 0 && agent_components.contains(&c)
    };
    // Offsets within the range, nearest first (from a centroid at a voxel
    // centre or corner: its offset in the voxel is the same for every j).
    let w0 = subs.centroid(grid, 0);
    let v0 = roadmap.voxel_index(w0);
    let c0 = roadmap.centre(v0);
    let frac = [w0[0] - c0[0], w0[1] - c0[1], w0[2] - c0[2]];
    let reach = (range / grid.h).ceil() as i64 + 1;
    let mut offsets: Vec<(f64, [i64; 3])> = Vec::new();
    for dz in -reach..=reach {
        for dy in -reach..=reach {
            for dx in -reach..=reach {
                let d = [
                    dx as f64 * grid.h - frac[0],
                    dy as f64 * grid.h - frac[1],
                    dz as f64 * grid.h - frac[2],
                ];
                let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                if l < range {
                    offsets.push((l, [dx, dy, dz]));
                }
            }
        }
    }
    offsets.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    (0..subs.len())
        .into_par_iter()
        .map(|j| {
            let w = subs.centroid(grid, j);
            let own = roadmap.voxel_index(w);
            if ok(own) {
                return Some((w, own));
            }
            let c = [
                own % grid.n[0],
                (own / grid.n[0]) % grid.n[1],
                own / (grid.n[0] * grid.n[1]),
            ];
            // The nearest qualifying node, and the nearest along each half-axis.
            let mut picks: [Option<usize>; 7] = [None; 7];
            for (_, o) in &offsets {
                let v = [c[0] as i64 + o[0], c[1] as i64 + o[1], c[2] as i64 + o[2]];
                if (0..3).any(|a| v[a] < 0 || v[a] >= grid.n[a] as i64) {
                    continue;
                }
                let idx = grid.index(v[0] as usize, v[1] as usize, v[2] as usize);
                if !ok(idx) {
                    continue;
                }
                if picks[0].is_none() {
                    picks[0] = Some(idx);
                }
                // The half-axis this offset lies along (its largest component).
                let a = (0..3).max_by_key(|&a| (o[a].abs(), 2 - a)).unwrap_or(0);
                let slot = 1 + 2 * a + usize::from(o[a] < 0);
                if o[a] != 0 && picks[slot].is_none() {
                    picks[slot] = Some(idx);
                }
                if picks.iter().all(Option::is_some) {
                    break;
                }
            }
            let mut best: Option<(usize, usize)> = None;
            let mut seen_nodes = Vec::new();
            for idx in picks.into_iter().flatten() {
                if seen_nodes.contains(&idx) {
                    continue;
                }
                seen_nodes.push(idx);
                let n = count_seen(j, roadmap.centre(idx));
                if best.is_none_or(|(_, b)| n > b) {
                    best = Some((idx, n));
                }
                // The nearest node seeing all but a tenth of what it could
                // see at most: good enough, skip the others (their cost).
                if seen_nodes.len() == 1 && n * 10 >= 9 * region_in(j) {
                    break;
                }
            }
            best.map(|(idx, _)| (roadmap.centre(idx), idx))
        })
        .collect()
}

/// The region voxels of subdomain `j` that the camera at `v` sees
/// (range, cone of a candidate, line of sight through `solid`), as flat indices.
pub fn seen_from(
    grid: &Grid,
    subs: &Subdomains,
    j: usize,
    v: [f64; 3],
    region: &VoxelMask,
    solid: &VoxelMask,
    rule: &ViewRule,
) -> Vec<usize> {
    let s = subs.side;
    let sx = j % subs.m[0];
    let sy = (j / subs.m[0]) % subs.m[1];
    let sz = j / (subs.m[0] * subs.m[1]);
    let apex = fixed_point(grid, v);
    let mut out = Vec::new();
    for k in sz * s..(sz + 1) * s {
        for jj in sy * s..(sy + 1) * s {
            for i in sx * s..(sx + 1) * s {
                let idx = grid.index(i, jj, k);
                if region.get(idx)
                    && rule.in_view(v, grid.centre(i, jj, k))
                    && visible_fixed(solid, apex, [i, jj, k])
                {
                    out.push(idx);
                }
            }
        }
    }
    out
}

/// The coverable set: every region voxel seen from its own subdomain's
/// viewpoint ([`seen_from`]).
pub fn coverable(
    grid: &Grid,
    subs: &Subdomains,
    views: &[Option<[f64; 3]>],
    region: &VoxelMask,
    solid: &VoxelMask,
    rule: &ViewRule,
) -> VoxelMask {
    use rayon::prelude::*;
    let lists: Vec<Vec<usize>> = (0..subs.len())
        .into_par_iter()
        .map(|j| match views[j] {
            Some(v) => seen_from(grid, subs, j, v, region, solid, rule),
            None => Vec::new(),
        })
        .collect();
    let mut out = VoxelMask::empty(grid.n);
    for l in lists {
        for idx in l {
            out.set(idx, true);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::planner::orientation_candidates;
    use crate::model::sensing::{sensing, Sensor};

    #[test]
    fn in_view_agrees_with_the_best_candidate_by_brute_force() {
        for (nt, np, tm) in [(19, 36, 89f64), (5, 8, 60.0), (1, 4, 89.0), (3, 1, 30.0)] {
            let rule = ViewRule {
                range: 10.0,
                half_angle: 50f64.to_radians(),
                n_theta: nt,
                n_psi: np,
                theta_max: tm.to_radians(),
            };
            let cands = orientation_candidates(nt, np, rule.theta_max);
            let mut s = 3u64;
            let mut rnd = || {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (s >> 11) as f64 / (1u64 << 53) as f64 * 20.0 - 10.0
            };
            for _ in 0..2000 {
                let x = [rnd(), rnd(), rnd()];
                let want = cands.iter().any(|&(theta, psi)| {
                    sensing(
                        &Sensor {
                            p: [0.0; 3],
                            theta,
                            psi,
                            range: rule.range,
                            half_angle: rule.half_angle,
                        },
                        x,
                    ) > 0.0
                });
                assert_eq!(rule.in_view([0.0; 3], x), want, "{x:?} grid {nt}×{np}");
            }
        }
    }

    #[test]
    fn a_wall_hides_part_of_a_subdomain() {
        let g = Grid {
            min: [0.0; 3],
            h: 1.0,
            n: [10, 10, 10],
        };
        let subs = Subdomains::new(&g, 10);
        // A wall at i = 7 with a hole at j, k ≥ 7.
        let solid = VoxelMask::from_fn(g.n, |i, j, k| i == 7 && !(j >= 7 && k >= 7));
        let region = solid.complement();
        let rule = ViewRule {
            range: 10.0,
            half_angle: std::f64::consts::FRAC_PI_2,
            n_theta: 19,
            n_psi: 36,
            theta_max: 89f64.to_radians(),
        };
        let c = coverable(&g, &subs, &[Some([5.0, 5.0, 5.0])], &region, &solid, &rule);
        assert!(c.get3(2, 2, 2) && c.get3(6, 5, 5));
        assert!(!c.get3(7, 5, 5), "solid");
        assert!(!c.get3(9, 2, 2), "behind the wall");
        assert!(c.get3(9, 9, 9) || c.get3(8, 8, 8), "through the hole");
        assert!(c.count() < region.count());
    }
}
