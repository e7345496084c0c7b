//! `metrics.csv` and `trajectory.csv`, streamed as the run goes.

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::error::Error;
use crate::sim::state::SimState;

/// The two CSV streams of a run.
pub struct Records {
    metrics: BufWriter<File>,
    trajectory: BufWriter<File>,
    paths: [PathBuf; 2],
}

fn open(path: &Path, append: bool) -> Result<BufWriter<File>, Error> {
    let f = if append {
        OpenOptions::new().append(true).open(path)
    } else {
        File::create(path)
    }
    .map_err(|e| Error::io(path, e))?;
    Ok(BufWriter::with_capacity(1 << 16, f))
}

/// Format a float for CSV: shortest round-trip representation.
fn f(x: f64) -> String {
    if x.is_finite() {
        format!("{x}")
    } else {
        String::new()
    }
}

impl Records {
    /// Create (or, with `append`, reopen) the files in `dir` for `n` agents.
    pub fn create(dir: &Path, n: usize, append: bool) -> Result<Records, Error> {
        let mp = dir.join("metrics.csv");
        let tp = dir.join("trajectory.csv");
        let mut r = Records {
            metrics: open(&mp, append)?,
            trajectory: open(&tp, append)?,
            paths: [mp, tp],
        };
        if !append {
            let mut h = String::from("t,error_norm,min_separation_margin");
            for i in 1..=n {
                h.push_str(&format!(",mode_{i},effort_{i}"));
            }
            writeln!(r.metrics, "{h}").map_err(|e| Error::io(&r.paths[0], e))?;
            writeln!(
                r.trajectory,
                "t,agent,mode,x,y,z,phi,theta,psi,u,v,w,q,r,s,e_hat"
            )
            .map_err(|e| Error::io(&r.paths[1], e))?;
        }
        Ok(r)
    }

    /// Append the rows of time `st.t` (state at `t`, command over `[t, t+dt)`).
    pub fn record(&mut self, st: &SimState, margin: f64) -> Result<(), Error> {
        let mut m = format!("{},{},{}", f(st.t), f(st.error_norm()), f(margin));
        for a in &st.agents {
            m.push_str(&format!(",{},{}", a.mode.name(), f(a.effort)));
        }
        writeln!(self.metrics, "{m}").map_err(|e| Error::io(&self.paths[0], e))?;
        for (i, a) in st.agents.iter().enumerate() {
            let c = &a.cmd;
            writeln!(
                self.trajectory,
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                f(st.t),
                i + 1,
                a.mode.name(),
                f(a.p[0]),
                f(a.p[1]),
                f(a.p[2]),
                f(a.att[0]),
                f(a.att[1]),
                f(a.att[2]),
                f(c.lin[0]),
                f(c.lin[1]),
                f(c.lin[2]),
                f(c.rates[0]),
                f(c.rates[1]),
                f(c.rates[2]),
                f(a.e_hat)
            )
            .map_err(|e| Error::io(&self.paths[1], e))?;
        }
        Ok(())
    }

    /// Flush both files to the OS.
    pub fn flush(&mut self) -> Result<(), Error> {
        self.metrics
            .flush()
            .map_err(|e| Error::io(&self.paths[0], e))?;
        self.trajectory
            .flush()
            .map_err(|e| Error::io(&self.paths[1], e))
    }
}
