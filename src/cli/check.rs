//! `covsim check SCENE` (what a scene implies) and `covsim adapters`.

use std::path::PathBuf;
use std::process::ExitCode;

use covsim::field::Grid;
use covsim::model::sensing::footprint_integral;
use covsim::scene::Scene;
use covsim::Error;

/// Run `covsim check`.
pub fn cmd_check(scene: PathBuf) -> Result<ExitCode, Error> {
    let sc = Scene::load(&scene)?;
    sc.load_initial()?;
    let g: Grid = sc.domain.grid();
    let subs = covsim::field::Subdomains::new(&g, sc.subdomain_side());
    println!("{}: valid", scene.display());
    println!(
        "  domain   {:?} – {:?} m, voxel {} m → {} × {} × {} = {} voxels, field {:.1} MiB (f32)",
        sc.domain.min,
        sc.domain.max,
        g.h,
        g.n[0],
        g.n[1],
        g.n[2],
        g.len(),
        g.len() as f64 * 4.0 / (1 << 20) as f64
    );
    println!(
        "  planner  {} subdomains of {} m ({} × {} × {}), orientation grid {} × {}",
        subs.len(),
        sc.planner.subdomain,
        subs.m[0],
        subs.m[1],
        subs.m[2],
        sc.planner.orientation_grid[0],
        sc.planner.orientation_grid[1]
    );
    println!(
        "  time     dt {} s, t_max {} s ({} steps), stop at E/E0 ≤ {:e}",
        sc.time.dt,
        sc.time.t_max,
        (sc.time.t_max / sc.time.dt).ceil(),
        sc.time.stop_error
    );
    println!(
        "  coverage C* {}, gradient quadrature {}",
        sc.target, sc.quadrature
    );
    let need = covsim::output::run::memory_need(&sc);
    let avail = covsim::output::run::available_memory();
    println!(
        "  memory   about {:.2} GiB for a run{}",
        need as f64 / (1u64 << 30) as f64,
        match avail {
            Some(a) if need > a => format!(
                ", more than the {:.2} GiB available: `covsim run` refuses it (--ignore-memory)",
                a as f64 / (1u64 << 30) as f64
            ),
            Some(a) => format!(" ({:.2} GiB available)", a as f64 / (1u64 << 30) as f64),
            None => String::new(),
        }
    );
    let mut rate = 0.0;
    // Agents mostly share their sensor: one integral per (R, α).
    let mut integrals = std::collections::HashMap::new();
    for (i, a) in sc.agents.iter().enumerate() {
        let fi = *integrals
            .entry((a.range.to_bits(), a.half_angle.to_bits()))
            .or_insert_with(|| footprint_integral(a.range, a.half_angle));
        rate += fi;
        println!(
            "  agent {}  at {:?} m, R {} m, r {} m, α {}°, ∫S dV = {:.0}",
            i + 1,
            a.position,
            a.range,
            a.body_radius,
            a.half_angle.to_degrees(),
            fi
        );
    }
    let initial = if sc.initial.is_some() {
        " (ignoring the initial field)"
    } else {
        ""
    };
    let volume = match sc.world()? {
        Some(w) => {
            print_world(&sc, &w);
            w.counts().coverable as f64 * g.cell_volume()
        }
        None => g.volume(),
    };
    println!(
        "  bound    t_90 ≥ 0.9 V C* / Σ∫S dV = {:.0} s{initial}{}",
        0.9 * volume * sc.target / rate,
        if sc.has_clutter() {
            " (V: the coverable voxels)"
        } else {
            ""
        }
    );
    Ok(ExitCode::SUCCESS)
}

/// `covsim check`'s lines on obstacles, the region and what can be covered.
fn print_world(sc: &Scene, w: &covsim::scene::World) {
    let c = w.counts();
    let g = w.grid();
    for (i, o) in w.obstacles().iter().enumerate() {
        println!(
            "  obstacle {}  {} → {} voxels{}{}",
            i + 1,
            o.key,
            o.voxels,
            if o.clipped {
                ", partly outside the domain: clipped to it"
            } else {
                ""
            },
            if o.note.is_empty() {
                String::new()
            } else {
                format!(" ({})", o.note)
            }
        );
    }
    let pct = |n: usize| 100.0 * n as f64 / g.len() as f64;
    println!(
        "  voxels   solid {} ({:.1} %), free {}, outside the region {}, coverable {} ({:.1} %), uncoverable {}",
        c.solid,
        pct(c.solid),
        c.free,
        c.outside_region,
        c.coverable,
        pct(c.coverable),
        c.uncoverable
    );
    // Masks (solid, active, roadmap nodes) a bit each, the distance
    // transform and the roadmap's components 4 bytes each.
    let bits = 3.0 * g.len() as f64 / 8.0;
    let words = if w.clearance().is_some() {
        8.0 * g.len() as f64
    } else {
        0.0
    };
    println!(
        "  world    {:.1} MiB (masks, distance transform, roadmap), built in {:.2} s",
        (bits + words) / (1 << 20) as f64,
        w.build_seconds
    );
    for i in 0..sc.agents.len() {
        if !w.agent_on_roadmap(i) {
            println!(
                "  note     agent {} starts where the roadmap (free space inflated by r + {} m + h√3/2) does not reach: it takes no waypoints",
                i + 1,
                covsim::model::navigation::CONTACT_CLEARANCE
            );
        }
    }
}

/// Run `covsim adapters`.
pub fn cmd_adapters() -> Result<ExitCode, Error> {
    use covsim::field::gpu::{list_adapters, probe, AdapterSelector};
    let all = list_adapters();
    if all.is_empty() {
        println!("no adapters: wgpu sees no GPU and no software rasterizer (install mesa-vulkan-drivers for lavapipe)");
    }
    for a in &all {
        println!("{}", a.label());
    }
    let pick = |sel: &AdapterSelector| {
        probe(sel).map_or_else(
            |e| format!("none ({})", e.to_string().lines().next().unwrap_or("")),
            |a| a.label(),
        )
    };
    println!("--backend gpu  → {}", pick(&AdapterSelector::any()));
    println!(
        "--backend auto → {}",
        match probe(&AdapterSelector::hardware_only()) {
            Ok(a) => a.label(),
            Err(_) => "the CPU backend (no hardware GPU)".into(),
        }
    );
    Ok(ExitCode::SUCCESS)
}
