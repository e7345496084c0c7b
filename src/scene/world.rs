//! The world of a scene with obstacles or a region (docs/model.md §11, §13):
//! its files read and checked, the solids voxelized, the region, the
//! distance transform, the roadmap of the free space inflated by the body
//! radius, a viewpoint per subdomain and the coverable set, all built once
//! ([`World::build`], through `Scene::world`) from the pure geometry of
//! `model`. The field backends get its [`Clutter`]; the step uses its
//! distances and paths.

use std::path::Path;
use std::sync::{Arc, OnceLock};

use super::{meshfile, npy, ObstacleSpec, RegionSpec, Scene};
use crate::error::Error;
use crate::model::clearance::Clearance;
use crate::model::clutter::Clutter;
use crate::model::coverable::{coverable, seen_from, viewpoints, ViewRule};
use crate::model::grid::{Grid, Subdomains};
use crate::model::navigation::CONTACT_CLEARANCE;
use crate::model::pathplan::Roadmap;
use crate::model::shapes::{box_inside_domain, box_meets_domain};
use crate::model::voxel_mask::VoxelMask;

/// A built world, shared by a scene's clones (see `Scene::world`).
#[derive(Clone, Default)]
pub struct WorldCell(Arc<OnceLock<Arc<World>>>);

impl std::fmt::Debug for WorldCell {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.0.get() {
            Some(w) => write!(f, "WorldCell({w:?})"),
            None => f.write_str("WorldCell(not built)"),
        }
    }
}

impl WorldCell {
    /// The world, built by `build` on the first call.
    pub fn get_or_build(
        &self,
        build: impl FnOnce() -> Result<World, Error>,
    ) -> Result<Arc<World>, Error> {
        if let Some(w) = self.0.get() {
            return Ok(w.clone());
        }
        let w = Arc::new(build()?);
        Ok(self.0.get_or_init(|| w).clone())
    }
}

/// One obstacle as voxelized, for `covsim check`.
#[derive(Clone, Debug, PartialEq)]
pub struct ObstacleReport {
    /// Its key (`box`, `mesh`, …).
    pub key: &'static str,
    /// Voxels its shape holds (overlaps with others counted again).
    pub voxels: usize,
    /// Whether part of it lies outside the domain and was clipped.
    pub clipped: bool,
    /// A note (an open mesh, a mesh's triangle count).
    pub note: String,
}

/// Voxel counts of a world (docs/model.md §11).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct WorldCounts {
    /// Solid voxels.
    pub solid: usize,
    /// Voxels that are not solid.
    pub free: usize,
    /// Free voxels outside the region of interest.
    pub outside_region: usize,
    /// Region voxels that can be covered (they carry the error).
    pub coverable: usize,
    /// Region voxels that cannot (sealed, hidden, out of reach).
    pub uncoverable: usize,
}

/// Solids, region, distances, roadmap, viewpoints and the coverable set.
pub struct World {
    grid: Grid,
    clutter: Arc<Clutter>,
    /// The region of interest (free voxels only).
    region: VoxelMask,
    counts: WorldCounts,
    obstacles: Vec<ObstacleReport>,
    clearance: Option<Clearance>,
    roadmap: Option<Roadmap>,
    /// Roadmap component each agent starts in (0: none).
    agent_components: Vec<u32>,
    /// Per subdomain: the viewpoint and its roadmap node (the node is
    /// meaningless without a roadmap).
    views: Vec<Option<([f64; 3], usize)>>,
    /// Seconds the build took.
    pub build_seconds: f64,
}

impl std::fmt::Debug for World {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "World({:?})", self.counts)
    }
}

