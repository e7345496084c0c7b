//! Scene validation: every invalid value gets a one-line [`Error::Input`]
//! naming the file, the key and what is wrong.

use crate::model::kinematics::distance as dist;
use crate::model::quadrature::Quadrature;
use std::path::Path;

use super::ctx::Ctx;
use super::schema::{AgentKeys, SceneFile};
use super::{AgentParams, Domain, Planner, Scene, StallRule, Time, WaypointRule};
use crate::error::Error;

/// The largest field (`f32` voxels) a scene may ask for, bytes. Larger grids are
/// refused before anything is allocated.
pub const MAX_FIELD_BYTES: u64 = 12 << 30;

/// The most steps a run may take (`t_max / dt`): beyond, a run would take
/// years (at ~10⁵ steps/s for the smallest scenes).
pub const MAX_STEPS: u64 = 10_000_000_000;

/// The most agents a scene may have: each step tests every pair of agents
/// (neighbours within range, the separation monitor), so a step's cost
/// grows as N²: 1.25·10⁹ pair tests at this cap.
pub const MAX_AGENTS: usize = 50_000;

/// The largest distance an agent may move in one step, as a fraction of
/// its range `R` (docs/model.md §8, "The time step").
pub const MAX_STEP_OF_RANGE: f64 = 0.5;

/// The largest angle an agent may turn in one step, as a fraction of its
/// half-angle `α` (and at most half a radian).
pub const MAX_TURN_OF_HALF_ANGLE: f64 = 0.5;

/// Whether `x` is a whole multiple of `unit` (within rounding). The
/// tolerance is a millionth of a unit, widened only by the rounding error of
/// the quotient itself, so that a large domain cannot hide a fractional voxel.
fn whole_multiple(x: f64, unit: f64) -> bool {
    let r = x / unit;
    let tol = 1e-6f64.max(8.0 * f64::EPSILON * r.abs());
    r.is_finite() && (r - r.round()).abs() < tol && r.round() >= 1.0
}

/// Parse a TOML error into a one-line message with the line number.
fn toml_error(file: &Path, text: &str, e: &toml::de::Error, key: &str) -> Error {
    // Count bytes, not chars: a span need not fall on a char boundary.
    let line = e.span().map(|s| {
        text.as_bytes()[..s.start.min(text.len())]
            .iter()
            .filter(|&&b| b == b'\n')
            .count()
            + 1
    });
    let msg = e
        .message()
        .lines()
        .next()
        .unwrap_or("invalid TOML")
        .trim()
        .to_string();
    let msg = match line {
        Some(l) => format!("{msg} (line {l})"),
        None => msg,
    };
    Error::input(file, if key.is_empty() { "-" } else { key }, msg)
}

/// Deserialize TOML `text` read from `file` into `T` (a schema with
/// `deny_unknown_fields`): an error names the file, the dotted key and the
/// line. Scene files and sweep files are read this way.
pub fn parse_toml<T: serde::de::DeserializeOwned>(text: &str, file: &Path) -> Result<T, Error> {
    let de = toml::de::Deserializer::parse(text).map_err(|e| toml_error(file, text, &e, ""))?;
    serde_path_to_error::deserialize(de).map_err(|e| {
        let key = e.path().to_string();
        let key = if key == "." {
            String::new()
        } else {
            crate::error::agents_from_one(&key)
        };
        toml_error(file, text, e.inner(), &key)
    })
}

/// Parse and validate scene text read from `file`.
pub fn parse_scene(text: &str, file: &Path) -> Result<Scene, Error> {
    let raw: SceneFile = parse_toml(text, file)?;
    let mut scene = resolve(raw, file)?;
    // The same text read as plain TOML; it parsed above, so this cannot fail
    // but for a message.
    scene.document = text
        .parse::<toml::Table>()
        .map_err(|e| toml_error(file, text, &e, ""))?;
    Ok(scene)
}

