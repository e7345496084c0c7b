//! Reading a run directory written by `covsim run` (docs/model.md §10) robustly.
//!
//! Every reader checks what it needs and reports a missing or malformed file
//! or key as [`Error::Input`] naming the file, the key (or `line N, column C`)
//! and what is wrong, so that the CLI exits 2 with one line and never panics.
//!
//! - [`read_summary`]: `summary.json` → [`Summary`] (the `grid`, `target` and
//!   `agents_params` extras are optional here; [`Summary::grid`] etc. demand them).
//! - [`read_metrics`]: `metrics.csv` → [`Metrics`] (columns by name, any order).
//! - [`read_trajectory`]: `trajectory.csv` → [`Trajectory`], one track per agent.
//! - [`read_npy_field`] / [`read_field`]: a `(nz, ny, nx)` float32 `.npy`.
//! - [`list_snapshots`]: `snapshots/field_t*.npy`, sorted by time.

use crate::error::Error;
use serde_json::Value;
use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};

pub use crate::model::automaton::Mode;

/// The voxel grid as recorded in `summary.json` (`"grid"`).
#[derive(Clone, Debug, PartialEq)]
pub struct GridInfo {
    /// Lower corner of the domain, m.
    pub min: [f64; 3],
    /// Voxel edge `h`, m.
    pub voxel: f64,
    /// `(nz, ny, nx)`, the layout of `field.npy`.
    pub shape: [usize; 3],
}

impl GridInfo {
    /// Upper corner of the domain, m.
    pub fn max(&self) -> [f64; 3] {
        [
            self.min[0] + self.shape[2] as f64 * self.voxel,
            self.min[1] + self.shape[1] as f64 * self.voxel,
            self.min[2] + self.shape[0] as f64 * self.voxel,
        ]
    }

    /// Voxel count along world axis `a` (0 = x, 1 = y, 2 = z).
    pub fn n(&self, a: usize) -> usize {
        self.shape[2 - a]
    }
}

/// One agent's sensing and body parameters (`"agents_params"`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AgentParams {
    /// Sensing range `R`, m.
    pub range: f64,
    /// Body radius `r`, m.
    pub body_radius: f64,
    /// Half-angle `α`, degrees.
    pub half_angle_deg: f64,
}

/// One agent's totals from `summary.json` (`"agents"`).
#[derive(Clone, Debug, PartialEq)]
pub struct AgentSummary {
    /// `∫ |u|+|v|+|w|+|r|+|s| dt`.
    pub effort: f64,
    /// `Γ_i` (weighted effort), if recorded.
    pub weighted_effort: Option<f64>,
    /// Seconds spent in each mode, in [`Mode::ALL`] order, if recorded.
    pub time_in_mode: Option<[f64; 4]>,
    /// Number of mode switches, if recorded.
    pub mode_switches: Option<u64>,
}

/// What the viz module uses of `summary.json`.
#[derive(Clone, Debug, PartialEq)]
pub struct Summary {
    /// The file it came from (for error messages).
    pub path: PathBuf,
    /// `backend` (`cpu`/`gpu`), if recorded.
    pub backend: Option<String>,
    /// Simulated time, s, if recorded.
    pub sim_time: Option<f64>,
    /// Wall-clock seconds of the run.
    pub wall_seconds: f64,
    /// Final `E/E0`, if recorded.
    pub error_norm_final: Option<f64>,
    /// First time `E/E0 ≤ 0.1`.
    pub t_90: Option<f64>,
    /// First time `E/E0 ≤ 0.01`.
    pub t_99: Option<f64>,
    /// First time `E/E0 ≤ 0.001`.
    pub t_999: Option<f64>,
    /// First time `E/E0 ≤ 1e-10`.
    pub t_full: Option<f64>,
    /// Min over time and pairs of `d_ij − r_i − r_j`, if recorded.
    pub min_separation_margin: Option<f64>,
    /// Number of collisions, if recorded.
    pub collisions: Option<u64>,
    /// Per-agent totals.
    pub agents: Vec<AgentSummary>,
    grid: Option<GridInfo>,
    target: Option<f64>,
    agents_params: Option<Vec<AgentParams>>,
}