impl World {
    /// Build the world of `scene` (which has obstacles or a region).
    pub fn build(scene: &Scene) -> Result<World, Error> {
        let t0 = std::time::Instant::now();
        let file = scene.source.as_path();
        let grid = scene.domain.grid();
        let mut solid = VoxelMask::empty(grid.n);
        let mut obstacles = Vec::new();
        for (i, o) in scene.obstacles.iter().enumerate() {
            obstacles.push(voxelize_entry(file, &grid, i, o, &mut solid)?);
        }
        let region = build_region(scene, &grid, &solid)?;
        if region.none() {
            return Err(Error::input(
                file,
                "coverage.region",
                "the region of interest holds no free voxel",
            ));
        }
        let subs = Subdomains::new(&grid, scene.subdomain_side());
        let rule = view_rule(scene);
        let mut agent_components = vec![1u32; scene.agents.len()];
        let (clearance, roadmap, views) = if solid.none() {
            let views = (0..subs.len())
                .map(|j| Some((subs.centroid(&grid, j), 0)))
                .collect();
            (None, None, views)
        } else {
            let clearance = Clearance::new(grid.clone(), solid.clone());
            for (i, a) in scene.agents.iter().enumerate() {
                let near = clearance.at(a.position, a.body_radius + grid.h);
                if near.dist <= a.body_radius {
                    return Err(Error::input(
                        file,
                        format!("agents.{}.position", i + 1),
                        format!(
                            "agent {} at {:?} is {:.3} m from a solid voxel, within its body radius {} m",
                            i + 1,
                            a.position,
                            near.dist,
                            a.body_radius
                        ),
                    ));
                }
            }
            let r_max = scene
                .agents
                .iter()
                .map(|a| a.body_radius)
                .fold(0.0, f64::max);
            let roadmap = Roadmap::new(&clearance, plan_radius(r_max, grid.h));
            for (i, a) in scene.agents.iter().enumerate() {
                agent_components[i] = roadmap
                    .entry(&clearance, a.position, a.body_radius)
                    .map_or(0, |n| roadmap.component(n));
            }
            let comps: Vec<u32> = agent_components
                .iter()
                .copied()
                .filter(|&c| c != 0)
                .collect();
            let views = viewpoints(
                &grid,
                &subs,
                &roadmap,
                &comps,
                |j, v| seen_from(&grid, &subs, j, v, &region, &solid, &rule).len(),
                |j| region_in(&grid, &subs, &region, j),
                rule.range,
            );
            (Some(clearance), Some(roadmap), views)
        };
        let points: Vec<Option<[f64; 3]>> = views.iter().map(|v| v.map(|x| x.0)).collect();
        let active = coverable(&grid, &subs, &points, &region, &solid, &rule);
        let counts = WorldCounts {
            solid: solid.count(),
            free: grid.len() - solid.count(),
            outside_region: grid.len() - solid.count() - region.count(),
            coverable: active.count(),
            uncoverable: region.count() - active.count(),
        };
        if counts.coverable == 0 {
            return Err(Error::input(
                file,
                "coverage.region",
                format!(
                    "no voxel of the region ({} voxels) can be covered: none is seen from a viewpoint an agent can reach",
                    region.count()
                ),
            ));
        }
        let clutter = Arc::new(
            Clutter::new(solid, active)
                .ok_or_else(|| Error::Other("internal: a coverable voxel is solid".into()))?,
        );
        Ok(World {
            grid,
            clutter,
            region,
            counts,
            obstacles,
            clearance,
            roadmap,
            agent_components,
            views,
            build_seconds: t0.elapsed().as_secs_f64(),
        })
    }

    /// The grid.
    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    /// The solid and the active (coverable) voxels, for the field backends
    /// (`CoverageField::set_clutter`; the same `Arc` every time, so a field
    /// given it twice does the work once).
    pub fn clutter(&self) -> &Arc<Clutter> {
        &self.clutter
    }

    /// The solid voxels.
    pub fn solid(&self) -> &VoxelMask {
        self.clutter.solid()
    }

    /// The region of interest (`[coverage] region`, docs/model.md §11): free
    /// voxels only; its coverable part is the clutter's `active` mask.
    pub fn region(&self) -> &VoxelMask {
        &self.region
    }

    /// The voxel counts.
    pub fn counts(&self) -> WorldCounts {
        self.counts
    }

    /// The obstacles as voxelized.
    pub fn obstacles(&self) -> &[ObstacleReport] {
        &self.obstacles
    }

    /// Distances to the solids; `None` when nothing is solid.
    pub fn clearance(&self) -> Option<&Clearance> {
        self.clearance.as_ref()
    }

    /// The roadmap; `None` when nothing is solid.
    pub fn roadmap(&self) -> Option<&Roadmap> {
        self.roadmap.as_ref()
    }

    /// The viewpoint of subdomain `j` (its waypoint), if it has one.
    pub fn viewpoint(&self, j: usize) -> Option<[f64; 3]> {
        self.views[j].map(|v| v.0)
    }

    /// Whether agent `i` can reach subdomain `j`'s viewpoint (the same
    /// roadmap component as its start).
    pub fn reachable(&self, i: usize, j: usize) -> bool {
        match (&self.roadmap, self.views[j]) {
            (_, None) => false,
            (None, Some(_)) => true,
            (Some(rm), Some((_, node))) => {
                let c = self.agent_components[i];
                c != 0 && rm.component(node) == c
            }
        }
    }

    /// Whether agent `i` joins the roadmap at its start.
    pub fn agent_on_roadmap(&self, i: usize) -> bool {
        self.agent_components[i] != 0
    }

