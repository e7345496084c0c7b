//! The reproduction report (`covsim report`): regenerates
//! `docs/reproduction.md` from the run directories of the paper's three
//! trials, next to the paper's table (docs/model.md, "Defaults").
//!
//! [`write_report`] expects `RUNS/paper-control`, `RUNS/paper-trial1` and
//! `RUNS/paper-trial2`. For each one present it runs the plots, copies them to
//! `img/` beside the report, and writes: our `t_90`, `t_99`, `t_999`, `t_full`
//! and effort ratios next to the paper's numbers with the differences, the
//! qualitative checks the paper states (mostly local mode early on, distances
//! above `2r`), the perfect-efficiency bound on `t_90`, our values for what the
//! paper leaves out (from the run's `scene.toml` where present), and the
//! figures. A missing or unusable run is listed with the command that makes it.

use crate::error::Error;
use crate::model::sensing::footprint_integral;
use crate::output::reader::Mode;
use crate::scene::schema::{AgentKeys, SceneFile};
use crate::viz::compare::{compare_figure, effort_percentages, fmt_opt_seconds};
use crate::viz::draw::{fmt_num, fmt_seconds};
pub use crate::viz::paper::{PaperTrial, PAPER};
use crate::viz::plots::{plot_run, RunData, FIGURES};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// What [`write_report`] did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReportOutcome {
    /// The markdown file written.
    pub report: PathBuf,
    /// Images written beside it.
    pub images: Vec<PathBuf>,
    /// Trials whose run directory is missing or unusable, with the reason.
    pub missing: Vec<(String, String)>,
}

fn rel_change(ours: f64, paper: f64) -> String {
    format!("{:+.0} %", 100.0 * (ours - paper) / paper)
}

/// The command that makes a trial's run directory.
pub fn make_command(runs_dir: &Path, key: &str) -> String {
    // The control trial keeps snapshots for its 3-D views (report3d).
    let snaps = if key == PAPER[0].key {
        format!(" --snapshot-every {}", crate::viz::report3d::SNAPSHOT_EVERY)
    } else {
        String::new()
    };
    format!(
        "covsim run scenes/{key}.toml --out {}{snaps}",
        runs_dir.join(key).display()
    )
}

/// Share of `[0, t1]` each agent spent in local mode (from `metrics.csv`).
fn local_share_until(run: &RunData, t1: f64) -> Vec<f64> {
    let m = &run.metrics;
    (0..m.n_agents())
        .map(|i| {
            let (mut local, mut total) = (0.0, 0.0);
            for k in 0..m.t.len().saturating_sub(1) {
                if m.t[k] >= t1 {
                    break;
                }
                let dt = m.t[k + 1].min(t1) - m.t[k];
                total += dt;
                if m.modes[i][k] == Mode::Local {
                    local += dt;
                }
            }
            if total > 0.0 {
                local / total
            } else {
                0.0
            }
        })
        .collect()
}

/// A scene key the report shows: its value where the scene writes it
/// (`agent_defaults` keys from the first agent, then from
/// `[agent_defaults]`).
type SceneKey = fn(&SceneFile) -> Option<f64>;

/// An `agent_defaults` key: the first agent's, then `[agent_defaults]`'s.
fn agent_key(s: &SceneFile, key: fn(&AgentKeys) -> Option<f64>) -> Option<f64> {
    let first = s.agents.as_ref().and_then(|a| a.first()).and_then(key);
    first.or_else(|| s.agent_defaults.as_ref().and_then(key))
}

/// A scene value from `scene.toml` as text, or `default` (and `false`)
/// where the scene does not write it.
fn scene_value(scene: Option<&SceneFile>, key: SceneKey, default: &str) -> (String, bool) {
    match scene.and_then(key) {
        Some(v) => (fmt_num(v), true),
        None => (default.to_string(), false),
    }
}