impl Summary {
    /// The grid; an input error naming `summary.json` and `grid` when absent.
    pub fn grid(&self) -> Result<&GridInfo, Error> {
        self.grid.as_ref().ok_or_else(|| {
            Error::input(
                &self.path,
                "grid",
                "missing (expected {\"min\": [x, y, z], \"voxel\": h, \"shape\": [nz, ny, nx]})",
            )
        })
    }

    /// `C*`; an input error when absent.
    pub fn target(&self) -> Result<f64, Error> {
        self.target
            .ok_or_else(|| Error::input(&self.path, "target", "missing (expected the C* number)"))
    }

    /// Per-agent parameters; an input error when absent.
    pub fn agents_params(&self) -> Result<&[AgentParams], Error> {
        self.agents_params.as_deref().ok_or_else(|| {
            Error::input(
                &self.path,
                "agents_params",
                "missing (expected a list of {\"range\", \"body_radius\", \"half_angle_deg\"})",
            )
        })
    }

    /// The milestone times `[t_90, t_99, t_999, t_full]`.
    pub fn milestones(&self) -> [Option<f64>; 4] {
        [self.t_90, self.t_99, self.t_999, self.t_full]
    }

    /// Each agent's effort as a fraction of the largest (0 when all are 0).
    pub fn effort_fractions(&self) -> Vec<f64> {
        fractions(self.agents.iter().map(|a| a.effort))
    }
}

/// Each value over the largest (all 0 when the largest is not positive).
pub fn fractions(values: impl IntoIterator<Item = f64>) -> Vec<f64> {
    let v: Vec<f64> = values.into_iter().collect();
    let peak = v.iter().cloned().fold(0.0_f64, f64::max);
    v.iter()
        .map(|x| if peak > 0.0 { x / peak } else { 0.0 })
        .collect()
}

/// `metrics.csv`: one row per record.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Metrics {
    /// Times, s.
    pub t: Vec<f64>,
    /// `E/E0`.
    pub error_norm: Vec<f64>,
    /// `min_ij d_ij − r_i − r_j` (NaN where not written, e.g. one agent).
    pub min_separation_margin: Vec<f64>,
    /// `modes[i][k]`: agent `i + 1`'s mode at row `k`.
    pub modes: Vec<Vec<Mode>>,
    /// `effort[i][k]`: agent `i + 1`'s cumulative effort at row `k`.
    pub effort: Vec<Vec<f64>>,
}

impl Metrics {
    /// Number of agents (the `mode_i`/`effort_i` column pairs).
    pub fn n_agents(&self) -> usize {
        self.modes.len()
    }
}

/// One agent's recorded track from `trajectory.csv`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Track {
    /// Times, s (non-decreasing).
    pub t: Vec<f64>,
    /// Mode at each time.
    pub mode: Vec<Mode>,
    /// Position `(x, y, z)`, m.
    pub pos: Vec<[f64; 3]>,
    /// Attitude `(Φ, Θ, Ψ)`, rad.
    pub att: Vec<[f64; 3]>,
    /// `ê_i`.
    pub e_hat: Vec<f64>,
}

impl Track {
    /// Index of the record nearest in time to `t` (`None` for an empty track).
    pub fn nearest(&self, t: f64) -> Option<usize> {
        if self.t.is_empty() {
            return None;
        }
        let k = self.t.partition_point(|&x| x < t);
        if k == 0 {
            return Some(0);
        }
        if k >= self.t.len() {
            return Some(self.t.len() - 1);
        }
        Some(if (self.t[k] - t).abs() < (t - self.t[k - 1]).abs() {
            k
        } else {
            k - 1
        })
    }
}

/// `(times, pairs, d)` of [`Trajectory::pairwise_distances`].
pub type PairDistances = (Vec<f64>, Vec<(usize, usize)>, Vec<Vec<f64>>);