fn resolve(raw: SceneFile, file: &Path) -> Result<Scene, Error> {
    let c = Ctx { file };
    let seed = raw.seed.unwrap_or(1);
    if seed < 0 {
        return Err(c.err("seed", format!("must not be negative, got {seed}")));
    }

    // [domain]
    let d = raw.domain.unwrap_or_default();
    let min = c.array::<3>(
        "domain.min",
        d.min
            .as_deref()
            .ok_or_else(|| c.err("domain.min", "is required"))?,
    )?;
    let max = c.array::<3>(
        "domain.max",
        d.max
            .as_deref()
            .ok_or_else(|| c.err("domain.max", "is required"))?,
    )?;
    let voxel = c.positive("domain.voxel", d.voxel.unwrap_or(1.0))?;
    // Counted in f64: the product of three axes may exceed any integer type.
    let mut voxels: f64 = 1.0;
    for a in 0..3 {
        let ext = max[a] - min[a];
        if ext <= 0.0 {
            return Err(c.err(
                "domain.max",
                format!(
                    "must exceed domain.min on axis {a} ({} ≤ {})",
                    max[a], min[a]
                ),
            ));
        }
        if !whole_multiple(ext, voxel) {
            return Err(c.err(
                "domain.voxel",
                format!("the extent {ext} m on axis {a} is not a whole number of {voxel} m voxels"),
            ));
        }
        voxels *= (ext / voxel).round();
    }
    let bytes = voxels * 4.0;
    if bytes > MAX_FIELD_BYTES as f64 {
        let count = |x: f64| {
            if x < 1e30 {
                format!("{x:.0}")
            } else {
                format!("{x:.3e}")
            }
        };
        return Err(c.err(
            "domain.voxel",
            format!(
                "{} voxels need {} bytes ({:.3e} GiB) of field, more than the {MAX_FIELD_BYTES} bytes ({} GiB) allowed",
                count(voxels),
                count(bytes),
                bytes / (1u64 << 30) as f64,
                MAX_FIELD_BYTES >> 30
            ),
        ));
    }
    let domain = Domain { min, max, voxel };

    // [coverage]
    let cov = raw.coverage.unwrap_or_default();
    let target = c.positive("coverage.target", cov.target.unwrap_or(0.5))?;
    let quadrature = match cov.quadrature.as_deref() {
        None => Quadrature::default(),
        Some(name) => Quadrature::parse(name).ok_or_else(|| {
            c.err(
                "coverage.quadrature",
                format!(
                    "unknown quadrature {name:?}; expected one of {}",
                    Quadrature::ALL
                        .map(|q| format!("{:?}", q.name()))
                        .join(", ")
                ),
            )
        })?,
    };
    let base = file.parent().unwrap_or_else(|| Path::new("."));
    let initial = cov.initial.map(|p| base.join(p));
    let grid = domain.grid();
    let obstacles = super::obstacles::resolve_obstacles(&c, raw.obstacles, &grid, base)?;
    let region = super::obstacles::resolve_region(&c, cov.region, cov.surface_depth, voxel, base)?;

    // [time]
    let t = raw.time.unwrap_or_default();
    let time = Time {
        dt: c.positive("time.dt", t.dt.unwrap_or(0.1))?,
        t_max: c.positive("time.t_max", t.t_max.unwrap_or(30000.0))?,
        stop_error: c.non_negative("time.stop_error", t.stop_error.unwrap_or(1e-10))?,
    };
    if time.t_max < time.dt {
        return Err(c.err(
            "time.dt",
            format!(
                "{} s is longer than the horizon time.t_max = {} s: the run would step past it",
                time.dt, time.t_max
            ),
        ));
    }
    let steps = (time.t_max / time.dt).ceil();
    if steps > MAX_STEPS as f64 {
        return Err(c.err(
            "time.dt",
            format!(
                "{} s steps to time.t_max = {} s are {steps:.3e} steps, more than {:.0e}",
                time.dt, time.t_max, MAX_STEPS as f64
            ),
        ));
    }

    // [planner]
    let p = raw.planner.unwrap_or_default();
    let og = p.orientation_grid.unwrap_or_else(|| vec![19, 36]);
    if og.len() != 2 {
        return Err(c.err(
            "planner.orientation_grid",
            format!("expected 2 integers, got {}", og.len()),
        ));
    }
    for (i, n) in og.iter().enumerate() {
        if !(1..=4096).contains(n) {
            return Err(c.err(
                &format!("planner.orientation_grid[{i}]"),
                format!("must be in 1..=4096, got {n}"),
            ));
        }
    }
    let theta_max_deg = c.finite("planner.theta_max_deg", p.theta_max_deg.unwrap_or(89.0))?;
    if !(theta_max_deg > 0.0 && theta_max_deg < 90.0) {
        return Err(c.err(
            "planner.theta_max_deg",
            format!("must be in (0, 90) degrees, got {theta_max_deg}"),
        ));
    }
    let planner = Planner {
        subdomain: c.positive("planner.subdomain", p.subdomain.unwrap_or(10.0))?,
        orientation_grid: [og[0] as usize, og[1] as usize],
        theta_max: theta_max_deg.to_radians(),
        u_max: c.positive("planner.u_max", p.u_max.unwrap_or(2.0))?,
        // 0 is allowed (issue 29's levels): a hold then lasts one step, the
        // guards running once per decision (docs/model.md §6).
        hold_time: c.non_negative("planner.hold_time", p.hold_time.unwrap_or(1.0))?,
        stall_time: c.positive("planner.stall_time", p.stall_time.unwrap_or(10.0))?,
        stall_distance: c
            .non_negative("planner.stall_distance", p.stall_distance.unwrap_or(0.5))?,
        stall_rule: match p.stall_rule.as_deref() {
            None | Some("on") => StallRule::On,
            Some("off") => StallRule::Off,
            Some("strict") => StallRule::Strict,
            Some(o) => {
                return Err(c.err(
                    "planner.stall_rule",
                    format!("expected \"on\", \"off\" or \"strict\", got {o:?}"),
                ))
            }
        },
        waypoint: match p.waypoint.as_deref() {
            None | Some("recompute") => WaypointRule::Recompute,
            Some("keep") => WaypointRule::Keep,
            Some(o) => {
                return Err(c.err(
                    "planner.waypoint",
                    format!("expected \"recompute\" or \"keep\", got {o:?}"),
                ))
            }
        },
    };
    if !whole_multiple(planner.subdomain, voxel) {
        return Err(c.err(
            "planner.subdomain",
            format!(
                "{} m is not a whole number of {voxel} m voxels",
                planner.subdomain
            ),
        ));
    }
    for a in 0..3 {
        if !whole_multiple(max[a] - min[a], planner.subdomain) {
            return Err(c.err(
                "planner.subdomain",
                format!(
                    "the extent {} m on axis {a} is not a whole number of {} m subdomains",
                    max[a] - min[a],
                    planner.subdomain
                ),
            ));
        }
    }

    // [agent_defaults] and [[agents]]
    let defaults = raw.agent_defaults.unwrap_or_default();
    if defaults.position.is_some() {
        return Err(c.err(
            "agent_defaults.position",
            "belongs to each [[agents]] entry, not to the defaults",
        ));
    }
    if defaults.attitude_deg.is_some() {
        return Err(c.err(
            "agent_defaults.attitude_deg",
            "belongs to each [[agents]] entry, not to the defaults",
        ));
    }
    let entries = raw.agents.unwrap_or_default();
    if entries.is_empty() {
        return Err(c.err("agents", "at least one [[agents]] entry is required"));
    }
    let mut agents = Vec::with_capacity(entries.len());
    for (i, e) in entries.iter().enumerate() {
        agents.push(resolve_agent(&c, i, e, &defaults, &domain, &planner)?);
    }

    if agents.len() > MAX_AGENTS {
        let n = agents.len() as f64;
        return Err(c.err(
            "agents",
            format!(
                "{} agents: every step tests all N(N−1)/2 = {:.2e} pairs (neighbours, separation), {:.0}× the {:.2e} of {MAX_AGENTS} agents; at most {MAX_AGENTS}",
                agents.len(),
                n * (n - 1.0) / 2.0,
                (n * (n - 1.0)) / (MAX_AGENTS as f64 * (MAX_AGENTS as f64 - 1.0)),
                MAX_AGENTS as f64 * (MAX_AGENTS as f64 - 1.0) / 2.0
            ),
        ));
    }
    check_separation(&c, &agents)?;
    check_rz(&c, &agents)?;
    check_time_step(&c, &time, &agents)?;

    // Reachability of every subdomain cube (docs/model.md §6): the farthest voxel
    // centre from a centroid must lie strictly within the smallest range.
    let r_min = agents.iter().map(|a| a.range).fold(f64::INFINITY, f64::min);
    let reach = 3f64.sqrt() * (planner.subdomain / 2.0 - voxel / 2.0);
    if reach >= r_min {
        return Err(c.err(
            "planner.subdomain",
            format!(
                "{} m cubes put voxel centres {reach:.3} m from their centroid, not within the smallest range {r_min} m (need ℓ < 2R/√3 + h)",
                planner.subdomain
            ),
        ));
    }

    let max_speed = agents
        .iter()
        .map(|a| a.max_speed)
        .fold(f64::INFINITY, f64::min);
    let controller =
        super::controller::resolve(raw.controller, file, seed as u64, time.dt, max_speed)?;

    Ok(Scene {
        source: file.to_path_buf(),
        seed: seed as u64,
        domain,
        target,
        initial,
        quadrature,
        time,
        planner,
        agents,
        obstacles,
        region,
        world: Default::default(),
        controller,
        document: toml::Table::new(),
    })
}