/// `DIR/scene.toml` as the typed scene file ([`SceneFile`], read by
/// [`crate::scene::parse_toml`]); `None` when it is missing or not a scene.
fn read_scene(dir: &Path) -> Option<SceneFile> {
    let path = dir.join("scene.toml");
    let text = std::fs::read_to_string(&path).ok()?;
    crate::scene::parse_toml(&text, &path).ok()
}

/// Regenerate the reproduction report from `runs_dir` into `out`
/// (images into `out`'s folder `/img/`).
pub fn write_report(runs_dir: &Path, out: &Path) -> Result<ReportOutcome, Error> {
    let doc_dir = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
        .to_path_buf();
    let img_dir = doc_dir.join("img");
    std::fs::create_dir_all(&img_dir).map_err(|e| Error::io(&img_dir, e))?;
    let mut outcome = ReportOutcome {
        report: out.to_path_buf(),
        ..Default::default()
    };

    let mut runs: Vec<Option<RunData>> = Vec::new();
    for trial in &PAPER {
        let dir = runs_dir.join(trial.key);
        if !dir.is_dir() {
            outcome.missing.push((
                trial.key.to_string(),
                format!("{} does not exist", dir.display()),
            ));
            runs.push(None);
            continue;
        }
        let loaded = RunData::load(&dir).and_then(|r| plot_run(&dir).map(|files| (r, files)));
        match loaded {
            Ok((run, files)) => {
                for (f, name) in files.iter().zip(FIGURES) {
                    let dst = img_dir.join(format!("{}-{name}.png", trial.key));
                    std::fs::copy(f, &dst).map_err(|e| Error::io(&dst, e))?;
                    outcome.images.push(dst);
                }
                runs.push(Some(run));
            }
            Err(e) if e.is_input() => {
                outcome.missing.push((trial.key.to_string(), e.to_string()));
                runs.push(None);
            }
            Err(e) => return Err(e),
        }
    }
    let present: Vec<RunData> = runs.iter().flatten().cloned().collect();
    let compare_png = img_dir.join("compare.png");
    if !present.is_empty() {
        compare_figure(&present, &compare_png)?;
        outcome.images.push(compare_png.clone());
    }

    let views = match runs.first() {
        Some(Some(_)) => {
            let key = PAPER[0].key;
            let v = crate::viz::report3d::write_views(&runs_dir.join(key), key, &img_dir)?;
            if let crate::viz::report3d::Views3d::Drawn(list) = &v {
                outcome
                    .images
                    .extend(list.iter().map(|(_, _, name)| img_dir.join(name)));
            }
            Some(v)
        }
        _ => None,
    };
    let mut md = render_markdown(runs_dir, out, &runs, &outcome.missing);
    if let Some(v) = &views {
        // Before the list of missing runs and the commands that regenerate.
        let at = md
            .find("## Missing runs")
            .or_else(|| md.find("## Regenerate"))
            .unwrap_or(md.len());
        md.insert_str(at, &crate::viz::report3d::markdown(v, PAPER[0].label));
    }
    std::fs::write(out, md).map_err(|e| Error::io(out, e))?;
    Ok(outcome)
}

/// An angle in degrees wrapped to (−180, 180].
fn wrap_deg(a: f64) -> f64 {
    let w = a.rem_euclid(360.0);
    if w > 180.0 {
        w - 360.0
    } else {
        w
    }
}

fn report_command(runs_dir: &Path, out: &Path) -> String {
    format!(
        "covsim report --runs {} --out {}",
        runs_dir.display(),
        out.display()
    )
}

