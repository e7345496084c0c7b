//! The lawnmower (boustrophedon) baseline (docs/model.md §14.1): the swath
//! a straight pass covers, the lane spacing and speed designed from the
//! sensing function, and each agent's lanes through its slab of `D`.
//!
//! A pass at speed `v` along a straight line with the camera along it
//! leaves a voxel at lateral offset `d` with `Q = I(d)/v`, `I(d) = ∫ S dx`
//! over the line ([`swath_integral`]; `S` is symmetric about the camera
//! axis, so only `d` matters). The field is deposited once per time step,
//! so what a voxel receives is the Riemann sum `dt Σ_k S(x_k)` at the
//! positions `x_k` the agent passes, `v dt` apart: [`swath_sum`], the
//! worst over where the samples fall, which differs from `I(d)/v` by a few
//! per cent at the rim of the swath (±4 % at `v dt ≈ 0.5 m`). Lanes on a
//! rectangular grid of spacings `a × b` leave every point of a lane's cell
//! within `w = √(a² + b²)/2` of it, so one pass reaches `C*` on the whole
//! cell when that sum at `w` is at least `m C*` (`m` = [`MARGIN`]). The
//! default design maximizes the volume swept per second, `a b v`, over
//! `w` with `a = b = √2 w` and `v` within the airframe's speed cap: at the
//! largest spacing a speed can afford, the speed that affords the most.

use super::sensing::{sensing, Sensor};

/// Design margin: one pass is designed to leave `m C*` on the cell's worst
/// point, for the 16 sample phases [`swath_sum`] tries rather than every
/// one (tests/lawnmower.rs checks the design on the field).
pub const MARGIN: f64 = 1.01;

/// Sample phases [`swath_sum`] tries.
const PHASES: usize = 16;

/// Attitude error (rad, each angle) within which a turn at a lane's start
/// counts as done and the lane begins.
pub const LANE_ALIGN: f64 = 0.05;

/// `I(d) = ∫ S dx` along an infinite straight line whose direction is the
/// camera axis, at a point at lateral distance `d` from it (midpoint rule,
/// 4,000 nodes over the range).
pub fn swath_integral(range: f64, half_angle: f64, d: f64) -> f64 {
    let sensor = Sensor {
        p: [0.0; 3],
        theta: 0.0,
        psi: 0.0,
        range,
        half_angle,
    };
    let n = 4000;
    let ds = 2.0 * range / n as f64;
    // The point sits at (s, d, 0) from an apex at the origin looking along +x.
    (0..n)
        .map(|k| sensing(&sensor, [-range + (k as f64 + 0.5) * ds, d, 0.0]))
        .sum::<f64>()
        * ds
}

/// What one pass at `speed` with time step `dt` leaves at lateral offset
/// `d`: `dt Σ_k S(x_k)` over positions `v dt` apart, the lowest over
/// [`PHASES`] phases of the samples (the time-stepped form of `I(d)/v`).
pub fn swath_sum(range: f64, half_angle: f64, d: f64, speed: f64, dt: f64) -> f64 {
    let sensor = Sensor {
        p: [0.0; 3],
        theta: 0.0,
        psi: 0.0,
        range,
        half_angle,
    };
    let step = speed * dt;
    if step < range / 2000.0 {
        // Fine enough for the sum to be the integral (and no endless sum).
        return swath_integral(range, half_angle, d) / speed;
    }
    let n = (2.0 * range / step).ceil() as usize + 1;
    (0..PHASES)
        .map(|ph| {
            let x0 = -range - step * ph as f64 / PHASES as f64;
            (0..=n)
                .map(|k| sensing(&sensor, [x0 + k as f64 * step, d, 0.0]))
                .sum::<f64>()
                * dt
        })
        .fold(f64::INFINITY, f64::min)
}

/// Lane spacing, layer spacing (m) and lane speed (m/s) of a design.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Swath {
    /// Distance between lanes of a layer, m.
    pub lane_spacing: f64,
    /// Distance between layers, m.
    pub layer_spacing: f64,
    /// Speed along a lane, m/s.
    pub speed: f64,
}

/// What a sensor needs for the design.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SwathSensor {
    /// Range `R`, m.
    pub range: f64,
    /// Half-angle `α`, rad.
    pub half_angle: f64,
    /// Target `C*`.
    pub target: f64,
    /// Speed cap, m/s.
    pub max_speed: f64,
    /// Time step of the deposit, s.
    pub dt: f64,
}

