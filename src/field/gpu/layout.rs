//! Records shared with the WGSL kernels: `#[repr(C)]`, `Pod`, laid out exactly
//! as WGSL lays out the struct of the same name (vec3 aligned to 16 bytes, the
//! scalar after it filling the fourth lane). Sizes and offsets are checked here
//! and against naga's layouter in `tests/shaders_validate.rs`.

use bytemuck::{Pod, Zeroable};

use crate::field::{Ball, Grid};
use crate::model::quadrature::{pitch_axis, Quadrature};
use crate::model::sensing::{camera_axis, Sensor};
use crate::model::visibility::fixed_point;

/// [`AgentRec::vis_at`] of a record whose reach the host found free and
/// active: `V = A = 1` on every voxel its kernels read. Keep in sync with
/// `SIGHT_OPEN` in shaders/visibility.wgsl.
pub const SIGHT_OPEN: u32 = u32::MAX;
/// [`AgentRec::vis_at`] of a record without a table of `V` (the kernel runs
/// the DDA where it needs `V`). Keep in sync with `SIGHT_NO_TABLE` in
/// shaders/visibility.wgsl.
pub const SIGHT_NO_TABLE: u32 = u32::MAX - 1;

/// The grid and target. Keep in sync with `struct Grid` in shaders/common.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GridUniform {
    /// Voxel counts `(nx, ny, nz)`.
    pub n: [u32; 3],
    /// Voxels along a subdomain edge.
    pub side: u32,
    /// Subdomain counts `(msx, msy, msz)`.
    pub m: [u32; 3],
    /// Padding.
    pub _pad0: u32,
    /// Voxel edge `h`, m.
    pub h: f32,
    /// `C*` rounded to f32.
    pub c_hi: f32,
    /// `C* − c_hi`.
    pub c_lo: f32,
    /// Smallest f32 `≥ C*`.
    pub c_up: f32,
}

impl GridUniform {
    /// The uniform of `grid` with target `target` and subdomains of `side` voxels.
    pub fn new(grid: &Grid, target: f64, side: usize) -> GridUniform {
        let c_hi = target as f32;
        let c_lo = (target - c_hi as f64) as f32;
        let c_up = if (c_hi as f64) >= target {
            c_hi
        } else {
            f32::from_bits(c_hi.to_bits() + 1)
        };
        GridUniform {
            n: [grid.n[0] as u32, grid.n[1] as u32, grid.n[2] as u32],
            side: side as u32,
            m: [
                (grid.n[0] / side) as u32,
                (grid.n[1] / side) as u32,
                (grid.n[2] / side) as u32,
            ],
            _pad0: 0,
            h: grid.h as f32,
            c_hi,
            c_lo,
            c_up,
        }
    }
}

/// A sensor with its axes precomputed in f64. Keep in sync with `struct Sensor`
/// in shaders/sensing.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct SensorRec {
    /// Camera axis `x̂_B`.
    pub axis: [f32; 3],
    /// Range `R`, m.
    pub range: f32,
    /// `∂x̂_B/∂Θ`.
    pub axis_dtheta: [f32; 3],
    /// Half-angle `α`, rad.
    pub half_angle: f32,
    /// `∂x̂_B/∂Ψ`.
    pub axis_dpsi: [f32; 3],
    /// `cos α`.
    pub cos_half: f32,
    /// `R²` rounded to f32.
    pub range_sq_hi: f32,
    /// `R² − range_sq_hi`.
    pub range_sq_lo: f32,
    /// The pitch axis `ω_Θ = (−sΨ, cΨ, 0)` without its zero `z`, computed in
    /// f64 (`model::quadrature::pitch_axis`; the by-parts quadrature).
    pub pitch: [f32; 2],
}

/// `x` as an f32 pair `(hi, lo)` with `hi + lo = x` to about 1e-15 relative.
pub fn split(x: f64) -> (f32, f32) {
    let hi = x as f32;
    (hi, (x - hi as f64) as f32)
}