fn resolve_agent(
    c: &Ctx,
    i: usize,
    e: &AgentKeys,
    d: &AgentKeys,
    domain: &Domain,
    planner: &Planner,
) -> Result<AgentParams, Error> {
    // A key's name: the agent's own when it sets it, else the default's.
    let key = |k: &str, own: bool| {
        if own {
            format!("agents.{}.{k}", i + 1)
        } else {
            format!("agent_defaults.{k}")
        }
    };
    macro_rules! pick {
        ($f:ident, $def:expr) => {
            match (&e.$f, &d.$f) {
                (Some(v), _) => (v.clone(), key(stringify!($f), true)),
                (None, Some(v)) => (v.clone(), key(stringify!($f), false)),
                (None, None) => ($def, key(stringify!($f), false)),
            }
        };
    }
    let pos_v = e
        .position
        .as_deref()
        .ok_or_else(|| c.err(&format!("agents.{}.position", i + 1), "is required"))?;
    let position = c.array::<3>(&format!("agents.{}.position", i + 1), pos_v)?;
    for a in 0..3 {
        if position[a] < domain.min[a] || position[a] > domain.max[a] {
            return Err(c.err(
                &format!("agents.{}.position", i + 1),
                format!(
                    "{position:?} lies outside the domain {:?}–{:?}",
                    domain.min, domain.max
                ),
            ));
        }
    }
    let att_v = e.attitude_deg.clone().unwrap_or_else(|| vec![0.0; 3]);
    let akey = format!("agents.{}.attitude_deg", i + 1);
    let att = c.array::<3>(&akey, &att_v)?;
    let tmax = planner.theta_max.to_degrees();
    if att[1].abs() > tmax {
        return Err(c.err(
            &akey,
            format!("pitch {} is outside ±theta_max_deg = {tmax}", att[1]),
        ));
    }
    for k in [0, 2] {
        if !(-180.0..=180.0).contains(&att[k]) {
            return Err(c.err(
                &akey,
                format!("angle {} is outside [-180, 180] degrees", att[k]),
            ));
        }
    }

    let (range, k) = pick!(range, 10.0);
    let range = c.positive(&k, range)?;
    let (body_radius, k) = pick!(body_radius, 3.5);
    let body_radius = c.positive(&k, body_radius)?;
    let (ha, k) = pick!(half_angle_deg, 90.0);
    let ha = c.finite(&k, ha)?;
    if !(ha > 0.0 && ha <= 180.0) {
        return Err(c.err(&k, format!("must be in (0, 180] degrees, got {ha}")));
    }
    let (gains, k) = pick!(gains, vec![0.07, 0.07, 0.07, 0.015, 0.015]);
    let gains = c.array_nonneg::<5>(&k, &gains)?;
    let (eps, k) = pick!(eps, vec![0.05, 0.1, 0.01]);
    let eps = c.array::<3>(&k, &eps)?;
    for (j, x) in eps.iter().enumerate() {
        c.positive(&format!("{k}[{j}]"), *x)?;
    }
    let (lambda0, k) = pick!(lambda0, 0.5);
    let lambda0 = c.non_negative(&k, lambda0)?;
    let (lambda1, k) = pick!(lambda1, 1.0);
    let lambda1 = c.non_negative(&k, lambda1)?;
    let (gamma, k) = pick!(gamma, vec![0.0; 5]);
    let gamma = c.array_nonneg::<5>(&k, &gamma)?;
    let (max_speed, k) = pick!(max_speed, 10.0);
    // `inf` is the unbounded cap (issue 29's level): no speed limit at all.
    let max_speed = if max_speed == f64::INFINITY {
        max_speed
    } else {
        c.positive(&k, max_speed)?
    };
    let (max_rate, k) = pick!(max_rate, 1.0);
    let max_rate = c.positive(&k, max_rate)?;
    let rz = match (&e.rz, &d.rz) {
        (Some(v), _) => Some(c.positive(&key("rz", true), *v)?),
        (None, Some(v)) => Some(c.positive(&key("rz", false), *v)?),
        (None, None) => None,
    };
    Ok(AgentParams {
        position,
        attitude: [
            att[0].to_radians(),
            att[1].to_radians(),
            att[2].to_radians(),
        ],
        range,
        body_radius,
        half_angle: ha.to_radians(),
        gains,
        eps,
        lambda0,
        lambda1,
        gamma,
        max_speed,
        max_rate,
        rz,
    })
}