impl SwathSensor {
    /// Whether one pass at `speed` leaves `m C*` at offset `w`.
    fn covers(&self, w: f64, speed: f64) -> bool {
        swath_sum(self.range, self.half_angle, w, speed, self.dt) >= self.target * MARGIN
    }

    /// The fastest speed (within `max_speed`) at which one pass leaves
    /// `m C*` at offset `w` (bisection; 0 when none does).
    pub fn speed_for(&self, w: f64) -> f64 {
        // An unbounded cap (`inf`): the most a step may move, R/2 (§8).
        let top = if self.max_speed.is_finite() {
            self.max_speed
        } else {
            0.5 * self.range / self.dt
        };
        if self.covers(w, top) {
            return top;
        }
        let (mut lo, mut hi) = (0.0, top);
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if mid > 0.0 && self.covers(w, mid) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        lo
    }

    /// The largest offset `w` at which a pass at `speed` leaves `m C*`
    /// (bisection: what a pass leaves falls with the offset); 0 when even
    /// the axis falls short.
    pub fn reach_at(&self, speed: f64) -> f64 {
        if !self.covers(0.0, speed) {
            return 0.0;
        }
        let (mut lo, mut hi) = (0.0, self.range);
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if self.covers(mid, speed) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        lo
    }

    /// The worst-point offset `w` that maximizes the swept rate `2 w² v(w)`
    /// (golden-section search after a coarse scan over `(0, R)`).
    pub fn best_reach(&self) -> f64 {
        let rate = |w: f64| 2.0 * w * w * self.speed_for(w);
        let n = 40;
        let mut best = (0.0, 0.0);
        for k in 1..n {
            let w = self.range * k as f64 / n as f64;
            let r = rate(w);
            if r > best.1 {
                best = (w, r);
            }
        }
        let step = self.range / n as f64;
        let (mut a, mut b) = ((best.0 - step).max(0.0), (best.0 + step).min(self.range));
        let g = (5f64.sqrt() - 1.0) / 2.0;
        for _ in 0..30 {
            let c = b - g * (b - a);
            let d = a + g * (b - a);
            if rate(c) >= rate(d) {
                b = d;
            } else {
                a = c;
            }
        }
        0.5 * (a + b)
    }
}

/// The design from the scene's keys (`None`: designed). Spacings given
/// fix the worst point `w`; a speed given fixes `w` from `I`; otherwise `w`
/// maximizes the swept rate; a missing spacing makes the cell square.
pub fn design(s: &SwathSensor, lane: Option<f64>, layer: Option<f64>, speed: Option<f64>) -> Swath {
    let w = match (lane, layer, speed) {
        (Some(a), Some(b), _) => a.hypot(b) / 2.0,
        (_, _, Some(v)) => s.reach_at(v),
        (Some(a), None, None) | (None, Some(a), None) => a / 2f64.sqrt(),
        (None, None, None) => s.best_reach(),
    };
    let other = |a: f64| {
        let h2 = 4.0 * w * w - a * a;
        if h2 > 0.0 {
            h2.sqrt()
        } else {
            a
        }
    };
    let (a, b) = match (lane, layer) {
        (Some(a), Some(b)) => (a, b),
        (Some(a), None) => (a, other(a)),
        (None, Some(b)) => (other(b), b),
        (None, None) => (2f64.sqrt() * w, 2f64.sqrt() * w),
    };
    let (a, b) = (a.max(1e-3), b.max(1e-3));
    Swath {
        lane_spacing: a,
        layer_spacing: b,
        speed: speed.unwrap_or_else(|| s.speed_for(a.hypot(b) / 2.0)),
    }
}

/// One straight piece of an agent's route.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    /// Where it ends, m.
    pub to: [f64; 3],
    /// Camera attitude along it `(0, Θ, Ψ)`, rad: along the lane for a
    /// lane, the next lane's for a connector.
    pub att: [f64; 3],
    /// A lane (`true`) or a connector, a turn or the transit (`false`):
    /// a connector ends only once the attitude is within [`LANE_ALIGN`].
    pub lane: bool,
}

/// A lane: its start and its end, m.
pub type Lane = ([f64; 3], [f64; 3]);

/// One agent's lanes through its slab: a pass is `lanes` in order (each a
/// start and an end), the next pass the same lanes in reverse, each flown
/// backwards, and so on; segment 0 is the transit from the start position.
#[derive(Clone, Debug, PartialEq)]
pub struct Route {
    /// The lanes of the first pass, `(start, end)`.
    pub lanes: Vec<Lane>,
    /// The swath flown: spacings fitted to the slab, and the lane speed.
    pub swath: Swath,
    /// The start position.
    pub start: [f64; 3],
    /// Pitch limit, rad (a transit's attitude is clamped to it).
    pub theta_max: f64,
}