/// Camera axis, `∂x̂_B/∂Θ`, `∂x̂_B/∂Ψ` in f64, as f32 (eq. 4).
fn axes(theta: f64, psi: f64) -> [[f32; 3]; 3] {
    let (st, ct) = theta.sin_cos();
    let (sp, cp) = psi.sin_cos();
    let a = camera_axis(theta, psi);
    [
        [a[0] as f32, a[1] as f32, a[2] as f32],
        [(-cp * st) as f32, (-sp * st) as f32, (-ct) as f32],
        [(-sp * ct) as f32, (cp * ct) as f32, 0.0],
    ]
}

impl SensorRec {
    /// The record of `s`.
    pub fn new(s: &Sensor) -> SensorRec {
        let [axis, axis_dtheta, axis_dpsi] = axes(s.theta, s.psi);
        let (range_sq_hi, range_sq_lo) = split(s.range * s.range);
        let pitch = pitch_axis(s.psi);
        SensorRec {
            axis,
            range: s.range as f32,
            axis_dtheta,
            half_angle: s.half_angle as f32,
            axis_dpsi,
            cos_half: s.half_angle.cos() as f32,
            range_sq_hi,
            range_sq_lo,
            pitch: [pitch[0] as f32, pitch[1] as f32],
        }
    }
}

/// A point as an integer voxel anchor and a small offset:
/// `x = min + (anchor + ½) h + frac`, `|frac| ≤ h/2`.
pub fn anchor_of(grid: &Grid, x: [f64; 3]) -> ([i32; 3], [f32; 3]) {
    let mut anchor = [0i32; 3];
    let mut frac = [0f32; 3];
    for a in 0..3 {
        let u = ((x[a] - grid.min[a]) / grid.h - 0.5).round();
        let u = if u.is_finite() {
            u.clamp(-1e9, 1e9)
        } else {
            0.0
        };
        anchor[a] = u as i32;
        frac[a] = (x[a] - (grid.min[a] + (u + 0.5) * grid.h)) as f32;
    }
    (anchor, frac)
}

mod boxes;
pub use boxes::{ball_box, footprint_box, footprint_reach, ghost_box, ghost_footprint_box};
use boxes::{reach_box, with_ghost_layer};

/// What the records of one sensor pose share, whatever their box: the
/// sensor's record, its apex anchor and its footprint's reach. A step's
/// local terms and its deposit see the same poses, so the host builds this
/// once for both ([`AgentRec::for_local_terms`], [`AgentRec::for_deposit`]).
#[derive(Clone, Copy, Debug)]
pub struct PoseRec {
    /// The pose it was built from.
    pub pose: Sensor,
    sensor: SensorRec,
    anchor: [i32; 3],
    frac: [f32; 3],
    reach: [(f64, f64); 3],
    /// The camera as `V` is seen from ([`fixed_point`]).
    pub apex: [u32; 3],
    /// [`AgentRec::sight_r2`].
    sight_r2: u32,
    /// Among obstacles: whether every voxel within the footprint's reach
    /// is free and active (set by the field's host; its records then get
    /// [`SIGHT_OPEN`]).
    pub open: bool,
}

impl PoseRec {
    /// The shared part of the records of `s` on `grid`.
    pub fn new(grid: &Grid, s: &Sensor) -> PoseRec {
        let (anchor, frac) = anchor_of(grid, s.p);
        PoseRec {
            pose: *s,
            sensor: SensorRec::new(s),
            anchor,
            frac,
            reach: footprint_reach(grid.h, s),
            apex: fixed_point(grid, s.p).map(|v| v as u32),
            sight_r2: sight_r2(grid, s),
            open: false,
        }
    }

    /// Whether it was built from exactly `s` (bit for bit).
    pub fn is_of(&self, s: &Sensor) -> bool {
        let bits = |s: &Sensor| {
            [
                s.p[0],
                s.p[1],
                s.p[2],
                s.theta,
                s.psi,
                s.range,
                s.half_angle,
            ]
            .map(f64::to_bits)
        };
        bits(&self.pose) == bits(s)
    }
}