/// No two agents overlap at the start: `d_ij > r_i + r_j`. Agents are
/// binned into a uniform grid of cells of the largest `2 r`, so each is
/// compared with those in its own and the 26 neighbouring cells: linear
/// time for scenes of bounded density (the pairwise loop took 6 s for
/// 40,000 agents). The error names the later agent of the first pair in
/// file order, counting from 1.
fn check_separation(c: &Ctx, agents: &[AgentParams]) -> Result<(), Error> {
    use std::collections::HashMap;
    let cell = 2.0 * agents.iter().map(|a| a.body_radius).fold(0.0, f64::max);
    let key = |p: [f64; 3]| p.map(|x| (x / cell).floor() as i64);
    let mut grid: HashMap<[i64; 3], Vec<usize>> = HashMap::new();
    for (i, a) in agents.iter().enumerate() {
        grid.entry(key(a.position)).or_default().push(i);
    }
    // The first overlapping pair (j, i) with i < j, by j then i.
    let mut first: Option<(usize, usize, f64, f64)> = None;
    for (j, b) in agents.iter().enumerate() {
        let k = key(b.position);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(v) = grid.get(&[k[0] + dx, k[1] + dy, k[2] + dz]) else {
                        continue;
                    };
                    for &i in v.iter().filter(|&&i| i < j) {
                        let a = &agents[i];
                        let rr = a.body_radius + b.body_radius;
                        let d = dist(a.position, b.position);
                        if d <= rr && first.is_none_or(|(fj, fi, _, _)| (j, i) < (fj, fi)) {
                            first = Some((j, i, d, rr));
                        }
                    }
                }
            }
        }
        if first.is_some_and(|(fj, ..)| fj == j) {
            break;
        }
    }
    match first {
        Some((j, i, d, rr)) => Err(c.err(
            &format!("agents.{}.position", j + 1),
            format!(
                "overlaps agent {} (distance {d:.3} m ≤ r_i + r_j = {rr} m)",
                i + 1
            ),
        )),
        None => Ok(()),
    }
}

