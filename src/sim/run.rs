//! The run loop: steps a scene on a field backend until full coverage or the
//! horizon, records the outputs of SPEC §4, and shows progress.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};

use super::state::SimState;
use super::step::{advance, decide, monitor_separation, StepContext};
use crate::error::Error;
use crate::field::CoverageField;
use crate::model::automaton::Mode;
use crate::output::npy::write_f32;
use crate::output::records::Records;
use crate::output::summary::Summary;
use crate::scene::Scene;

/// Options of `covsim run`.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Output directory (created).
    pub out_dir: PathBuf,
    /// Horizon override, s.
    pub t_max: Option<f64>,
    /// Record interval, s of simulated time.
    pub record_every: f64,
    /// No progress bar.
    pub quiet: bool,
}

/// What a finished run leaves.
pub struct RunOutcome {
    /// The summary written to `summary.json`.
    pub summary: Summary,
    /// The final state.
    pub state: SimState,
}

fn mode_counts(st: &SimState) -> String {
    let mut c = [0usize; 4];
    for a in &st.agents {
        c[a.mode.index()] += 1;
    }
    Mode::ALL
        .iter()
        .map(|m| format!("{}:{}", &m.name()[..1].to_uppercase(), c[m.index()]))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Run `scene` on `field`, writing into `opts.out_dir`. `stop` ends the run
/// early (after the current step, with every output written).
pub fn run(
    scene: &Scene,
    field: &mut dyn CoverageField,
    opts: &RunOptions,
    stop: &AtomicBool,
) -> Result<RunOutcome, Error> {
    let wall = Instant::now();
    let out = &opts.out_dir;
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    copy_scene(scene, out)?;
    let ctx = StepContext::new(scene);
    let dt = scene.time.dt;
    let t_max = opts.t_max.unwrap_or(scene.time.t_max);
    let max_steps = (t_max / dt - 1e-9).ceil().max(0.0) as u64;
    let stride = ((opts.record_every / dt).round() as u64).max(1);

    let e0 = field.recompute_error()?;
    let mut st = SimState::new(scene, e0);
    let mut rec = Records::create(out, scene.agents.len(), false)?;
    let info = field.info();

    let bar = if opts.quiet {
        ProgressBar::hidden()
    } else {
        let b = ProgressBar::new(max_steps);
        b.set_style(
            ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {percent:>3}% {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        b
    };

    let mut prev_error = e0;
    let result: Result<&str, Error> = (|| loop {
        decide(&ctx, &mut st, field)?;
        let en = st.error_norm();
        st.milestones.observe(st.t, en);
        if st.error > prev_error + 1e-12 * e0.max(1e-30) {
            st.monitors.error_rises += 1;
            if st.monitors.first_error_rise.is_none() {
                st.monitors.first_error_rise = Some((st.t, st.error - prev_error));
            }
        }
        prev_error = st.error;
        let margin = monitor_separation(scene, &mut st);
        let reason = if en <= scene.time.stop_error {
            Some("full_coverage")
        } else if st.steps >= max_steps {
            Some("t_max")
        } else if stop.load(Ordering::Relaxed) {
            Some("interrupted")
        } else {
            None
        };
        if st.steps % stride == 0 || reason.is_some() {
            rec.record(&st, margin)?;
        }
        if let Some(r) = reason {
            return Ok(r);
        }
        advance(&ctx, &mut st, field)?;
        if st.steps % 256 == 0 {
            bar.set_position(st.steps);
            bar.set_message(format!(
                "t={:.0}s E/E0={:.3e} {}",
                st.t,
                st.error_norm(),
                mode_counts(&st)
            ));
        }
    })();
    bar.finish_and_clear();

    rec.flush()?;
    let reason = match &result {
        Ok(r) => *r,
        Err(_) => "error",
    };
    // Whatever happened, write what was simulated (the field only if finite).
    let q = field.read_field()?;
    let g = &ctx.grid;
    if q.iter().all(|v| v.is_finite()) {
        write_f32(&out.join("field.npy"), &[g.n[2], g.n[1], g.n[0]], &q)?;
    }
    let summary = Summary::new(
        scene,
        &st,
        &info.backend,
        &info.adapter,
        wall.elapsed().as_secs_f64(),
        reason,
    );
    summary.write(&out.join("summary.json"))?;
    result?;
    Ok(RunOutcome { summary, state: st })
}

fn copy_scene(scene: &Scene, out: &Path) -> Result<(), Error> {
    let dst = out.join("scene.toml");
    let text = std::fs::read(&scene.source).map_err(|e| Error::io(&scene.source, e))?;
    crate::output::atomic::write_atomic(&dst, |w| std::io::Write::write_all(w, &text))
}