/// One agent. Keep in sync with `struct AgentRec` in shaders/common.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct AgentRec {
    /// Sensor cone and axes.
    pub sensor: SensorRec,
    /// Apex voxel anchor.
    pub anchor: [i32; 3],
    /// First augmentation ball in the ball buffer.
    pub ball_start: u32,
    /// Apex offset from the anchor's centre, m.
    pub frac: [f32; 3],
    /// Number of augmentation balls.
    pub ball_count: u32,
    /// Box origin voxel (of the [`ghost_box`], shifted by one, in a by-parts
    /// `local_terms` record: see [`AgentRec::for_local_terms`]).
    pub b0: [u32; 3],
    /// The member of a group whose field the record sees (0 for a field
    /// alone; `member_base` in shaders/common.wgsl).
    pub member: u32,
    /// Box size in voxels.
    pub bn: [u32; 3],
    /// Workgroups the box is spread over (`local_terms`, `deposit`; the
    /// dispatch's others exit at once).
    pub wg: u32,
    /// Among obstacles: the camera as `V` is seen from, the fixed-point grid
    /// position of `model::visibility::fixed_point`.
    pub apex: [u32; 3],
    /// Among obstacles: the first word of the record's table of `V` in its
    /// kernel's table buffer, [`SIGHT_OPEN`] or [`SIGHT_NO_TABLE`].
    pub vis_at: u32,
    /// Among obstacles: the squared radius, in voxels, of the sight region
    /// about `anchor` where tables of `V` are filled and read
    /// (`in_sight_region` in shaders/visibility.wgsl): `(⌈R/h⌉ + 2)²`.
    pub sight_r2: u32,
    /// Padding.
    pub _pad: [u32; 3],
}

/// [`AgentRec::sight_r2`] of `s`: every voxel a kernel reads `V` at (the
/// footprint, within `R` of the apex, and the by-parts stencil one voxel
/// further) lies within `R/h + 1 + √3/2` voxels of the apex's anchor voxel.
pub fn sight_r2(grid: &Grid, s: &Sensor) -> u32 {
    let r = (s.range / grid.h).ceil();
    let r = if r.is_finite() {
        r.clamp(0.0, 60_000.0)
    } else {
        0.0
    } as u32
        + 2;
    r * r
}

impl AgentRec {
    /// The record of sensor `s` on `grid`, with balls `[ball_start, ball_start + ball_count)`.
    pub fn new(grid: &Grid, s: &Sensor, ball_start: u32, ball_count: u32) -> AgentRec {
        let (anchor, frac) = anchor_of(grid, s.p);
        let (b0, bn) = ball_box(grid, s.p, s.range);
        AgentRec {
            sensor: SensorRec::new(s),
            anchor,
            ball_start,
            frac,
            ball_count,
            b0,
            member: 0,
            bn,
            wg: 1,
            apex: fixed_point(grid, s.p).map(|v| v as u32),
            vis_at: SIGHT_NO_TABLE,
            sight_r2: sight_r2(grid, s),
            _pad: [0; 3],
        }
    }

    /// The record of `pose` with the box `[b0, b0 + bn)`.
    fn of_pose(pose: &PoseRec, (b0, bn): ([u32; 3], [u32; 3]), balls: (u32, u32)) -> AgentRec {
        AgentRec {
            sensor: pose.sensor,
            anchor: pose.anchor,
            ball_start: balls.0,
            frac: pose.frac,
            ball_count: balls.1,
            b0,
            member: 0,
            bn,
            wg: 1,
            apex: pose.apex,
            vis_at: if pose.open {
                SIGHT_OPEN
            } else {
                SIGHT_NO_TABLE
            },
            sight_r2: pose.sight_r2,
            _pad: [0; 3],
        }
    }

    /// The record `local_terms` takes under quadrature `quad` for `pose`
    /// ([`PoseRec::new`] of the sensor on `grid`): the box is the
    /// [`footprint_box`], for [`Quadrature::ByParts`] with the ghost layer
    /// ([`ghost_footprint_box`], shifted by one; shaders/local_terms.wgsl
    /// undoes the shift).
    pub fn for_local_terms(
        grid: &Grid,
        pose: &PoseRec,
        ball_start: u32,
        ball_count: u32,
        quad: Quadrature,
    ) -> AgentRec {
        let bx = if quad == Quadrature::ByParts {
            reach_box(&with_ghost_layer(grid), &pose.pose, &pose.reach)
        } else {
            reach_box(grid, &pose.pose, &pose.reach)
        };
        AgentRec::of_pose(pose, bx, (ball_start, ball_count))
    }