/// `R_z` of every pair lies strictly inside `(r_i + r_j, R_i)`. Agent `i`'s
/// `R_z` depends on the neighbour only through `r_j`, and both bounds are
/// hardest for the largest `r_j` (an explicit `R_z` must exceed `r_i + r_j`;
/// the default `(r_i + r_j + R_i)/2` lies inside exactly when `r_i + r_j <
/// R_i`), so checking the largest radius among the others checks every
/// pair: linear time.
fn check_rz(c: &Ctx, agents: &[AgentParams]) -> Result<(), Error> {
    if agents.len() < 2 {
        return Ok(());
    }
    // The two largest radii, for "the largest of the others".
    let mut top = [(f64::NEG_INFINITY, usize::MAX); 2];
    for (j, a) in agents.iter().enumerate() {
        if a.body_radius > top[0].0 {
            top = [(a.body_radius, j), top[0]];
        } else if a.body_radius > top[1].0 {
            top[1] = (a.body_radius, j);
        }
    }
    for (i, a) in agents.iter().enumerate() {
        let r_j = if top[0].1 == i { top[1].0 } else { top[0].0 };
        let rr = a.body_radius + r_j;
        let rz = a.rz_with(r_j);
        if !(rz > rr && rz < a.range) {
            return Err(c.err(
                &format!("agents.{}.rz", i + 1),
                format!(
                    "R_z = {rz} m must lie strictly between r_i + r_j = {rr} m and R_i = {} m",
                    a.range
                ),
            ));
        }
    }
    Ok(())
}