fn render_markdown(
    runs_dir: &Path,
    out: &Path,
    runs: &[Option<RunData>],
    missing: &[(String, String)],
) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Reproduction of Bentz & Panagou (ICUAS 2017), Sec. VI\n"
    );
    let _ = writeln!(
        s,
        "Generated by `{}` (covsim {}). Do not edit by hand: \
         rerun the trials and this command instead.\n",
        report_command(runs_dir, out),
        env!("CARGO_PKG_VERSION")
    );
    let _ = writeln!(
        s,
        "Scenario (docs/model.md): 3 agents, domain 200 × 200 × 100 m, C* = 0.5, R = 10 m, r = 3.5 m, \
         Λ1 = 1, k_u = k_v = k_w = 0.07, k_r = k_s = 0.015, ε = (0.05, 0.1, 0.01).\n"
    );
    // The gradient quadrature each run used (summary.json; absent before 0.2).
    let quads: Vec<String> = runs
        .iter()
        .flatten()
        .map(|r| match r.summary.quadrature.as_str() {
            "" => "midpoint (no quadrature in summary.json)".into(),
            q => q.to_string(),
        })
        .collect();
    if let Some(q) = quads.first() {
        let same = quads.iter().all(|x| x == q);
        let _ = writeln!(
            s,
            "Gradient quadrature (docs/model.md, docs/convergence.md): {}.\n",
            if same {
                format!("`{q}`")
            } else {
                format!("mixed: {quads:?}")
            }
        );
    }

    // Times.
    let _ = writeln!(s, "## Error reduction times\n");
    let _ = writeln!(
        s,
        "| trial | weights | t_90 paper | t_90 ours | Δ | t_99 ours | t_99.9 paper | t_99.9 ours | Δ | t_full paper | t_full ours |"
    );
    let _ = writeln!(s, "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for (trial, run) in PAPER.iter().zip(runs) {
        let paper_full = fmt_opt_seconds(trial.t_full);
        match run {
            Some(r) => {
                let m = r.summary.milestones();
                let d90 = m[0]
                    .map(|t| rel_change(t, trial.t_90))
                    .unwrap_or_else(|| "—".into());
                let d999 = m[2]
                    .map(|t| rel_change(t, trial.t_999))
                    .unwrap_or_else(|| "—".into());
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                    trial.label,
                    trial.weights,
                    fmt_opt_seconds(Some(trial.t_90)),
                    fmt_opt_seconds(m[0]),
                    d90,
                    fmt_opt_seconds(m[1]),
                    fmt_opt_seconds(Some(trial.t_999)),
                    fmt_opt_seconds(m[2]),
                    d999,
                    paper_full,
                    fmt_opt_seconds(m[3]),
                );
            }
            None => {
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | *missing* | | | {} | *missing* | | {} | *missing* |",
                    trial.label,
                    trial.weights,
                    fmt_opt_seconds(Some(trial.t_90)),
                    fmt_opt_seconds(Some(trial.t_999)),
                    paper_full
                );
            }
        }
    }
    let _ = writeln!(
        s,
        "\nTimes in seconds of simulated time; Δ is ours relative to the paper. \
         \"—\" means the level was not reached before the run stopped.\n"
    );

    // Efforts.
    let _ = writeln!(s, "## Effort of agents 1 / 2 / 3 (% of the peak)\n");
    let _ = writeln!(s, "| trial | paper | ours | Δ (points) | ours, absolute |");
    let _ = writeln!(s, "|---|---|---|---|---|");
    for (trial, run) in PAPER.iter().zip(runs) {
        let paper = trial
            .effort_pct
            .iter()
            .map(|p| format!("{p:.0}"))
            .collect::<Vec<_>>()
            .join(" / ");
        match run {
            Some(r) => {
                let fr = r.summary.effort_fractions();
                let delta = fr
                    .iter()
                    .zip(trial.effort_pct)
                    .map(|(f, p)| format!("{:+.0}", 100.0 * f - p))
                    .collect::<Vec<_>>()
                    .join(" / ");
                let abs = r
                    .summary
                    .agents
                    .iter()
                    .map(|a| fmt_num(a.effort))
                    .collect::<Vec<_>>()
                    .join(" / ");
                let _ = writeln!(
                    s,
                    "| {} | {paper} | {} | {delta} | {abs} |",
                    trial.label,
                    effort_percentages(r)
                );
            }
            None => {
                let _ = writeln!(s, "| {} | {paper} | *missing* | | |", trial.label);
            }
        }
    }
    let _ = writeln!(
        s,
        "\nEffort is ∫(|u|+|v|+|w|+|r|+|s|) dt; each agent's over the largest of its trial.\n"
    );

    // Qualitative checks.
    let _ = writeln!(s, "## What the paper also states\n");
    if let Some(Some(c)) = runs.first() {
        let t1 = c.t_end().min(2000.0);
        let shares = local_share_until(c, t1);
        let list = shares
            .iter()
            .enumerate()
            .map(|(i, f)| format!("agent {} {:.0} %", i + 1, 100.0 * f))
            .collect::<Vec<_>>()
            .join(", ");
        let _ = writeln!(
            s,
            "- *Agents stay mostly in local mode for the first ~2,000 s* (control): share of [0, {}] \
             in local mode: {list}.",
            fmt_seconds(t1)
        );
        match c.summary.t_full {
            Some(t) => {
                let _ = writeln!(
                    s,
                    "- *Full coverage (E/E0 ≤ 1e-10) at 27,398 s* (control): ours at {} ({}).",
                    fmt_seconds(t),
                    rel_change(t, 27398.0)
                );
            }
            None => {
                let _ = writeln!(
                    s,
                    "- *Full coverage (E/E0 ≤ 1e-10) at 27,398 s* (control): not reached by ours; final E/E0 = {:.3e}.",
                    c.summary.error_norm_final
                );
            }
        }
        let (grid, target) = (&c.summary.grid, c.summary.target);
        let vd = grid.shape.iter().product::<usize>() as f64 * grid.voxel.powi(3);
        let total_s: f64 = c
            .summary
            .agents_params
            .iter()
            .map(|p| footprint_integral(p.range, p.half_angle_deg.to_radians()))
            .sum();
        if total_s > 0.0 {
            let bound = 0.9 * vd * target / total_s;
            let ours = c
                .summary
                .t_90
                .map(|t| format!("ours is {:.1}× the bound", t / bound))
                .unwrap_or_default();
            let _ = writeln!(
                s,
                "- Perfect-efficiency bound t_90 ≥ 0.9 · V_D · C* / Σ_i ∫S_i dV = {} (∫S dV the continuum integral, docs/model.md §9); \
                 the paper's 1,402 s is {:.1}× it; {ours}.",
                fmt_seconds(bound),
                1402.0 / bound
            );
        }
    }
    for (trial, run) in PAPER.iter().zip(runs) {
        if let Some(r) = run {
            let margin = r
                .summary
                .min_separation_margin
                .map(|m| format!("{} m", fmt_num(m)))
                .unwrap_or_else(|| "—".into());
            let col = r.summary.collisions;
            let _ = writeln!(
                s,
                "- *Pairwise distances stay above 2r* ({}): min over time and pairs of d_ij − (r_i + r_j) = {margin}; collisions: {col}.",
                trial.label
            );
        }
    }
    if runs.iter().all(Option::is_some) {
        let order = |f: &dyn Fn(&RunData) -> Option<f64>| -> String {
            let mut v: Vec<(f64, &str)> = PAPER
                .iter()
                .zip(runs)
                .filter_map(|(t, r)| r.as_ref().and_then(f).map(|x| (x, t.label)))
                .collect();
            v.sort_by(|a, b| a.0.total_cmp(&b.0));
            let mut out = String::new();
            for (k, (x, l)) in v.iter().enumerate() {
                if k > 0 {
                    out.push_str(if *x == v[k - 1].0 { " = " } else { " < " });
                }
                out.push_str(l);
            }
            out
        };
        let _ = writeln!(
            s,
            "- Ordering of t_90: paper control < trial 2 < trial 1; ours {}.",
            order(&|r| r.summary.t_90)
        );
    }
    let _ = writeln!(s);

    // Defaults.
    let _ = writeln!(s, "## What the paper leaves out: our values\n");
    let scene_run = runs.iter().flatten().next();
    let scene = scene_run.and_then(|r| read_scene(&r.dir));
    let src = match (&scene, scene_run) {
        (Some(_), Some(r)) => format!("from `{}`", r.dir.join("scene.toml").display()),
        _ => "the documented defaults (no scene.toml in the run directories)".to_string(),
    };
    let _ = writeln!(s, "Values {src}; docs/model.md explains each choice.\n");
    let _ = writeln!(s, "| quantity | ours | default |");
    let _ = writeln!(s, "|---|---|---|");
    let rows: [(&str, SceneKey, &str); 11] = [
        (
            "half-angle α (deg)",
            |s| agent_key(s, |a| a.half_angle_deg),
            "90",
        ),
        ("time step dt (s)", |s| s.time.as_ref()?.dt, "0.1"),
        ("voxel edge h (m)", |s| s.domain.as_ref()?.voxel, "1"),
        (
            "navigation speed U_max (m/s)",
            |s| s.planner.as_ref()?.u_max,
            "2",
        ),
        (
            "bump radius R_z (m)",
            |s| agent_key(s, |a| a.rz),
            "(r_i + r_j + R_i)/2 = 8.5",
        ),
        ("hold time t_h* (s)", |s| s.planner.as_ref()?.hold_time, "1"),
        ("stall time (s)", |s| s.planner.as_ref()?.stall_time, "10"),
        (
            "stall distance (m)",
            |s| s.planner.as_ref()?.stall_distance,
            "0.5",
        ),
        ("subdomain ℓ (m)", |s| s.planner.as_ref()?.subdomain, "10"),
        (
            "speed cap max_speed (m/s)",
            |s| agent_key(s, |a| a.max_speed),
            "10",
        ),
        (
            "rate cap max_rate (rad/s)",
            |s| agent_key(s, |a| a.max_rate),
            "1",
        ),
    ];
    for (label, key, default) in rows {
        let (v, found) = scene_value(scene.as_ref(), key, default);
        let v = if found { v } else { format!("{v} (default)") };
        let _ = writeln!(s, "| {label} | {v} | {default} |");
    }
    if let Some(r) = scene_run {
        let poses: Vec<String> = r
            .trajectory
            .tracks
            .iter()
            .enumerate()
            .filter_map(|(i, tr)| {
                let p = tr.pos.first()?;
                let a = tr.att.first()?;
                Some(format!(
                    "agent {}: ({}, {}, {}) m, yaw {}°",
                    i + 1,
                    fmt_num(p[0]),
                    fmt_num(p[1]),
                    fmt_num(p[2]),
                    fmt_num(wrap_deg(a[2].to_degrees()))
                ))
            })
            .collect();
        let _ = writeln!(s, "| initial poses | {} | scene |", poses.join("; "));
    }
    let _ = writeln!(s);

    // Figures.
    let _ = writeln!(s, "## Figures\n");
    if runs.iter().any(Option::is_some) {
        let _ = writeln!(s, "All trials overlaid (error left, effort right):\n");
        let _ = writeln!(s, "![comparison of the trials](img/compare.png)\n");
    }
    for (trial, run) in PAPER.iter().zip(runs) {
        if run.is_none() {
            continue;
        }
        let _ = writeln!(s, "### {} ({})\n", trial.label, trial.weights);
        let _ = writeln!(s, "![{} error](img/{}-error.png)\n", trial.label, trial.key);
        let links = FIGURES
            .iter()
            .map(|f| format!("[{f}](img/{}-{f}.png)", trial.key))
            .collect::<Vec<_>>()
            .join(" · ");
        let _ = writeln!(s, "{links}\n");
    }

    if !missing.is_empty() {
        let _ = writeln!(s, "## Missing runs\n");
        for (key, why) in missing {
            let _ = writeln!(
                s,
                "- `{key}`: {why}. Make it with `{}`.",
                make_command(runs_dir, key)
            );
        }
        let _ = writeln!(s);
    }
    let _ = writeln!(s, "## Regenerate\n");
    let _ = writeln!(s, "```sh");
    for trial in &PAPER {
        let _ = writeln!(s, "{}", make_command(runs_dir, trial.key));
    }
    let _ = writeln!(s, "{}", report_command(runs_dir, out));
    let _ = writeln!(s, "```");
    s
}
