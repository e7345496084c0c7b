//! `trajectory.csv`: each agent's recorded track (time, mode, position,
//! attitude, `ê_i`) and the pairwise distances over time; or, for the
//! convergence study, each agent's commands ([`read_commands_file`]).

use super::csv::{for_each_row, open_csv, Csv};
use super::required_file;
use crate::error::Error;
use crate::model::automaton::Mode;
use crate::output::rows::TrajectoryRow;
use std::path::Path;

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

/// Read `DIR/trajectory.csv`.
pub fn read_trajectory(dir: &Path) -> Result<Trajectory, Error> {
    crate::output::verify::check_read(dir, "trajectory.csv")?;
    let path = required_file(dir, "trajectory.csv")?;
    read_trajectory_file(&path)
}

/// Read a `trajectory.csv` file.
pub fn read_trajectory_file(path: &Path) -> Result<Trajectory, Error> {
    let mut tracks: Vec<Track> = Vec::new();
    for_each_agent_row(path, |csv, line, agent, r| {
        if agent > tracks.len() {
            tracks.push(Track::default());
        }
        let tr = &mut tracks[agent - 1];
        let t = r.t.0;
        if let Some(&last) = tr.t.last() {
            if t < last {
                return Err(csv.err(
                    line,
                    csv.col("t")?,
                    format!("time of agent {agent} goes backwards ({t} < {last})"),
                ));
            }
        }
        tr.t.push(t);
        tr.mode.push(r.mode.0);
        tr.pos.push([r.x.0, r.y.0, r.z.0]);
        tr.att.push([r.phi.0, r.theta.0, r.psi.0]);
        tr.e_hat.push(r.e_hat.0);
        Ok(())
    })?;
    Ok(Trajectory { tracks })
}

/// Open `path`, find [`TrajectoryRow`]'s columns (all but
/// [`TrajectoryRow::OPTIONAL`] required) and call `row(csv, line, agent,
/// row)` for each row, `agent` from 1 and at most one more than the agents
/// seen before (agents are numbered 1, 2, … in order of first appearance).
fn for_each_agent_row(
    path: &Path,
    mut row: impl FnMut(&Csv, usize, usize, TrajectoryRow) -> Result<(), Error>,
) -> Result<usize, Error> {
    let reader = open_csv(path)?;
    let csv = &reader.csv;
    let mut select = Vec::new();
    for &name in TrajectoryRow::columns() {
        select.push(if TrajectoryRow::OPTIONAL.contains(&name) {
            csv.columns.get(name).copied()
        } else {
            Some(csv.col(name)?)
        });
    }
    let c_agent = csv.col("agent")?;
    let mut known = 0;
    for_each_row(reader, &select, |csv, line, r: TrajectoryRow| {
        let agent = r.agent.0;
        if agent > known + 1 {
            return Err(csv.err(
                line,
                c_agent,
                format!(
                    "agent {agent} appears before agent {} (agents must be numbered 1, 2, …)",
                    known + 1
                ),
            ));
        }
        known = known.max(agent);
        row(csv, line, agent, r)
    })
}

/// One row of `trajectory.csv` as the convergence study needs it (chatter
/// and first-step bias): time, local mode or not, and the commands.
#[derive(Clone, Debug, PartialEq)]
pub struct CommandRow {
    /// Time, s.
    pub t: f64,
    /// Whether the agent was in local mode.
    pub local: bool,
    /// `(u, v, w)`, m/s.
    pub vel: [f64; 3],
    /// `(q, r, s)`, rad/s.
    pub rates: [f64; 3],
}

/// The commands of a `trajectory.csv` file, per agent (in file order), with
/// the same checks and errors as [`read_trajectory_file`].
pub fn read_commands_file(path: &Path) -> Result<Vec<Vec<CommandRow>>, Error> {
    let mut out: Vec<Vec<CommandRow>> = Vec::new();
    for_each_agent_row(path, |_, _, agent, r| {
        if agent > out.len() {
            out.push(Vec::new());
        }
        out[agent - 1].push(CommandRow {
            t: r.t.0,
            local: r.mode.0 == Mode::Local,
            vel: [r.u.0, r.v.0, r.w.0],
            rates: [r.q.0, r.r.0, r.s.0],
        });
        Ok(())
    })?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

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

    #[test]
    fn commands_are_read_with_the_same_checks() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("trajectory.csv");
        let head = "t,agent,mode,x,y,z,phi,theta,psi,u,v,w,q,r,s,e_hat\n";
        let row = |t: f64, a: usize, m: &str, u: f64| {
            format!("{t},{a},{m},1,2,3,0,0,0,{u},0,0,0,0.5,0,-1\n")
        };
        let text = [
            head.to_string(),
            row(0.0, 1, "local", 0.25),
            row(0.0, 2, "scan", -1.0),
            row(0.1, 1, "global", 0.5),
        ]
        .concat();
        std::fs::write(&p, &text).unwrap();
        let c = read_commands_file(&p).unwrap();
        assert_eq!(c.len(), 2);
        assert_eq!(
            c[0][0],
            CommandRow {
                t: 0.0,
                local: true,
                vel: [0.25, 0.0, 0.0],
                rates: [0.0, 0.5, 0.0]
            }
        );
        assert!(!c[0][1].local && !c[1][0].local);
        std::fs::write(&p, [head.to_string(), row(0.0, 2, "local", 0.0)].concat()).unwrap();
        let e = read_commands_file(&p).unwrap_err().to_string();
        assert!(
            e.contains("line 2, column agent: agent 2 appears before agent 1"),
            "{e}"
        );
        std::fs::write(&p, [head.to_string(), row(0.0, 1, "idle", 0.0)].concat()).unwrap();
        let e = read_commands_file(&p).unwrap_err().to_string();
        assert!(
            e.contains("line 2, column mode: expected local, global, scan or hold"),
            "{e}"
        );
    }
}