/// `trajectory.csv`: `tracks[i]` is agent `i + 1`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Trajectory {
    /// One track per agent, numbered from 1 in the file.
    pub tracks: Vec<Track>,
}

impl Trajectory {
    /// Pairwise distances over time: `(times, pairs, d)` with `d[p][k]` the
    /// distance of pair `pairs[p] = (i, j)` (0-based, `i < j`) at `times[k]`.
    /// Uses the times at which every agent has a record (matched within 1 µs).
    pub fn pairwise_distances(&self) -> PairDistances {
        let n = self.tracks.len();
        let mut pairs = Vec::new();
        for i in 0..n {
            for j in i + 1..n {
                pairs.push((i, j));
            }
        }
        let mut times = Vec::new();
        let mut d = vec![Vec::new(); pairs.len()];
        if n < 2 {
            return (times, pairs, d);
        }
        let mut cursor = vec![0usize; n];
        'rows: for k0 in 0..self.tracks[0].t.len() {
            let t = self.tracks[0].t[k0];
            let mut idx = vec![k0; n];
            for a in 1..n {
                let tr = &self.tracks[a];
                while cursor[a] < tr.t.len() && tr.t[cursor[a]] < t - 1e-6 {
                    cursor[a] += 1;
                }
                if cursor[a] >= tr.t.len() || (tr.t[cursor[a]] - t).abs() > 1e-6 {
                    continue 'rows;
                }
                idx[a] = cursor[a];
            }
            times.push(t);
            for (p, &(i, j)) in pairs.iter().enumerate() {
                let a = self.tracks[i].pos[idx[i]];
                let b = self.tracks[j].pos[idx[j]];
                d[p].push(
                    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt(),
                );
            }
        }
        (times, pairs, d)
    }
}

/// A field snapshot file and its time.
#[derive(Clone, Debug, PartialEq)]
pub struct Snapshot {
    /// Simulated time, s (from the file name).
    pub t: f64,
    /// The `.npy` file.
    pub path: PathBuf,
}

/// Check that `dir` is a directory (input error otherwise).
pub fn check_dir(dir: &Path) -> Result<(), Error> {
    if dir.is_dir() {
        Ok(())
    } else if dir.exists() {
        Err(Error::input(dir, "-", "not a directory"))
    } else {
        Err(Error::input(
            dir,
            "-",
            "no such run directory (make one with `covsim run SCENE --out DIR`)",
        ))
    }
}

fn required_file(dir: &Path, name: &str) -> Result<PathBuf, Error> {
    check_dir(dir)?;
    let p = dir.join(name);
    if p.is_file() {
        Ok(p)
    } else {
        Err(Error::input(
            &p,
            "-",
            "missing from the run directory (written by `covsim run`)",
        ))
    }
}

fn read_text(path: &Path) -> Result<String, Error> {
    std::fs::read_to_string(path).map_err(|e| match e.kind() {
        std::io::ErrorKind::InvalidData => Error::input(path, "-", "not UTF-8 text"),
        _ => Error::io(path, e),
    })
}

// ---------------------------------------------------------------- summary.json

struct Json<'a> {
    path: &'a Path,
}

impl<'a> Json<'a> {
    fn err(&self, key: &str, msg: impl Into<String>) -> Error {
        Error::input(self.path, key, msg)
    }
    fn field<'v>(&self, v: &'v Value, key: &str, name: &str) -> Result<&'v Value, Error> {
        v.get(name).ok_or_else(|| self.err(key, "missing"))
    }
    fn num(&self, v: &Value, key: &str) -> Result<f64, Error> {
        match v.as_f64() {
            Some(x) if x.is_finite() => Ok(x),
            _ => Err(self.err(key, format!("expected a finite number, found {v}"))),
        }
    }
    fn opt_num(&self, v: &Value, key: &str) -> Result<Option<f64>, Error> {
        if v.is_null() {
            Ok(None)
        } else {
            self.num(v, key).map(Some)
        }
    }
    fn uint(&self, v: &Value, key: &str) -> Result<u64, Error> {
        v.as_u64()
            .ok_or_else(|| self.err(key, format!("expected a non-negative integer, found {v}")))
    }
    fn array<'v>(&self, v: &'v Value, key: &str, len: Option<usize>) -> Result<&'v [Value], Error> {
        let a = v
            .as_array()
            .ok_or_else(|| self.err(key, format!("expected a list, found {v}")))?;
        if let Some(n) = len {
            if a.len() != n {
                return Err(self.err(key, format!("expected {n} entries, found {}", a.len())));
            }
        }
        Ok(a)
    }
    /// An optional member: absent or null → None.
    fn member<'v>(&self, v: &'v Value, name: &str) -> Option<&'v Value> {
        v.get(name).filter(|x| !x.is_null())
    }
}