/// The attitude `(0, Θ, Ψ)` whose camera axis points along `dir`, with the
/// pitch clamped to `±theta_max` (yaw 0 for a vertical `dir`).
pub fn heading(dir: [f64; 3], theta_max: f64) -> [f64; 3] {
    let horiz = dir[0].hypot(dir[1]);
    let psi = if horiz > 0.0 {
        dir[1].atan2(dir[0])
    } else {
        0.0
    };
    let theta = (-dir[2]).atan2(horiz).clamp(-theta_max, theta_max);
    [0.0, theta, psi]
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dist2(a: [f64; 3], b: [f64; 3]) -> f64 {
    let d = sub(a, b);
    d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
}

impl Route {
    /// Segments per pass: a connector (or turn) before each lane, and the lane.
    pub fn per_pass(&self) -> u64 {
        2 * self.lanes.len() as u64
    }

    /// Lane `k` of pass `p` as `(start, end)`.
    fn lane(&self, p: u64, k: usize) -> Lane {
        if p.is_multiple_of(2) {
            self.lanes[k]
        } else {
            let (a, b) = self.lanes[self.lanes.len() - 1 - k];
            (b, a)
        }
    }

    /// The lane's attitude.
    fn lane_att(&self, l: Lane) -> [f64; 3] {
        heading(sub(l.1, l.0), self.theta_max)
    }

    /// Segment `s` of the route (0: the transit to the first lane's start,
    /// with the camera along the way).
    pub fn segment(&self, s: u64) -> Segment {
        if s == 0 {
            let to = self.lanes[0].0;
            let d = sub(to, self.start);
            let att = if dist2(to, self.start) > 0.0 {
                heading(d, self.theta_max)
            } else {
                self.lane_att(self.lanes[0])
            };
            return Segment {
                to,
                att,
                lane: false,
            };
        }
        let s = s - 1;
        let (p, r) = (s / self.per_pass(), (s % self.per_pass()) as usize);
        let l = self.lane(p, r / 2);
        if r % 2 == 0 {
            Segment {
                to: l.0,
                att: self.lane_att(l),
                lane: false,
            }
        } else {
            Segment {
                to: l.1,
                att: self.lane_att(l),
                lane: true,
            }
        }
    }
}

/// The routes of a team: the domain `[lo, hi]` cut into one slab per agent
/// along its longer horizontal axis, agents given slabs in the order of
/// their start coordinates along it; in each slab, lanes along its longer
/// horizontal side, `⌈width/a⌉` of them per layer and `⌈height/b⌉` layers
/// (so the fitted spacings never exceed the design's), flown in a snake
/// (lane after lane, then the layer above or below), starting from the
/// corner nearest the agent. `swaths[i]` is agent `i`'s design; when
/// `refit[i]`, its speed is redesigned for the fitted spacings.
pub fn routes(
    lo: [f64; 3],
    hi: [f64; 3],
    starts: &[[f64; 3]],
    swaths: &[Swath],
    sensors: &[SwathSensor],
    refit: &[bool],
    theta_max: f64,
) -> Vec<Route> {
    let n = starts.len();
    let cut = if hi[0] - lo[0] >= hi[1] - lo[1] { 0 } else { 1 };
    let other = 1 - cut;
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&i, &j| starts[i][cut].total_cmp(&starts[j][cut]).then(i.cmp(&j)));
    let width = (hi[cut] - lo[cut]) / n as f64;
    let mut out: Vec<Option<Route>> = vec![None; n];
    for (slab, &i) in order.iter().enumerate() {
        let mut smin = lo;
        let mut smax = hi;
        smin[cut] = lo[cut] + slab as f64 * width;
        smax[cut] = if slab + 1 == n {
            hi[cut]
        } else {
            lo[cut] + (slab + 1) as f64 * width
        };
        // Lanes along the slab's longer horizontal side.
        let (lane_ax, cross_ax) = if smax[cut] - smin[cut] > smax[other] - smin[other] {
            (cut, other)
        } else {
            (other, cut)
        };
        let sw = swaths[i];
        let cross = smax[cross_ax] - smin[cross_ax];
        let height = smax[2] - smin[2];
        let n_lanes = ((cross / sw.lane_spacing) - 1e-9).ceil().max(1.0) as usize;
        let n_layers = ((height / sw.layer_spacing) - 1e-9).ceil().max(1.0) as usize;
        let a = cross / n_lanes as f64;
        let b = height / n_layers as f64;
        let speed = if refit[i] {
            sensors[i].speed_for(a.hypot(b) / 2.0)
        } else {
            sw.speed
        };
        let swath = Swath {
            lane_spacing: a,
            layer_spacing: b,
            speed,
        };
        // The nearest of the eight snakes: first layer bottom or top, first
        // lane at the low or high cross side, first lane forwards or back.
        let mut best: Option<(f64, Vec<Lane>)> = None;
        for variant in 0..8 {
            let (top, high, back) = (variant & 1 == 1, variant & 2 == 2, variant & 4 == 4);
            let mut lanes = Vec::with_capacity(n_lanes * n_layers);
            let mut fwd = !back;
            for l in 0..n_layers {
                let li = if top { n_layers - 1 - l } else { l };
                let z = smin[2] + (li as f64 + 0.5) * b;
                for k in 0..n_lanes {
                    // Snake: every other layer runs its lanes the other way.
                    let asc = (l % 2 == 0) != high;
                    let ki = if asc { k } else { n_lanes - 1 - k };
                    let c = smin[cross_ax] + (ki as f64 + 0.5) * a;
                    let mut p0 = [0.0; 3];
                    p0[cross_ax] = c;
                    p0[2] = z;
                    let mut p1 = p0;
                    p0[lane_ax] = smin[lane_ax];
                    p1[lane_ax] = smax[lane_ax];
                    lanes.push(if fwd { (p0, p1) } else { (p1, p0) });
                    fwd = !fwd;
                }
            }
            let d = dist2(lanes[0].0, starts[i]);
            if best.as_ref().is_none_or(|(bd, _)| d < *bd) {
                best = Some((d, lanes));
            }
        }
        let lanes = best.map(|b| b.1).unwrap_or_default();
        out[i] = Some(Route {
            lanes,
            swath,
            start: starts[i],
            theta_max,
        });
    }
    out.into_iter()
        .map(|r| r.expect("every agent has a slab"))
        .collect()
}