    /// Whether agent `i` can fly to the point `p`: its voxel is a roadmap
    /// node of the component the agent starts in (every point of such a
    /// voxel keeps `r + CONTACT_CLEARANCE` from the solids); always true
    /// without solids. The baselines' targets among obstacles (§14).
    pub fn reaches_point(&self, i: usize, p: [f64; 3]) -> bool {
        match &self.roadmap {
            None => true,
            Some(rm) => {
                let c = self.agent_components[i];
                c != 0 && rm.component(rm.voxel_index(p)) == c
            }
        }
    }

    /// `p` when agent `i` reaches it ([`World::reaches_point`]), else the
    /// centre of the nearest node of its component within `max_voxels`
    /// voxels (Chebyshev) of `p`'s voxel, ties to the lower voxel index;
    /// `None` when there is none.
    pub fn snap(&self, i: usize, p: [f64; 3], max_voxels: usize) -> Option<[f64; 3]> {
        if self.reaches_point(i, p) {
            return Some(p);
        }
        let rm = self.roadmap.as_ref()?;
        let c = self.agent_components[i];
        if c == 0 {
            return None;
        }
        let g = &self.grid;
        let own = rm.voxel_index(p);
        let v = [
            own % g.n[0],
            (own / g.n[0]) % g.n[1],
            own / (g.n[0] * g.n[1]),
        ];
        let mut best: Option<(f64, usize)> = None;
        // The nearest node found in the cube of radius k can be beaten only
        // within radius ⌈k√3⌉.
        let mut limit = max_voxels;
        let mut k = 1;
        while k <= limit {
            for dz in -(k as i64)..=k as i64 {
                for dy in -(k as i64)..=k as i64 {
                    for dx in -(k as i64)..=k as i64 {
                        if dx.abs().max(dy.abs()).max(dz.abs()) != k as i64 {
                            continue;
                        }
                        let w = [v[0] as i64 + dx, v[1] as i64 + dy, v[2] as i64 + dz];
                        if (0..3).any(|a| w[a] < 0 || w[a] >= g.n[a] as i64) {
                            continue;
                        }
                        let idx = g.index(w[0] as usize, w[1] as usize, w[2] as usize);
                        if rm.component(idx) != c {
                            continue;
                        }
                        let q = rm.centre(idx);
                        let d2 = (0..3).map(|a| (q[a] - p[a]).powi(2)).sum::<f64>();
                        if best.is_none_or(|(bd, bi)| d2 < bd || (d2 == bd && idx < bi)) {
                            best = Some((d2, idx));
                        }
                    }
                }
            }
            if best.is_some() && limit == max_voxels {
                limit = limit.min((k as f64 * 3f64.sqrt()).ceil() as usize);
            }
            k += 1;
        }
        best.map(|(_, idx)| rm.centre(idx))
    }

    /// The corners of a geodesic path for an agent at `p` (body radius `r`)
    /// to the point `goal`, which comes last: straight when the segment
    /// keeps `r + CONTACT_CLEARANCE` from the solids, else along the
    /// roadmap (`goal` should satisfy [`World::reaches_point`]); `None`
    /// without solids or when no path is found.
    pub fn plan_to(&self, p: [f64; 3], r: f64, goal: [f64; 3]) -> Option<Vec<[f64; 3]>> {
        let (rm, c) = (self.roadmap.as_ref()?, self.clearance.as_ref()?);
        if c.segment_clear(p, goal, r + CONTACT_CLEARANCE) {
            return Some(vec![goal]);
        }
        rm.plan(c, p, r, goal, rm.voxel_index(goal))
    }

    /// The corners of a geodesic path for agent `i` at `p` (body radius
    /// `r`) to subdomain `j`'s viewpoint, which comes last; `None` without
    /// solids (fly straight) or when no path is found.
    pub fn plan(&self, p: [f64; 3], r: f64, j: usize) -> Option<Vec<[f64; 3]>> {
        let (rm, c) = (self.roadmap.as_ref()?, self.clearance.as_ref()?);
        let (goal, node) = self.views[j]?;
        rm.plan(c, p, r, goal, node)
    }
}

/// Region voxels of subdomain `j`.
fn region_in(grid: &Grid, subs: &Subdomains, region: &VoxelMask, j: usize) -> usize {
    let s = subs.side;
    let (sx, sy, sz) = (
        j % subs.m[0],
        (j / subs.m[0]) % subs.m[1],
        j / (subs.m[0] * subs.m[1]),
    );
    let mut n = 0;
    for k in sz * s..(sz + 1) * s {
        for jj in sy * s..(sy + 1) * s {
            for i in sx * s..(sx + 1) * s {
                n += usize::from(region.get(grid.index(i, jj, k)));
            }
        }
    }
    n
}