    /// The record `deposit` takes for `pose` ([`PoseRec::new`] of the sensor
    /// on `grid`): the box is the [`footprint_box`], outside which the
    /// sensor adds nothing.
    pub fn for_deposit(grid: &Grid, pose: &PoseRec) -> AgentRec {
        AgentRec::of_pose(pose, reach_box(grid, &pose.pose, &pose.reach), (0, 0))
    }

    /// Voxels in the box.
    pub fn box_len(&self) -> u64 {
        self.bn.iter().map(|&n| n as u64).product()
    }

    /// Words of its table of `V` (a bit per box voxel).
    pub fn table_words(&self) -> u64 {
        self.box_len().div_ceil(32)
    }

    /// The most steps of a DDA from its apex to a voxel of its box or one
    /// voxel beyond it (`visible_fixed` makes at most `|t − v|₁ + 1`).
    pub fn dda_steps(&self) -> u64 {
        let apex_voxel = self.apex.map(|a| (a >> 8) as i64);
        (0..3)
            .map(|a| {
                let lo = self.b0[a] as i64 - 2;
                let hi = self.b0[a] as i64 + self.bn[a] as i64 + 1;
                (apex_voxel[a] - lo).abs().max((hi - apex_voxel[a]).abs()) as u64
            })
            .sum::<u64>()
            + 2
    }

    /// The largest `|d_a|` (fixed-point units) of a segment from its apex
    /// to the centre of a voxel of its box or one voxel beyond it: the DDA's
    /// products stay exact in `u32` while it is at most `u16::MAX`.
    pub fn ray_span(&self) -> u64 {
        (0..3)
            .map(|a| {
                let centre = |v: i64| (2 * v + 1) * 128;
                let lo = centre(self.b0[a] as i64 - 2);
                let hi = centre(self.b0[a] as i64 + self.bn[a] as i64 + 1);
                let p = self.apex[a] as i64;
                (p - lo).abs().max((hi - p).abs()) as u64
            })
            .max()
            .unwrap_or(0)
    }
}

/// An augmentation ball. Keep in sync with `struct BallRec` in shaders/common.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct BallRec {
    /// Centre voxel anchor.
    pub anchor: [i32; 3],
    /// Radius², m², rounded to f32.
    pub r2_hi: f32,
    /// Centre offset from the anchor's centre, m.
    pub frac: [f32; 3],
    /// `radius² − r2_hi`.
    pub r2_lo: f32,
}

impl BallRec {
    /// The record of `b` on `grid`.
    pub fn new(grid: &Grid, b: &Ball) -> BallRec {
        let (anchor, frac) = anchor_of(grid, b.centre);
        let (r2_hi, r2_lo) = split(b.radius * b.radius);
        BallRec {
            anchor,
            r2_hi,
            frac,
            r2_lo,
        }
    }
}

/// Per-subdomain sums. Keep in sync with `struct SubStat` in shaders/common.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct SubStat {
    /// `Σ penalty(C* − Q)`.
    pub e: f32,
    /// `Σ Q` over the voxels with `Q < C*`.
    pub under_q: f32,
    /// How many voxels have `Q < C*`.
    pub under: u32,
    /// Padding.
    pub _pad0: u32,
}

/// Parameters of `local_terms` and `deposit`. Keep in sync with
/// `struct ItemParams` in shaders/common.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct ItemParams {
    /// Agents.
    pub n_items: u32,
    /// Workgroups per agent along the dispatch's x (the most of any agent's
    /// [`AgentRec::wg`]; the stride of `local_terms`' partials).
    pub wg_per_item: u32,
    /// Time step, s (deposit).
    pub dt: f32,
    /// [`Quadrature::code`] of the gradient terms (local_terms; unused by
    /// deposit).
    pub quadrature: u32,
    /// Workgroups per agent of `local_terms_visibility` (among obstacles).
    pub vis_wg: u32,
    /// Padding.
    pub _pad: [u32; 3],
}

