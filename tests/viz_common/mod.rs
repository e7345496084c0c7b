//! Synthetic run directories with known contents, for the viz tests.
#![allow(dead_code)]

use std::fmt::Write as _;
use std::path::Path;

/// Grid of the synthetic runs: 40 × 40 × 20 m, voxel 2 m.
pub const MIN: [f64; 3] = [0.0, 0.0, 0.0];
/// Voxel edge, m.
pub const VOXEL: f64 = 2.0;
/// `(nz, ny, nx)`.
pub const SHAPE: [usize; 3] = [10, 20, 20];
/// C*.
pub const TARGET: f64 = 0.5;
/// Sensing range of every agent, m.
pub const RANGE: f64 = 6.0;
/// Body radius, m.
pub const BODY: f64 = 1.0;
/// Number of agents.
pub const N: usize = 3;
/// Records 0, 1, …, T_END s.
pub const T_END: usize = 100;

/// The block of constant Q = 0.25: voxels x 2..5, y 2..5, z 0..10 (all layers),
/// i.e. x, y ∈ [4, 10) m.
pub const BLOCK_Q: f32 = 0.25;
/// A second block, Q = 0.75: voxels x 14..17, y 2..5 (x ∈ [28, 34) m, y ∈ [4, 10) m).
pub const BLOCK2_Q: f32 = 0.75;

/// The synthetic field: a gradient, the two constant blocks.
pub fn field() -> Vec<f32> {
    let [nz, ny, nx] = SHAPE;
    let mut f = vec![0.0f32; nz * ny * nx];
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let v = if (2..5).contains(&i) && (2..5).contains(&j) {
                    BLOCK_Q
                } else if (14..17).contains(&i) && (2..5).contains(&j) {
                    BLOCK2_Q
                } else {
                    // 0 … 1.2 across x and y, a little z dependence.
                    0.6 * (i as f32 / nx as f32 + j as f32 / ny as f32) + 0.01 * k as f32
                };
                f[(k * ny + j) * nx + i] = v;
            }
        }
    }
    f
}

/// `E/E0` of the synthetic run at `t`: exp(−t/10).
pub fn error_at(t: f64) -> f64 {
    (-t / 10.0).exp()
}

/// Final efforts of the agents: agent i (0-based) spends (1 + i/4) per second.
pub fn effort_rate(i: usize) -> f64 {
    1.0 + i as f64 / 4.0
}

/// The mode of agent `i` at time `t`.
pub fn mode_at(i: usize, t: usize) -> &'static str {
    if t < 30 + 5 * i {
        "local"
    } else {
        ["global", "scan", "hold", "local"][(t / 7 + i) % 4]
    }
}

/// Position and yaw of agent `i` at time `t`: circles of radius 8 m around
/// (20, 20) at heights 10, 6, 16 m. Agent 1 (i = 0) ends at (28, 20, 10)
/// looking along +x (yaw 0).
pub fn pose(i: usize, t: usize) -> ([f64; 3], f64) {
    let z = [10.0, 6.0, 16.0][i % 3];
    let phase = 2.0 * std::f64::consts::PI * (t as f64 - T_END as f64) / 50.0
        + i as f64 * 2.0 * std::f64::consts::PI / N as f64;
    let p = [20.0 + 8.0 * phase.cos(), 20.0 + 8.0 * phase.sin(), z];
    let yaw = if t == T_END && i == 0 {
        0.0
    } else {
        phase + std::f64::consts::FRAC_PI_2
    };
    (p, yaw)
}

/// The t_90, t_99, t_999 of [`error_at`].
pub fn milestones() -> [f64; 3] {
    [10.0 * 10f64.ln(), 10.0 * 100f64.ln(), 10.0 * 1000f64.ln()]
}