/// The time step must keep each step's motion small against the footprint
/// (docs/model.md §8, "The time step"): for every agent, `max_speed · dt ≤
/// R / 2` and `max_rate · dt ≤ min(α / 2, 0.5 rad)`. The deposit puts `dt S`
/// at the pose of the step's start, so a step that moves the apex more than
/// half the range, or turns the cone by more than half its half-angle,
/// leaves gaps between consecutive footprints that no finer voxel closes.
fn check_time_step(c: &Ctx, time: &Time, agents: &[AgentParams]) -> Result<(), Error> {
    let dt = time.dt;
    for (i, a) in agents.iter().enumerate() {
        let reach = MAX_STEP_OF_RANGE * a.range;
        // An unbounded cap bounds nothing: the laws' own speeds (U_max in
        // global mode, the gains in local mode) are the scene's to keep small.
        if a.max_speed.is_finite() && a.max_speed * dt > reach {
            return Err(c.err(
                "time.dt",
                format!(
                    "{dt} s lets agent {} move max_speed·dt = {} m a step, more than R/2 = {reach} m (docs/model.md §8); use time.dt ≤ {} s",
                    i + 1,
                    a.max_speed * dt,
                    reach / a.max_speed
                ),
            ));
        }
        let turn = (MAX_TURN_OF_HALF_ANGLE * a.half_angle).min(0.5);
        if a.max_rate * dt > turn {
            return Err(c.err(
                "time.dt",
                format!(
                    "{dt} s lets agent {} turn max_rate·dt = {} rad a step, more than min(α/2, 0.5 rad) = {turn} rad (docs/model.md §8); use time.dt ≤ {} s",
                    i + 1,
                    a.max_rate * dt,
                    turn / a.max_rate
                ),
            ));
        }
    }
    Ok(())
}