/// Read `DIR/summary.json`.
pub fn read_summary(dir: &Path) -> Result<Summary, Error> {
    let path = required_file(dir, "summary.json")?;
    let text = read_text(&path)?;
    parse_summary(&path, &text)
}

/// Parse the text of a `summary.json` (`path` names it in errors).
pub fn parse_summary(path: &Path, text: &str) -> Result<Summary, Error> {
    let j = Json { path };
    let v: Value = serde_json::from_str(text)
        .map_err(|e| Error::input(path, "-", format!("not valid JSON: {e}")))?;
    if !v.is_object() {
        return Err(j.err("-", "expected a JSON object at the top level"));
    }
    let mut t = [None; 4];
    for (slot, key) in t.iter_mut().zip(["t_90", "t_99", "t_999", "t_full"]) {
        *slot = j.opt_num(j.field(&v, key, key)?, key)?;
    }
    let wall_seconds = j.num(j.field(&v, "wall_seconds", "wall_seconds")?, "wall_seconds")?;
    let agents_v = j.array(j.field(&v, "agents", "agents")?, "agents", None)?;
    if agents_v.is_empty() {
        return Err(j.err("agents", "empty list"));
    }
    let mut agents = Vec::with_capacity(agents_v.len());
    for (i, a) in agents_v.iter().enumerate() {
        let key = |k: &str| format!("agents[{i}].{k}");
        let effort = j.num(j.field(a, &key("effort"), "effort")?, &key("effort"))?;
        let weighted_effort = match j.member(a, "weighted_effort") {
            Some(x) => Some(j.num(x, &key("weighted_effort"))?),
            None => None,
        };
        let time_in_mode = match j.member(a, "time_in_mode") {
            Some(x) => {
                let mut m = [0.0; 4];
                for mode in Mode::ALL {
                    let k = format!("{}.{}", key("time_in_mode"), mode);
                    m[mode.index()] = match x.get(mode.as_str()) {
                        Some(y) => j.num(y, &k)?,
                        None => 0.0,
                    };
                }
                Some(m)
            }
            None => None,
        };
        let mode_switches = match j.member(a, "mode_switches") {
            Some(x) => Some(j.uint(x, &key("mode_switches"))?),
            None => None,
        };
        agents.push(AgentSummary {
            effort,
            weighted_effort,
            time_in_mode,
            mode_switches,
        });
    }
    let grid = match j.member(&v, "grid") {
        Some(g) => {
            let min_v = j.array(j.field(g, "grid.min", "min")?, "grid.min", Some(3))?;
            let mut min = [0.0; 3];
            for (k, x) in min_v.iter().enumerate() {
                min[k] = j.num(x, &format!("grid.min[{k}]"))?;
            }
            let voxel = j.num(j.field(g, "grid.voxel", "voxel")?, "grid.voxel")?;
            if voxel <= 0.0 {
                return Err(j.err("grid.voxel", format!("must be positive, found {voxel}")));
            }
            let shape_v = j.array(j.field(g, "grid.shape", "shape")?, "grid.shape", Some(3))?;
            let mut shape = [0usize; 3];
            for (k, x) in shape_v.iter().enumerate() {
                let key = format!("grid.shape[{k}]");
                let n = j.uint(x, &key)?;
                if n == 0 {
                    return Err(j.err(&key, "must be positive"));
                }
                shape[k] = n as usize;
            }
            Some(GridInfo { min, voxel, shape })
        }
        None => None,
    };
    let target = match j.member(&v, "target") {
        Some(x) => {
            let c = j.num(x, "target")?;
            if c <= 0.0 {
                return Err(j.err("target", format!("must be positive, found {c}")));
            }
            Some(c)
        }
        None => None,
    };
    let agents_params = match j.member(&v, "agents_params") {
        Some(x) => {
            let list = j.array(x, "agents_params", Some(agents.len()))?;
            let mut out = Vec::with_capacity(list.len());
            for (i, p) in list.iter().enumerate() {
                let get = |name: &str| -> Result<f64, Error> {
                    let key = format!("agents_params[{i}].{name}");
                    let x = j.num(j.field(p, &key, name)?, &key)?;
                    if x < 0.0 {
                        return Err(j.err(&key, format!("must not be negative, found {x}")));
                    }
                    Ok(x)
                };
                out.push(AgentParams {
                    range: get("range")?,
                    body_radius: get("body_radius")?,
                    half_angle_deg: get("half_angle_deg")?,
                });
            }
            Some(out)
        }
        None => None,
    };
    let opt = |name: &str| -> Result<Option<f64>, Error> {
        match j.member(&v, name) {
            Some(x) => j.num(x, name).map(Some),
            None => Ok(None),
        }
    };
    Ok(Summary {
        path: path.to_path_buf(),
        backend: v.get("backend").and_then(|b| b.as_str()).map(str::to_owned),
        sim_time: opt("sim_time")?,
        wall_seconds,
        error_norm_final: opt("error_norm_final")?,
        t_90: t[0],
        t_99: t[1],
        t_999: t[2],
        t_full: t[3],
        min_separation_margin: opt("min_separation_margin")?,
        collisions: match j.member(&v, "collisions") {
            Some(x) => Some(j.uint(x, "collisions")?),
            None => None,
        },
        agents,
        grid,
        target,
        agents_params,
    })
}