/// The summary.json text: every key `covsim run` writes.
pub fn summary_json() -> String {
    let [t90, t99, t999] = milestones();
    let agents: Vec<String> = (0..N)
        .map(|i| {
            format!(
                r#"{{"effort": {}, "weighted_effort": 0.0, "time_in_mode": {{"local": 40, "global": 20, "scan": 20, "hold": 20}}, "mode_switches": 10}}"#,
                effort_rate(i) * T_END as f64
            )
        })
        .collect();
    let params: Vec<String> = (0..N)
        .map(|_| format!(r#"{{"range": {RANGE}, "body_radius": {BODY}, "half_angle_deg": 90.0}}"#))
        .collect();
    format!(
        r#"{{
  "backend": "cpu", "adapter": "test", "scene": "synthetic.toml", "version": "0",
  "steps": 1000, "sim_time": {T_END}.0, "wall_seconds": 1.5, "error_norm_final": {},
  "t_90": {t90}, "t_99": {t99}, "t_999": {t999}, "t_full": null,
  "min_separation_margin": 3.5, "collisions": 0, "first_collision": null,
  "contact_filter_steps": 0, "waypoint_reselections": 0, "error_rises": 0,
  "first_error_rise": null, "stop_reason": "t_max",
  "target": {TARGET}, "quadrature": "byparts",
  "grid": {{"min": [0.0, 0.0, 0.0], "voxel": {VOXEL}, "shape": [{}, {}, {}]}},
  "agents_params": [{}],
  "agents": [{}]
}}"#,
        error_at(T_END as f64),
        SHAPE[0],
        SHAPE[1],
        SHAPE[2],
        params.join(", "),
        agents.join(", ")
    )
}

/// Write a complete synthetic run directory into `dir`.
pub fn write_run(dir: &Path) {
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(dir.join("summary.json"), summary_json()).unwrap();
    let mut m = String::from("t,error_norm,min_separation_margin");
    for i in 1..=N {
        let _ = write!(m, ",mode_{i},effort_{i}");
    }
    m.push('\n');
    for t in 0..=T_END {
        let _ = write!(m, "{t},{},3.5", error_at(t as f64));
        for i in 0..N {
            let _ = write!(m, ",{},{}", mode_at(i, t), effort_rate(i) * t as f64);
        }
        m.push('\n');
    }
    std::fs::write(dir.join("metrics.csv"), m).unwrap();
    let mut tr = String::from("t,agent,mode,x,y,z,phi,theta,psi,u,v,w,q,r,s,e_hat\n");
    for t in 0..=T_END {
        for i in 0..N {
            let (p, yaw) = pose(i, t);
            let _ = writeln!(
                tr,
                "{t},{},{},{},{},{},0,0,{yaw},1,0,0,0,0,0.1,-1",
                i + 1,
                mode_at(i, t),
                p[0],
                p[1],
                p[2]
            );
        }
    }
    std::fs::write(dir.join("trajectory.csv"), tr).unwrap();
    covsim::viz::write_npy(&dir.join("field.npy"), &field(), SHAPE).unwrap();
}

/// Number of distinct RGB colours of an image.
pub fn distinct_colors(img: &image::RgbaImage) -> usize {
    let mut set = std::collections::HashSet::new();
    for p in img.pixels() {
        set.insert([p.0[0], p.0[1], p.0[2]]);
    }
    set.len()
}

/// Fraction of pixels that are not white.
pub fn non_white_fraction(img: &image::RgbaImage) -> f64 {
    let n = img
        .pixels()
        .filter(|p| p.0[0] < 250 || p.0[1] < 250 || p.0[2] < 250)
        .count();
    n as f64 / (img.width() * img.height()) as f64
}

/// Decode a PNG file.
pub fn load_png(path: &Path) -> image::RgbaImage {
    image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgba8()
}

/// Copy `file` into `$COVSIM_VIZ_KEEP/name` when that variable is set, to
/// look at test pictures by eye.
pub fn keep(file: &Path, name: &str) {
    if let Some(dir) = std::env::var_os("COVSIM_VIZ_KEEP") {
        let dir = std::path::PathBuf::from(dir);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::copy(file, dir.join(name)).unwrap();
    }
}
