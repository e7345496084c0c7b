//! Validation of `[[obstacles]]` and `[coverage] region` as written (the
//! keys and numbers; the files are read when the scene's world is built,
//! `scene::world`). Every refusal is one line naming the file and the key.

use std::path::Path;

use super::ctx::Ctx;
use super::schema::ObstacleKeys;
use super::{ObstacleSpec, RegionSpec};
use crate::error::Error;
use crate::model::grid::Grid;
use crate::model::shapes::{box_meets_domain, Shape};

/// The resolved obstacles, in file order. An analytic shape wholly outside
/// the domain is refused here; files are checked when read.
pub(super) fn resolve_obstacles(
    c: &Ctx,
    raw: Option<Vec<ObstacleKeys>>,
    grid: &Grid,
    base: &Path,
) -> Result<Vec<ObstacleSpec>, Error> {
    let mut out = Vec::new();
    for (i, o) in raw.unwrap_or_default().iter().enumerate() {
        out.push(resolve_one(c, i, o, grid, base)?);
    }
    Ok(out)
}

fn resolve_one(
    c: &Ctx,
    i: usize,
    o: &ObstacleKeys,
    grid: &Grid,
    base: &Path,
) -> Result<ObstacleSpec, Error> {
    let at = |k: &str| format!("obstacles[{i}].{k}");
    let given: Vec<&str> = [
        ("box", o.box_.is_some()),
        ("sphere", o.sphere.is_some()),
        ("cylinder", o.cylinder.is_some()),
        ("occupancy", o.occupancy.is_some()),
        ("mesh", o.mesh.is_some()),
    ]
    .iter()
    .filter(|x| x.1)
    .map(|x| x.0)
    .collect();
    if given.len() != 1 {
        return Err(c.err(
            &format!("obstacles[{i}]"),
            if given.is_empty() {
                "holds no shape: give one of box, sphere, cylinder, occupancy, mesh".to_string()
            } else {
                format!(
                    "holds {} shapes ({}); give exactly one per entry",
                    given.len(),
                    given.join(", ")
                )
            },
        ));
    }
    if o.mesh.is_none() {
        for (k, set) in [("offset", o.offset.is_some()), ("scale", o.scale.is_some())] {
            if set {
                return Err(c.err(&at(k), "goes with mesh only"));
            }
        }
    }
    let need = |v: &Option<Vec<f64>>, k: &str| -> Result<[f64; 3], Error> {
        let v = v.as_deref().ok_or_else(|| c.err(&at(k), "is required"))?;
        c.array::<3>(&at(k), v)
    };
    let need_pos = |v: Option<f64>, k: &str| -> Result<f64, Error> {
        let v = v.ok_or_else(|| c.err(&at(k), "is required"))?;
        c.positive(&at(k), v)
    };
    let shape = if let Some(b) = &o.box_ {
        let min = need(&b.min, "box.min")?;
        let max = need(&b.max, "box.max")?;
        if let Some(a) = (0..3).find(|&a| min[a] > max[a]) {
            return Err(c.err(
                &at("box.max"),
                format!(
                    "must not lie below box.min on axis {a} ({} < {})",
                    max[a], min[a]
                ),
            ));
        }
        Shape::Box { min, max }
    } else if let Some(s) = &o.sphere {
        Shape::Sphere {
            centre: need(&s.centre, "sphere.centre")?,
            radius: need_pos(s.radius, "sphere.radius")?,
        }
    } else if let Some(y) = &o.cylinder {
        Shape::Cylinder {
            base: need(&y.base, "cylinder.base")?,
            radius: need_pos(y.radius, "cylinder.radius")?,
            height: need_pos(y.height, "cylinder.height")?,
        }
    } else if let Some(p) = &o.occupancy {
        return Ok(ObstacleSpec::Occupancy(base.join(p)));
    } else {
        let p = o.mesh.as_deref().unwrap_or_default();
        let offset = match &o.offset {
            Some(v) => c.array::<3>(&at("offset"), v)?,
            None => [0.0; 3],
        };
        let scale = c.positive(&at("scale"), o.scale.unwrap_or(1.0))?;
        return Ok(ObstacleSpec::Mesh {
            path: base.join(p),
            offset,
            scale,
        });
    };
    let (lo, hi) = shape.bounds();
    if !box_meets_domain(grid, lo, hi) {
        return Err(c.err(
            &at(match shape {
                Shape::Box { .. } => "box",
                Shape::Sphere { .. } => "sphere",
                Shape::Cylinder { .. } => "cylinder",
            }),
            format!(
                "lies wholly outside the domain {:?}–{:?} (its bounds {lo:?}–{hi:?})",
                grid.min,
                grid.max()
            ),
        ));
    }
    Ok(ObstacleSpec::Shape(shape))
}

/// The region of interest: `"free"`, `"surface"` (with `surface_depth`,
/// default two voxels) or a mask file.
pub(super) fn resolve_region(
    c: &Ctx,
    region: Option<String>,
    depth: Option<f64>,
    voxel: f64,
    base: &Path,
) -> Result<Option<RegionSpec>, Error> {
    let is_surface = region.as_deref() == Some("surface");
    if let (Some(d), false) = (depth, is_surface) {
        let _ = d;
        return Err(c.err(
            "coverage.surface_depth",
            "goes with region = \"surface\" only",
        ));
    }
    Ok(match region.as_deref() {
        None => None,
        Some("free") => Some(RegionSpec::Free),
        Some("surface") => Some(RegionSpec::Surface {
            depth: c.positive("coverage.surface_depth", depth.unwrap_or(2.0 * voxel))?,
        }),
        Some(p) if p.to_ascii_lowercase().ends_with(".npy") => Some(RegionSpec::Mask(base.join(p))),
        Some(other) => {
            return Err(c.err(
                "coverage.region",
                format!("{other:?} is none of \"free\", \"surface\" or a mask file ending in .npy"),
            ))
        }
    })
}