/// Parameters of `error_full` and `subdomain_sums`. Keep in sync with
/// `struct ListParams` in shaders/common.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct ListParams {
    /// Subdomains to sum.
    pub n_list: u32,
    /// 0: workgroup `t` takes subdomain `t`; 1: subdomain `list[t]`.
    pub use_list: u32,
    /// Dispatch width along x.
    pub x_groups: u32,
    /// Augmentation balls (subdomain_sums).
    pub n_balls: u32,
    /// 0: one workgroup per listed subdomain; 1: one invocation per listed
    /// subdomain, no barrier ([`WorkgroupSpread`](super::WorkgroupSpread)).
    pub serial: u32,
    pub _pad: [u32; 3],
}

impl ListParams {
    /// The parameters and the 2-D dispatch of a list kernel over `n_list`
    /// subdomains (`use_list`: those of the uploaded list) with `n_balls`
    /// balls, one workgroup per subdomain or, with `serial`, one invocation.
    pub fn new(
        n_list: usize,
        use_list: bool,
        n_balls: u32,
        serial: bool,
        max_dim: u32,
    ) -> (ListParams, (u32, u32)) {
        let groups = if serial {
            n_list.div_ceil(super::WG as usize)
        } else {
            n_list
        };
        let dims = super::dispatch::dims_for(groups, max_dim);
        (
            ListParams {
                n_list: n_list as u32,
                use_list: use_list as u32,
                x_groups: dims.0,
                n_balls,
                serial: serial as u32,
                _pad: [0; 3],
            },
            dims,
        )
    }
}

/// Parameters of `orientation_scores`. Keep in sync with `struct OrientParams`
/// in shaders/orientation_scores.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct OrientParams {
    /// The sensor at `p` and its box.
    pub agent: AgentRec,
    /// Candidates.
    pub n_cand: u32,
    /// Workgroups per candidate (dispatch x).
    pub wg_per_cand: u32,
    /// Dispatch height (candidate `c = z·y_groups + y`).
    pub y_groups: u32,
    /// Augmentation balls.
    pub n_balls: u32,
    /// Workgroups of `orientation_scores_visibility` (among obstacles).
    pub vis_wg: u32,
    /// Padding.
    pub _pad: [u32; 3],
}

/// One candidate orientation. Keep in sync with `struct CandRec` in
/// shaders/orientation_scores.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct CandRec {
    /// Camera axis of the candidate.
    pub axis: [f32; 3],
    /// Padding.
    pub _pad0: f32,
}

impl CandRec {
    /// The record of pitch `theta`, yaw `psi` (rad).
    pub fn new(theta: f64, psi: f64) -> CandRec {
        let [axis, _, _] = axes(theta, psi);
        CandRec { axis, _pad0: 0.0 }
    }
}

/// One Lloyd site (docs/model.md §14.4): its position as anchor + frac (as
/// [`BallRec`]), `ρ²` and `R²`. Keep in sync with `struct SiteRec` in
/// shaders/voronoi_moments.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct SiteRec {
    /// Voxel anchor of the position.
    pub anchor: [i32; 3],
    /// `ρ²`, m².
    pub near2: f32,
    /// Offset from the anchor's centre, m.
    pub frac: [f32; 3],
    /// `R²`, m².
    pub view2: f32,
}

impl SiteRec {
    /// The record of `s` on `grid`.
    pub fn new(grid: &Grid, s: &crate::model::lloyd::Site) -> SiteRec {
        let (anchor, frac) = anchor_of(grid, s.p);
        SiteRec {
            anchor,
            near2: (s.near * s.near) as f32,
            frac,
            view2: (s.view * s.view) as f32,
        }
    }
}

/// One item of a Lloyd query (`field::voronoi::Item`). Keep in sync with
/// `struct VoronoiItem` in shaders/voronoi_moments.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct VoronoiItem {
    /// The listed subdomain (of a group: `J = m M + j`).
    pub sub: u32,
    /// The site the item sums for.
    pub site: u32,
    /// First of its subdomain's candidates in the candidate list.
    pub cand_start: u32,
    /// How many candidates.
    pub cand_count: u32,
}