// ------------------------------------------------------------------------ CSV

/// A CSV file read as a header and rows of fields (no quoting: covsim writes none).
struct Csv {
    path: PathBuf,
    columns: HashMap<String, usize>,
    header: Vec<String>,
}

impl Csv {
    fn col(&self, name: &str) -> Result<usize, Error> {
        self.columns.get(name).copied().ok_or_else(|| {
            Error::input(
                &self.path,
                name,
                format!("column missing (header: {})", self.header.join(",")),
            )
        })
    }
    fn err(&self, line: usize, col: usize, msg: impl Into<String>) -> Error {
        let name = self.header.get(col).map(String::as_str).unwrap_or("?");
        Error::input(&self.path, format!("line {line}, column {name}"), msg)
    }
    fn num(&self, fields: &[&str], line: usize, col: usize) -> Result<f64, Error> {
        let s = fields[col].trim();
        match s.parse::<f64>() {
            Ok(x) if x.is_finite() => Ok(x),
            Ok(x) => Err(self.err(line, col, format!("expected a finite number, found {x}"))),
            Err(_) => Err(self.err(line, col, format!("expected a number, found {s:?}"))),
        }
    }
    /// A number where `inf`/`nan`/empty are tolerated (read as NaN or ±inf).
    fn lenient(&self, fields: &[&str], col: usize) -> f64 {
        fields[col].trim().parse::<f64>().unwrap_or(f64::NAN)
    }
    fn mode(&self, fields: &[&str], line: usize, col: usize) -> Result<Mode, Error> {
        Mode::parse(fields[col]).ok_or_else(|| {
            self.err(
                line,
                col,
                format!(
                    "expected local, global, scan or hold, found {:?}",
                    fields[col].trim()
                ),
            )
        })
    }
}

/// An open CSV whose header has been read.
struct CsvReader {
    csv: Csv,
    lines: std::io::Lines<BufReader<std::fs::File>>,
}