/// The roadmap's inflation: `r + CONTACT_CLEARANCE + h√3/2` (docs/model.md §13).
pub fn plan_radius(r: f64, h: f64) -> f64 {
    r + CONTACT_CLEARANCE + h * 3f64.sqrt() / 2.0
}

/// What every agent's camera must see at a viewpoint (the most restrictive
/// range, half-angle and tolerances).
fn view_rule(scene: &Scene) -> ViewRule {
    let a = &scene.agents;
    let min =
        |f: &dyn Fn(&super::AgentParams) -> f64| a.iter().map(f).fold(f64::INFINITY, f64::min);
    let max = |f: &dyn Fn(&super::AgentParams) -> f64| a.iter().map(f).fold(0.0, f64::max);
    ViewRule {
        range: min(&|x| x.range) - max(&|x| x.eps[1]),
        half_angle: min(&|x| x.half_angle) - max(&|x| x.eps[2]),
        n_theta: scene.planner.orientation_grid[0],
        n_psi: scene.planner.orientation_grid[1],
        theta_max: scene.planner.theta_max,
    }
}

fn voxelize_entry(
    file: &Path,
    grid: &Grid,
    i: usize,
    o: &ObstacleSpec,
    solid: &mut VoxelMask,
) -> Result<ObstacleReport, Error> {
    let key = o.key();
    let at = format!("obstacles[{i}].{key}");
    let err = |m: String| Error::input(file, &at, m);
    Ok(match o {
        ObstacleSpec::Shape(s) => {
            let (lo, hi) = s.bounds();
            ObstacleReport {
                key,
                voxels: s.voxelize(grid, solid),
                clipped: !box_inside_domain(grid, lo, hi),
                note: String::new(),
            }
        }
        ObstacleSpec::Occupancy(p) => {
            let m = read_grid_mask(p, grid).map_err(err)?;
            let n = m.count();
            solid.or_with(&m);
            ObstacleReport {
                key,
                voxels: n,
                clipped: false,
                note: String::new(),
            }
        }
        ObstacleSpec::Mesh {
            path,
            offset,
            scale,
        } => {
            let mesh = meshfile::read_mesh(path)
                .map_err(|m| err(format!("{}: {m}", path.display())))?
                .transformed(*scale, *offset);
            let (lo, hi) = mesh.bounds().unwrap_or_default();
            if !box_meets_domain(grid, lo, hi) {
                return Err(err(format!(
                    "{}: lies wholly outside the domain {:?}–{:?} (its bounds {lo:?}–{hi:?} after scale and offset)",
                    path.display(),
                    grid.min,
                    grid.max()
                )));
            }
            let mut mine = VoxelMask::empty(grid.n);
            let r = mesh.voxelize(grid, &mut mine);
            solid.or_with(&mine);
            ObstacleReport {
                key,
                voxels: mine.count(),
                clipped: !box_inside_domain(grid, lo, hi),
                note: format!(
                    "{} triangles, {}",
                    mesh.triangles.len(),
                    if r.closed {
                        "closed"
                    } else {
                        "open: only its surface shell (within h/2) is solid"
                    }
                ),
            }
        }
    })
}

/// A mask `.npy` of the grid's shape, or what is wrong with it.
fn read_grid_mask(p: &Path, grid: &Grid) -> Result<VoxelMask, String> {
    let (shape, data) = npy::read_mask(p).map_err(|m| format!("{}: {m}", p.display()))?;
    let want = vec![grid.n[2], grid.n[1], grid.n[0]];
    if shape != want {
        return Err(format!(
            "{}: shape {shape:?}, the domain needs {want:?} (nz, ny, nx)",
            p.display()
        ));
    }
    let mut m = VoxelMask::empty(grid.n);
    for (idx, _) in data.iter().enumerate().filter(|x| *x.1) {
        m.set(idx, true);
    }
    Ok(m)
}

fn build_region(scene: &Scene, grid: &Grid, solid: &VoxelMask) -> Result<VoxelMask, Error> {
    let free = solid.complement();
    Ok(match &scene.region {
        None | Some(RegionSpec::Free) => free,
        Some(RegionSpec::Surface { depth }) => {
            let d2 = crate::model::clearance::squared_edt(solid);
            let lim = depth / grid.h;
            let mut m = free;
            for (idx, &d) in d2.iter().enumerate() {
                if d as f64 > lim * lim {
                    m.set(idx, false);
                }
            }
            m
        }
        Some(RegionSpec::Mask(p)) => {
            let mut m = read_grid_mask(p, grid)
                .map_err(|e| Error::input(&scene.source, "coverage.region", e))?;
            m.and_with(&free);
            m
        }
    })
}