/// Among obstacles (docs/model.md §14.1): each lane cut to the pieces
/// whose points are all `free`, sampled every `step` m along it (ends
/// included); pieces shorter than `min_len` are dropped. The pieces keep
/// their lane's direction and order, so the route flies a lane's pieces one
/// after another and routes round the solids between them (the connector).
/// With no piece left anywhere, the route is the single point `start`.
pub fn split_lanes(
    lanes: &[Lane],
    step: f64,
    min_len: f64,
    start: [f64; 3],
    free: impl Fn([f64; 3]) -> bool,
) -> Vec<Lane> {
    let mut out = Vec::new();
    for &(a, b) in lanes {
        let len = dist2(a, b).sqrt();
        let n = (len / step).ceil().max(1.0) as usize;
        let at = |k: usize| {
            let s = k as f64 / n as f64;
            [
                a[0] + s * (b[0] - a[0]),
                a[1] + s * (b[1] - a[1]),
                a[2] + s * (b[2] - a[2]),
            ]
        };
        let mut run: Option<usize> = None;
        for k in 0..=n + 1 {
            let ok = k <= n && free(at(k));
            match (run, ok) {
                (None, true) => run = Some(k),
                (Some(k0), false) => {
                    let (p, q) = (at(k0), at(k - 1));
                    if dist2(p, q).sqrt() >= min_len {
                        out.push((p, q));
                    }
                    run = None;
                }
                _ => {}
            }
        }
    }
    if out.is_empty() {
        out.push((start, start));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const PAPER: SwathSensor = SwathSensor {
        range: 10.0,
        half_angle: std::f64::consts::FRAC_PI_2,
        target: 0.5,
        max_speed: 10.0,
        dt: 0.1,
    };

    #[test]
    fn the_swath_integral_falls_to_zero_at_the_range() {
        let s = PAPER;
        let i0 = swath_integral(s.range, s.half_angle, 0.0);
        // On the axis the point is seen over [0, R] ahead: ∫₀ᴿ S(x, φ = 0) dx.
        let sensor = Sensor {
            p: [0.0; 3],
            theta: 0.0,
            psi: 0.0,
            range: 10.0,
            half_angle: s.half_angle,
        };
        let n = 100_000;
        let direct: f64 = (0..n)
            .map(|k| sensing(&sensor, [(k as f64 + 0.5) * 1e-4, 0.0, 0.0]) * 1e-4)
            .sum();
        assert!((i0 - direct).abs() < 1e-3 * direct, "{i0} vs {direct}");
        assert_eq!(swath_integral(s.range, s.half_angle, 10.0), 0.0);
        let mut last = i0;
        for k in 1..10 {
            let v = swath_integral(s.range, s.half_angle, k as f64);
            assert!(v < last, "I decreases with the offset");
            last = v;
        }
        // The time-stepped sum tends to I(d)/v as the step shrinks, and at a
        // coarse step falls below it at the rim (its worst phase).
        let (d, v) = (6.5, 5.0);
        let i = swath_integral(s.range, s.half_angle, d) / v;
        let fine = swath_sum(s.range, s.half_angle, d, v, 1e-3);
        assert!((fine - i).abs() < 2e-3 * i, "{fine} vs {i}");
        assert!(swath_sum(s.range, s.half_angle, d, v, 0.1) < i);
    }

    #[test]
    fn the_design_is_the_best_rate_and_its_inverse_agrees() {
        let s = PAPER;
        let w = s.best_reach();
        let rate = |w: f64| 2.0 * w * w * s.speed_for(w);
        for dw in [-0.2, -0.05, 0.05, 0.2] {
            assert!(rate(w) >= rate(w + dw), "w = {w} is not a maximum");
        }
        let v = s.speed_for(w);
        assert!(
            (s.reach_at(v) - w).abs() < 1e-3,
            "reach_at inverts speed_for"
        );
        let d = design(&s, None, None, None);
        assert!((d.lane_spacing - 2f64.sqrt() * w).abs() < 1e-12);
        assert!((d.speed - v).abs() < 1e-9);
        assert!(d.speed > 4.0 && d.lane_spacing > 8.0, "{d:?}");
        // A speed given: the largest spacing it affords.
        let d2 = design(&s, None, None, Some(2.0));
        assert!(d2.lane_spacing > d.lane_spacing && d2.speed == 2.0);
    }

    #[test]
    fn routes_cut_slabs_and_snake_through_them() {
        let s = PAPER;
        let sw = design(&s, None, None, None);
        let starts = [
            [80.0, 100.0, 50.0],
            [120.0, 100.0, 50.0],
            [100.0, 100.0, 50.0],
        ];
        let r = routes(
            [0.0; 3],
            [200.0, 200.0, 100.0],
            &starts,
            &[sw; 3],
            &[s; 3],
            &[true; 3],
            89f64.to_radians(),
        );
        // Agent 3 (x = 100) takes the middle slab.
        for l in &r[2].lanes {
            assert!(l.0[0] > 200.0 / 3.0 && l.0[0] < 400.0 / 3.0);
        }
        for route in &r {
            assert!(route.swath.lane_spacing <= sw.lane_spacing + 1e-12);
            assert!(route.swath.speed >= sw.speed - 1e-12);
            // Consecutive lanes join: each starts within one spacing of the last's end.
            for w in route.lanes.windows(2) {
                let gap = dist2(w[0].1, w[1].0).sqrt();
                assert!(gap <= route.swath.lane_spacing.max(route.swath.layer_spacing) + 1e-9);
            }
            // Lanes along y, face to face.
            assert!(route.lanes.iter().all(|l| (l.0[1] - l.1[1]).abs() == 200.0));
            // The second pass starts where the first ended.
            let pp = route.per_pass();
            assert_eq!(route.segment(pp).to, route.segment(pp + 1).to);
        }
    }

    #[test]
    fn lanes_split_round_a_solid_keep_their_direction() {
        // A lane along x through a block at x ∈ [40, 60): two pieces, the
        // block's points left out, the sample spacing the only slack.
        let lanes = [([0.0, 5.0, 5.0], [100.0, 5.0, 5.0])];
        let free = |p: [f64; 3]| !(40.0..60.0).contains(&p[0]);
        let out = split_lanes(&lanes, 0.5, 1.0, [0.0; 3], free);
        assert_eq!(out.len(), 2, "{out:?}");
        assert_eq!(out[0].0, [0.0, 5.0, 5.0]);
        assert!((out[0].1[0] - 39.5).abs() < 1e-9 && (out[1].0[0] - 60.0).abs() < 1e-9);
        assert_eq!(out[1].1, [100.0, 5.0, 5.0]);
        // Backwards stays backwards; a lane wholly inside is dropped; none left: the start.
        let back = split_lanes(&[(lanes[0].1, lanes[0].0)], 0.5, 1.0, [0.0; 3], free);
        assert!(back[0].0[0] > back[0].1[0] && back[0].0[0] == 100.0);
        let inside = [([45.0, 0.0, 0.0], [55.0, 0.0, 0.0])];
        assert_eq!(
            split_lanes(&inside, 0.5, 1.0, [1.0; 3], free),
            vec![([1.0; 3], [1.0; 3])]
        );
    }
}