/// Open a CSV and read its header.
fn open_csv(path: &Path) -> Result<CsvReader, Error> {
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut lines = BufReader::new(file).lines();
    let header_line = match lines.next() {
        Some(l) => l.map_err(|e| csv_io(path, e))?,
        None => return Err(Error::input(path, "-", "empty file (no header)")),
    };
    let header: Vec<String> = header_line
        .trim_start_matches('\u{feff}')
        .split(',')
        .map(|s| s.trim().to_string())
        .collect();
    let mut columns = HashMap::new();
    for (i, h) in header.iter().enumerate() {
        if columns.insert(h.clone(), i).is_some() {
            return Err(Error::input(
                path,
                h.as_str(),
                "column appears twice in the header",
            ));
        }
    }
    Ok(CsvReader {
        csv: Csv {
            path: path.to_path_buf(),
            columns,
            header,
        },
        lines,
    })
}

/// Call `row(csv, line_number, fields)` for each data row; error when none.
fn for_each_row(
    reader: CsvReader,
    mut row: impl FnMut(&Csv, usize, &[&str]) -> Result<(), Error>,
) -> Result<usize, Error> {
    let CsvReader { csv, lines } = reader;
    let path = csv.path.clone();
    let mut rows = 0;
    for (k, line) in lines.enumerate() {
        let line = line.map_err(|e| csv_io(&path, e))?;
        let line_no = k + 2;
        if line.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').collect();
        if fields.len() != csv.header.len() {
            return Err(Error::input(
                &path,
                format!("line {line_no}"),
                format!(
                    "expected {} fields as in the header, found {}",
                    csv.header.len(),
                    fields.len()
                ),
            ));
        }
        row(&csv, line_no, &fields)?;
        rows += 1;
    }
    if rows == 0 {
        return Err(Error::input(&path, "-", "no data rows"));
    }
    Ok(rows)
}

fn csv_io(path: &Path, e: std::io::Error) -> Error {
    if e.kind() == std::io::ErrorKind::InvalidData {
        Error::input(path, "-", "not UTF-8 text")
    } else {
        Error::io(path, e)
    }
}

/// Read `DIR/metrics.csv`.
pub fn read_metrics(dir: &Path) -> Result<Metrics, Error> {
    let path = required_file(dir, "metrics.csv")?;
    read_metrics_file(&path)
}

/// Read a `metrics.csv` file.
pub fn read_metrics_file(path: &Path) -> Result<Metrics, Error> {
    let reader = open_csv(path)?;
    let csv = &reader.csv;
    let (c_t, c_e, c_s) = (
        csv.col("t")?,
        csv.col("error_norm")?,
        csv.col("min_separation_margin")?,
    );
    let mut agent_cols = Vec::new();
    let mut i = 1;
    while csv.columns.contains_key(&format!("mode_{i}")) {
        agent_cols.push((
            csv.col(&format!("mode_{i}"))?,
            csv.col(&format!("effort_{i}"))?,
        ));
        i += 1;
    }
    if agent_cols.is_empty() {
        return Err(Error::input(
            path,
            "mode_1",
            "column missing (expected mode_i, effort_i for each agent i from 1)",
        ));
    }
    if csv.columns.contains_key(&format!("effort_{i}")) {
        return Err(Error::input(path, format!("mode_{i}"), "column missing"));
    }
    let mut m = Metrics {
        modes: vec![Vec::new(); agent_cols.len()],
        effort: vec![Vec::new(); agent_cols.len()],
        ..Default::default()
    };
    for_each_row(reader, |csv, line, f| {
        let t = csv.num(f, line, c_t)?;
        if let Some(&last) = m.t.last() {
            if t < last {
                return Err(csv.err(line, c_t, format!("time goes backwards ({t} < {last})")));
            }
        }
        m.t.push(t);
        m.error_norm.push(csv.num(f, line, c_e)?);
        m.min_separation_margin.push(csv.lenient(f, c_s));
        for (a, &(cm, ce)) in agent_cols.iter().enumerate() {
            m.modes[a].push(csv.mode(f, line, cm)?);
            m.effort[a].push(csv.num(f, line, ce)?);
        }
        Ok(())
    })?;
    Ok(m)
}