/// Parameters of `voronoi_moments`. Keep in sync with `struct
/// VoronoiParams` in shaders/voronoi_moments.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct VoronoiParams {
    /// Items.
    pub n_items: u32,
    /// Dispatch width along x.
    pub x_groups: u32,
    /// 1: one invocation per item, no barrier.
    pub serial: u32,
    /// Padding.
    pub _pad0: u32,
}

/// One item's sums (`field::voronoi::ItemSums` in f32). Keep in sync with
/// `struct MomentRec` in shaders/voronoi_moments.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct MomentRec {
    /// `Σ φ`.
    pub mass: f32,
    /// `Σ φ (x − o)`.
    pub first: [f32; 3],
    /// `Σ φ` within `ρ`.
    pub near_mass: f32,
    /// `Σ φ (x − o)` within `ρ`.
    pub near_first: [f32; 3],
    /// `Σ φ r̂` within `R`.
    pub view: [f32; 3],
    /// Squared distance of the nearest voxel with need (≥ 1e38: none).
    pub nearest_d2: f32,
    /// Its linear index (`u32::MAX`: none).
    pub nearest: u32,
    /// Padding.
    pub _pad: [u32; 3],
}

impl MomentRec {
    /// The sums in f64.
    pub fn sums(&self) -> crate::field::voronoi::ItemSums {
        let f = |v: [f32; 3]| v.map(|x| x as f64);
        crate::field::voronoi::ItemSums {
            mass: self.mass as f64,
            first: f(self.first),
            near_mass: self.near_mass as f64,
            near_first: f(self.near_first),
            view: f(self.view),
            nearest: if self.nearest == u32::MAX {
                (f64::INFINITY, u32::MAX)
            } else {
                (self.nearest_d2 as f64, self.nearest)
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{offset_of, size_of};

    #[test]
    fn sizes_and_offsets_match_wgsl() {
        assert_eq!(size_of::<GridUniform>(), 48);
        assert_eq!(offset_of!(GridUniform, h), 32);
        assert_eq!(size_of::<SensorRec>(), 64);
        assert_eq!(offset_of!(SensorRec, axis_dtheta), 16);
        assert_eq!(offset_of!(SensorRec, cos_half), 44);
        assert_eq!(offset_of!(SensorRec, range_sq_lo), 52);
        assert_eq!(offset_of!(SensorRec, pitch), 56);
        assert_eq!(size_of::<AgentRec>(), 160);
        assert_eq!(offset_of!(AgentRec, anchor), 64);
        assert_eq!(offset_of!(AgentRec, frac), 80);
        assert_eq!(offset_of!(AgentRec, b0), 96);
        assert_eq!(offset_of!(AgentRec, bn), 112);
        assert_eq!(offset_of!(AgentRec, apex), 128);
        assert_eq!(offset_of!(AgentRec, vis_at), 140);
        assert_eq!(offset_of!(AgentRec, sight_r2), 144);
        assert_eq!(size_of::<BallRec>(), 32);
        assert_eq!(offset_of!(BallRec, frac), 16);
        assert_eq!(offset_of!(BallRec, r2_lo), 28);
        assert_eq!(size_of::<SubStat>(), 16);
        assert_eq!(size_of::<ItemParams>(), 32);
        assert_eq!(offset_of!(ItemParams, quadrature), 12);
        assert_eq!(offset_of!(ItemParams, vis_wg), 16);
        assert_eq!(size_of::<ListParams>(), 32);
        assert_eq!(offset_of!(ListParams, serial), 16);
        assert_eq!(size_of::<OrientParams>(), 192);
        assert_eq!(offset_of!(OrientParams, n_cand), 160);
        assert_eq!(offset_of!(OrientParams, vis_wg), 176);
        assert_eq!(size_of::<CandRec>(), 16);
        assert_eq!(size_of::<SiteRec>(), 32);
        assert_eq!(offset_of!(SiteRec, frac), 16);
        assert_eq!(offset_of!(SiteRec, view2), 28);
        assert_eq!(size_of::<VoronoiItem>(), 16);
        assert_eq!(size_of::<VoronoiParams>(), 16);
        assert_eq!(size_of::<MomentRec>(), 64);
        assert_eq!(offset_of!(MomentRec, near_mass), 16);
        assert_eq!(offset_of!(MomentRec, view), 32);
        assert_eq!(offset_of!(MomentRec, nearest_d2), 44);
        assert_eq!(offset_of!(MomentRec, nearest), 48);
    }

    #[test]
    fn target_split_is_exact() {
        let g = Grid {
            min: [0.0; 3],
            h: 1.0,
            n: [2, 2, 2],
        };
        for c in [0.5, 0.3, 1.0 / 3.0, 0.7] {
            let u = GridUniform::new(&g, c, 1);
            assert!((u.c_hi as f64 + u.c_lo as f64 - c).abs() < 1e-15);
            // q < c_up <=> (q as f64) < c for f32 q next to c.
            let mut q = f32::from_bits(u.c_hi.to_bits() - 3);
            for _ in 0..6 {
                assert_eq!(q < u.c_up, (q as f64) < c, "c = {c}, q = {q}");
                q = f32::from_bits(q.to_bits() + 1);
            }
        }
    }

    /// A pose's shared record gives the deposit and local-terms records the
    /// boxes and sensor fields of the sensor built afresh, and is only
    /// reused for the very same pose.
    #[test]
    fn pose_records_equal_records_built_afresh() {
        let grid = Grid {
            min: [-1.0, 0.0, 2.0],
            h: 0.5,
            n: [30, 24, 20],
        };
        for (p, theta, psi) in [
            ([3.3, 4.1, 6.2], 0.3, -2.0),
            ([0.1, 11.8, 2.3], -1.2, 0.7),
            ([-0.9, 0.2, 11.9], 0.0, 3.1),
        ] {
            let s = Sensor {
                p,
                theta,
                psi,
                range: 4.0,
                half_angle: 0.9,
            };
            let pose = PoseRec::new(&grid, &s);
            let alone = AgentRec::new(&grid, &s, 2, 3);
            let dep = AgentRec::for_deposit(&grid, &pose);
            assert_eq!((dep.b0, dep.bn), footprint_box(&grid, &s));
            let mid = AgentRec::for_local_terms(&grid, &pose, 2, 3, Quadrature::Midpoint);
            assert_eq!((mid.b0, mid.bn), footprint_box(&grid, &s));
            let byp = AgentRec::for_local_terms(&grid, &pose, 2, 3, Quadrature::ByParts);
            assert_eq!((byp.b0, byp.bn), ghost_footprint_box(&grid, &s));
            for r in [dep, mid, byp] {
                assert_eq!(r.sensor, alone.sensor);
                assert_eq!((r.anchor, r.frac), (alone.anchor, alone.frac));
            }
            assert_eq!((mid.ball_start, mid.ball_count), (2, 3));
            assert!(pose.is_of(&s));
            let mut moved = s;
            moved.p[1] = f64::from_bits(s.p[1].to_bits() + 1);
            assert!(!pose.is_of(&moved));
        }
        // -0 and 0 compare equal but are other bits: no reuse.
        let s = Sensor {
            p: [1.0; 3],
            theta: 0.0,
            psi: 0.0,
            range: 2.0,
            half_angle: 0.5,
        };
        let negative = Sensor { theta: -0.0, ..s };
        assert!(!PoseRec::new(&grid, &s).is_of(&negative));
    }

    #[test]
    fn anchors_reconstruct_points() {
        let g = Grid {
            min: [-3.0, 1.0, 0.0],
            h: 0.5,
            n: [40, 40, 40],
        };
        let x = [7.123456789, 12.75, 3.0];
        let (a, f) = anchor_of(&g, x);
        for k in 0..3 {
            let back = g.min[k] + (a[k] as f64 + 0.5) * g.h + f[k] as f64;
            assert!((back - x[k]).abs() < 1e-7);
            assert!(f[k].abs() <= 0.25 + 1e-6);
        }
    }
}
