//! Reading a run directory written by `covsim run` (docs/model.md §10) robustly.
//!
//! Every reader checks what it needs and reports a missing or malformed file
//! or key as [`Error::Input`] naming the file, the key (or `line N, column C`)
//! and what is wrong, so that the CLI exits 2 with one line and never panics.
//!
//! - [`read_summary`]: `summary.json` → [`Summary`], the type `covsim run`
//!   writes (`output::summary`), read with serde.
//! - [`read_metrics`]: `metrics.csv` → [`Metrics`] (columns by name, any order).
//! - [`read_trajectory`]: `trajectory.csv` → [`Trajectory`], one track per agent.
//! - [`read_npy_field`] / [`read_field`]: a `(nz, ny, nx)` float32 `.npy`,
//!   read by [`crate::scene::npy`], the one npy reader.
//! - [`list_snapshots`]: `snapshots/field_t*.npy`, sorted by time.

use crate::error::Error;
use crate::scene::npy::read_f32;
use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};

pub use crate::model::automaton::Mode;
pub use crate::output::summary::{AgentParamsSummary, AgentSummary, GridSummary, Summary};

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

/// Read `DIR/summary.json` ([`Summary::read`]).
pub fn read_summary(dir: &Path) -> Result<Summary, Error> {
    Summary::read(&required_file(dir, "summary.json")?)
}

/// Check that `DIR/trajectory.csv` has as many agents as `DIR/summary.json`
/// lists (an input error naming `summary.json` and `agents_params` otherwise).
pub fn check_agent_count(dir: &Path, summary: &Summary, traj: &Trajectory) -> Result<(), Error> {
    let n = summary.agents_params.len();
    if n == traj.tracks.len() {
        return Ok(());
    }
    Err(Error::input(
        dir.join("summary.json"),
        "agents_params",
        format!("lists {n} agents, trajectory.csv has {}", traj.tracks.len()),
    ))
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

/// Read a `(nz, ny, nx)` float32 `.npy` in C order with the project's one
/// npy reader ([`crate::scene::npy::read_f32`]): the values and the shape.
/// Anything else is an input error naming the file.
pub fn read_npy_field(path: &Path) -> Result<(Vec<f32>, [usize; 3]), Error> {
    if !path.exists() {
        return Err(Error::input(path, "-", "missing"));
    }
    let (shape, values) = read_f32(path).map_err(|m| Error::input(path, "-", m))?;
    match shape[..] {
        [nz, ny, nx] if nz > 0 && ny > 0 && nx > 0 => Ok((values, [nz, ny, nx])),
        _ => Err(Error::input(
            path,
            "shape",
            format!("expected a non-empty 3-D array (nz, ny, nx), found shape {shape:?}"),
        )),
    }
}

/// Read `DIR/field.npy`, checking its shape against `grid` when given.
pub fn read_field(dir: &Path, grid: Option<&GridSummary>) -> Result<Vec<f32>, Error> {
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
    fn fields_go_through_the_one_npy_reader() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f.npy");
        crate::output::npy::write_f32(&p, &[2, 3, 4], &[0.5; 24]).unwrap();
        assert_eq!(read_npy_field(&p).unwrap(), (vec![0.5; 24], [2, 3, 4]));
        let msg = |p: &Path| read_npy_field(p).unwrap_err().to_string();
        crate::output::npy::write_f32(&p, &[6, 4], &[0.5; 24]).unwrap();
        assert!(msg(&p).contains("f.npy: shape: expected a non-empty 3-D array"));
        crate::output::npy::write_f32(&p, &[0, 3, 4], &[]).unwrap();
        assert!(msg(&p).contains("f.npy: shape:"));
        // The reader's own refusals: float64, a header the data cannot fill.
        let mut f64_npy = Vec::new();
        {
            use npyz::WriterBuilder;
            let mut w = npyz::WriteOptions::new()
                .default_dtype()
                .shape(&[2, 3, 4])
                .writer(&mut f64_npy)
                .begin_nd()
                .unwrap();
            w.extend([0.5f64; 24]).unwrap();
            w.finish().unwrap();
        }
        std::fs::write(&p, &f64_npy).unwrap();
        assert!(msg(&p).contains("float32"), "{}", msg(&p));
        crate::output::npy::write_f32(&p, &[2, 3, 4], &[0.5; 24]).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        std::fs::write(&p, &bytes[..bytes.len() - 8]).unwrap();
        assert!(
            msg(&p).starts_with(&format!("{}: -: ", p.display())),
            "{}",
            msg(&p)
        );
        assert!(msg(&dir.path().join("nope.npy")).ends_with("nope.npy: -: missing"));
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