/// Read `DIR/trajectory.csv`.
pub fn read_trajectory(dir: &Path) -> Result<Trajectory, Error> {
    let path = required_file(dir, "trajectory.csv")?;
    read_trajectory_file(&path)
}

/// Read a `trajectory.csv` file.
pub fn read_trajectory_file(path: &Path) -> Result<Trajectory, Error> {
    const NUM: [&str; 7] = ["t", "x", "y", "z", "phi", "theta", "psi"];
    let reader = open_csv(path)?;
    let csv = &reader.csv;
    let mut c = [0usize; 7];
    for (slot, name) in c.iter_mut().zip(NUM) {
        *slot = csv.col(name)?;
    }
    let c_agent = csv.col("agent")?;
    let c_mode = csv.col("mode")?;
    let c_e = csv.columns.get("e_hat").copied();
    let mut tracks: Vec<Track> = Vec::new();
    for_each_row(reader, |csv, line, f| {
        let s = f[c_agent].trim();
        let agent: usize = match s.parse() {
            Ok(a) if a >= 1 => a,
            _ => {
                return Err(csv.err(
                    line,
                    c_agent,
                    format!("expected an agent number from 1, found {s:?}"),
                ))
            }
        };
        if agent > tracks.len() + 1 {
            return Err(csv.err(
                line,
                c_agent,
                format!(
                    "agent {agent} appears before agent {} (agents must be numbered 1, 2, …)",
                    tracks.len() + 1
                ),
            ));
        }
        if agent > tracks.len() {
            tracks.push(Track::default());
        }
        let mut v = [0.0; 7];
        for (k, &col) in c.iter().enumerate() {
            v[k] = csv.num(f, line, col)?;
        }
        let tr = &mut tracks[agent - 1];
        if let Some(&last) = tr.t.last() {
            if v[0] < last {
                return Err(csv.err(
                    line,
                    c[0],
                    format!("time of agent {agent} goes backwards ({} < {last})", v[0]),
                ));
            }
        }
        tr.t.push(v[0]);
        tr.mode.push(csv.mode(f, line, c_mode)?);
        tr.pos.push([v[1], v[2], v[3]]);
        tr.att.push([v[4], v[5], v[6]]);
        tr.e_hat
            .push(c_e.map(|ce| csv.lenient(f, ce)).unwrap_or(f64::NAN));
        Ok(())
    })?;
    Ok(Trajectory { tracks })
}

// ------------------------------------------------------------------------ npy

/// Read a `(nz, ny, nx)` float32 (or float64, converted) `.npy` in C order.
/// Returns the values and the shape `(nz, ny, nx)`.
pub fn read_npy_field(path: &Path) -> Result<(Vec<f32>, [usize; 3]), Error> {
    if !path.is_file() {
        return Err(Error::input(path, "-", "missing"));
    }
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let npy = npyz::NpyFile::new(&bytes[..])
        .map_err(|e| Error::input(path, "-", format!("not a valid .npy file: {e}")))?;
    let shape: Vec<u64> = npy.shape().to_vec();
    if shape.len() != 3 || shape.contains(&0) {
        return Err(Error::input(
            path,
            "shape",
            format!("expected a non-empty 3-D array (nz, ny, nx), found shape {shape:?}"),
        ));
    }
    if npy.order() != npyz::Order::C {
        return Err(Error::input(
            path,
            "fortran_order",
            "expected C order (fortran_order: False)",
        ));
    }
    let dims = [shape[0] as usize, shape[1] as usize, shape[2] as usize];
    let dtype = npy.dtype();
    let type_str = match &dtype {
        npyz::DType::Plain(ts) => ts.to_string(),
        other => format!("{other:?}"),
    };
    let values: Vec<f32> = if type_str.ends_with("f4") {
        npy.into_vec::<f32>()
            .map_err(|e| Error::input(path, "-", format!("truncated or unreadable data: {e}")))?
    } else if type_str.ends_with("f8") {
        npy.into_vec::<f64>()
            .map_err(|e| Error::input(path, "-", format!("truncated or unreadable data: {e}")))?
            .into_iter()
            .map(|x| x as f32)
            .collect()
    } else {
        return Err(Error::input(
            path,
            "descr",
            format!("expected float32 ('<f4'), found {type_str}"),
        ));
    };
    if values.len() != dims[0] * dims[1] * dims[2] {
        return Err(Error::input(
            path,
            "-",
            "data length does not match the shape",
        ));
    }
    Ok((values, dims))
}

/// Read `DIR/field.npy`, checking its shape against `grid` when given.
pub fn read_field(dir: &Path, grid: Option<&GridInfo>) -> Result<Vec<f32>, Error> {
    let path = required_file(dir, "field.npy")?;
    let (values, shape) = read_npy_field(&path)?;
    if let Some(g) = grid {
        if shape != g.shape {
            return Err(Error::input(
                &path,
                "shape",
                format!(
                    "shape {shape:?} does not match summary.json grid.shape {:?}",
                    g.shape
                ),
            ));
        }
    }
    Ok(values)
}

pub use crate::output::snapshots::snapshot_name;

/// The snapshots in `DIR/snapshots/`, sorted by time (empty when none).
pub fn list_snapshots(dir: &Path) -> Result<Vec<Snapshot>, Error> {
    check_dir(dir)?;
    let sdir = dir.join("snapshots");
    if !sdir.is_dir() {
        return Ok(Vec::new());
    }
    let mut out = Vec::new();
    for entry in std::fs::read_dir(&sdir).map_err(|e| Error::io(&sdir, e))? {
        let entry = entry.map_err(|e| Error::io(&sdir, e))?;
        let name = entry.file_name();
        let Some(name) = name.to_str() else { continue };
        let Some(stem) = name
            .strip_prefix("field_t")
            .and_then(|s| s.strip_suffix(".npy"))
        else {
            continue;
        };
        match stem.parse::<f64>() {
            Ok(t) if t.is_finite() => out.push(Snapshot {
                t,
                path: entry.path(),
            }),
            _ => {
                return Err(Error::input(
                    entry.path(),
                    "-",
                    "snapshot name must be field_t<seconds>.npy",
                ))
            }
        }
    }
    out.sort_by(|a, b| a.t.total_cmp(&b.t));
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn snapshot_names() {
        assert_eq!(snapshot_name(12.5), "field_t00000012.5.npy");
        assert_eq!(snapshot_name(0.0), "field_t00000000.0.npy");
        assert_eq!(snapshot_name(27398.0), "field_t00027398.0.npy");
    }

    #[test]
    fn summary_errors_name_the_key() {
        let p = Path::new("summary.json");
        let e = parse_summary(p, "{\"t_90\": 1}").unwrap_err().to_string();
        assert!(e.contains("t_99"), "{e}");
        let e = parse_summary(p, "nope").unwrap_err().to_string();
        assert!(e.contains("JSON"), "{e}");
        let ok = r#"{"t_90": 1.5, "t_99": null, "t_999": null, "t_full": null,
            "wall_seconds": 2, "agents": [{"effort": 3}, {"effort": 6}],
            "grid": {"min": [0,0,0], "voxel": 1, "shape": [2, 3, 4]}}"#;
        let s = parse_summary(p, ok).unwrap();
        assert_eq!(s.t_90, Some(1.5));
        assert_eq!(s.effort_fractions(), vec![0.5, 1.0]);
        assert_eq!(s.grid().unwrap().max(), [4.0, 3.0, 2.0]);
        assert!(s.target().unwrap_err().to_string().contains("target"));
    }

    #[test]
    fn nearest_record() {
        let tr = Track {
            t: vec![0.0, 1.0, 2.0],
            ..Default::default()
        };
        assert_eq!(tr.nearest(-1.0), Some(0));
        assert_eq!(tr.nearest(0.4), Some(0));
        assert_eq!(tr.nearest(0.6), Some(1));
        assert_eq!(tr.nearest(9.0), Some(2));
    }
}
