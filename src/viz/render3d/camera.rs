//! The camera of the 3-D view: an orbit about a target point with `+z` up and
//! a pinhole projection whose principal point may sit off the image centre
//! (so that a legend panel can take the right of the picture).
//!
//! Conventions, used alike by the WGSL ray generation (`shaders/render3d.wgsl`)
//! and the CPU overlay:
//!
//! - azimuth `az` is measured in the x–y plane from `+x` towards `+y`,
//!   elevation `el` above that plane; the eye sits at
//!   `target + dist (cos el cos az, cos el sin az, sin el)`;
//! - `fwd` points from the eye to the target, `right = fwd × ẑ` normalized,
//!   `up = right × fwd`;
//! - a point `p` with `d = p − eye` projects to pixel coordinates
//!   `x = cx + f (d·right)/(d·fwd)`, `y = cy − f (d·up)/(d·fwd)` (y down),
//!   where `f` is the focal length in pixels; pixel `(i, j)` covers
//!   `[i, i+1) × [j, j+1)`, so its centre is `(i + ½, j + ½)`;
//! - the ray through pixel coordinates `(x, y)` has the direction
//!   `fwd + ((x − cx)/f) right − ((y − cy)/f) up`, normalized.

use crate::error::Error;
use glam::DVec3;

/// Vertical field of view of the default view, degrees.
pub const DEFAULT_FOV_DEG: f64 = 32.0;
/// Azimuth of the default 3/4 view, degrees.
pub const DEFAULT_AZ_DEG: f64 = -58.0;
/// Elevation of the default 3/4 view, degrees.
pub const DEFAULT_EL_DEG: f64 = 28.0;

/// An orbit camera with a pinhole projection.
#[derive(Clone, Debug, PartialEq)]
pub struct Camera {
    /// Eye position, m.
    pub eye: DVec3,
    /// Unit vector from the eye towards the target.
    pub fwd: DVec3,
    /// Unit vector to the right of the picture.
    pub right: DVec3,
    /// Unit vector up the picture.
    pub up: DVec3,
    /// Focal length, px.
    pub f: f64,
    /// Principal point, px.
    pub cx: f64,
    /// See `cx`.
    pub cy: f64,
    /// Azimuth, degrees (as given).
    pub az_deg: f64,
    /// Elevation, degrees (as given).
    pub el_deg: f64,
    /// Distance from the eye to the target, m.
    pub dist: f64,
}

/// Where the 3-D view is drawn inside the picture: a rectangle
/// `[x0, y0, width, height]` in pixels; the principal point is its centre and
/// the vertical field of view spans its height.
pub type Viewport = [f64; 4];

impl Camera {
    /// The camera at azimuth `az_deg`, elevation `el_deg` (|el| ≤ 89°) and
    /// distance `dist` (m) from `target`, with vertical field of view
    /// `fov_deg` over the viewport `vp`.
    pub fn orbit(
        target: [f64; 3],
        az_deg: f64,
        el_deg: f64,
        dist: f64,
        fov_deg: f64,
        vp: Viewport,
    ) -> Result<Camera, Error> {
        let bad = |msg: String| Error::Argument {
            arg: "--camera".into(),
            msg,
        };
        if !az_deg.is_finite() {
            return Err(bad(format!("azimuth must be a number, got {az_deg}")));
        }
        if el_deg.is_nan() || el_deg.abs() > 89.0 {
            return Err(bad(format!(
                "elevation must lie in [-89, 89] degrees, got {el_deg}"
            )));
        }
        if !(dist.is_finite() && dist > 0.0) {
            return Err(bad(format!("distance must be positive, got {dist}")));
        }
        let (az, el) = (az_deg.to_radians(), el_deg.to_radians());
        let dir = DVec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
        let t = DVec3::from_array(target);
        let eye = t + dist * dir;
        let fwd = -dir;
        let right = fwd.cross(DVec3::Z).normalize();
        let up = right.cross(fwd);
        let f = 0.5 * vp[3] / (0.5 * fov_deg.to_radians()).tan();
        Ok(Camera {
            eye,
            fwd,
            right,
            up,
            f,
            cx: vp[0] + 0.5 * vp[2],
            cy: vp[1] + 0.5 * vp[3],
            az_deg,
            el_deg,
            dist,
        })
    }

    /// The camera at `az_deg`, `el_deg` aimed at the centre of the box
    /// `[lo, hi]`, at the smallest distance at which all eight corners project
    /// inside the viewport shrunk by `margin` px on every side.
    pub fn fit_box(
        lo: [f64; 3],
        hi: [f64; 3],
        az_deg: f64,
        el_deg: f64,
        vp: Viewport,
        margin: f64,
    ) -> Result<Camera, Error> {
        let c = [
            0.5 * (lo[0] + hi[0]),
            0.5 * (lo[1] + hi[1]),
            0.5 * (lo[2] + hi[2]),
        ];
        let r = 0.5 * DVec3::from_array(hi).distance(DVec3::from_array(lo));
        let fits = |d: f64| -> Result<bool, Error> {
            let cam = Camera::orbit(c, az_deg, el_deg, d, DEFAULT_FOV_DEG, vp)?;
            Ok(box_corners(lo, hi).iter().all(|&p| {
                cam.project(p).is_some_and(|(x, y, _)| {
                    x >= vp[0] + margin
                        && x <= vp[0] + vp[2] - margin
                        && y >= vp[1] + margin
                        && y <= vp[1] + vp[3] - margin
                })
            }))
        };
        // Bisection between a distance that fits and one that does not.
        let (mut near, mut far) = (r.max(1e-6), 2.0 * r.max(1e-6));
        while !fits(far)? {
            far *= 2.0;
            if far > 1e6 * r.max(1e-6) {
                break;
            }
        }
        for _ in 0..50 {
            let mid = 0.5 * (near + far);
            if fits(mid)? {
                far = mid;
            } else {
                near = mid;
            }
        }
        Camera::orbit(c, az_deg, el_deg, far, DEFAULT_FOV_DEG, vp)
    }

    /// Pixel coordinates `(x, y)` and depth along `fwd` (m) of the world point
    /// `p`; `None` behind or too close to the eye (depth ≤ 1 mm).
    pub fn project(&self, p: [f64; 3]) -> Option<(f64, f64, f64)> {
        let d = DVec3::from_array(p) - self.eye;
        let z = d.dot(self.fwd);
        if z <= 1e-3 {
            return None;
        }
        Some((
            self.cx + self.f * d.dot(self.right) / z,
            self.cy - self.f * d.dot(self.up) / z,
            z,
        ))
    }

    /// The unit direction of the ray through pixel coordinates `(x, y)`.
    pub fn ray(&self, x: f64, y: f64) -> DVec3 {
        (self.fwd + ((x - self.cx) / self.f) * self.right - ((y - self.cy) / self.f) * self.up)
            .normalize()
    }

    /// Whether the face of a box with outward normal `n` through the point
    /// `on` faces the eye.
    pub fn faces(&self, on: [f64; 3], n: [f64; 3]) -> bool {
        (self.eye - DVec3::from_array(on)).dot(DVec3::from_array(n)) > 0.0
    }
}

/// The eight corners of the box `[lo, hi]`, corner `k` taking `hi` on axis
/// `a` where bit `a` of `k` is set.
pub fn box_corners(lo: [f64; 3], hi: [f64; 3]) -> [[f64; 3]; 8] {
    std::array::from_fn(|k| std::array::from_fn(|a| if k >> a & 1 == 1 { hi[a] } else { lo[a] }))
}

/// Parse `--camera AZ,EL[,DIST]` (degrees, degrees, metres).
pub fn parse_camera(s: &str) -> Result<(f64, f64, Option<f64>), Error> {
    let bad = || Error::Argument {
        arg: "--camera".into(),
        msg: format!("expected AZ,EL[,DIST] (degrees, degrees, metres), got {s:?}"),
    };
    let parts: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>().map_err(|_| bad()))
        .collect::<Result<_, _>>()?;
    match parts[..] {
        [az, el] => Ok((az, el, None)),
        [az, el, d] => Ok((az, el, Some(d))),
        _ => Err(bad()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const VP: Viewport = [0.0, 0.0, 800.0, 600.0];

    fn close(a: f64, b: f64) {
        assert!((a - b).abs() < 1e-9, "{a} vs {b}");
    }

    #[test]
    fn looking_down_minus_x() {
        // az 0, el 0: the eye on +x at 10 m, looking along −x; right = +y, up = +z.
        let cam = Camera::orbit([0.0; 3], 0.0, 0.0, 10.0, 90.0, VP).unwrap();
        close(cam.eye.x, 10.0);
        assert!(cam.right.abs_diff_eq(DVec3::Y, 1e-12));
        assert!(cam.up.abs_diff_eq(DVec3::Z, 1e-12));
        // fov 90° over 600 px: f = 300 / tan 45° = 300.
        close(cam.f, 300.0);
        // The target at the principal point, depth 10.
        let (x, y, z) = cam.project([0.0; 3]).unwrap();
        close(x, 400.0);
        close(y, 300.0);
        close(z, 10.0);
        // (0, 1, 0): right by 1 m at depth 10 → 300 · 1/10 = 30 px right.
        let (x, y, _) = cam.project([0.0, 1.0, 0.0]).unwrap();
        close(x, 430.0);
        close(y, 300.0);
        // (5, 0, 2.5): depth 5, up 2.5 m → 300 · 0.5 = 150 px up.
        let (x, y, z) = cam.project([5.0, 0.0, 2.5]).unwrap();
        close(x, 400.0);
        close(y, 150.0);
        close(z, 5.0);
        // Behind the eye: not projected.
        assert!(cam.project([11.0, 0.0, 0.0]).is_none());
    }

    #[test]
    fn az_90_el_45() {
        // az 90°, el 45°, dist √2 about (1, 2, 3): the eye at (1, 3, 4).
        let cam = Camera::orbit([1.0, 2.0, 3.0], 90.0, 45.0, 2f64.sqrt(), 90.0, VP).unwrap();
        assert!(cam.eye.abs_diff_eq(DVec3::new(1.0, 3.0, 4.0), 1e-12));
        // fwd = (0, −1, −1)/√2, right = fwd × z = (−1, 0, 0), up = (0, −1, 1)/√2.
        let s = 0.5f64.sqrt();
        assert!(cam.fwd.abs_diff_eq(DVec3::new(0.0, -s, -s), 1e-12));
        assert!(cam.right.abs_diff_eq(DVec3::new(-1.0, 0.0, 0.0), 1e-12));
        assert!(cam.up.abs_diff_eq(DVec3::new(0.0, -s, s), 1e-12));
        // (0, 2, 3): d = (−1, −1, −1), 1 m along right = −x at depth √2:
        // x = 400 + 300/√2.
        let (x, y, z) = cam.project([0.0, 2.0, 3.0]).unwrap();
        close(x, 400.0 + 300.0 / 2f64.sqrt());
        close(y, 300.0);
        close(z, 2f64.sqrt());
        // (1, 2, 4): d = (0, −1, 0); depth s, up s → y = 300 − 300 = 0.
        let (x, y, _) = cam.project([1.0, 2.0, 4.0]).unwrap();
        close(x, 400.0);
        close(y, 0.0);
    }

    #[test]
    fn ray_inverts_projection() {
        let cam = Camera::orbit([3.0, -2.0, 5.0], -58.0, 28.0, 40.0, 32.0, VP).unwrap();
        for p in [[3.0, -2.0, 5.0], [10.0, 4.0, -1.0], [-7.0, 0.5, 9.0]] {
            let (x, y, z) = cam.project(p).unwrap();
            let d = cam.ray(x, y);
            let q = cam.eye + d * (z / d.dot(cam.fwd));
            assert!(q.abs_diff_eq(DVec3::from_array(p), 1e-9), "{q} vs {p:?}");
        }
        // The principal point's ray is fwd.
        assert!(cam.ray(400.0, 300.0).abs_diff_eq(cam.fwd, 1e-12));
    }

    #[test]
    fn fitted_box_is_inside_and_tight() {
        let (lo, hi) = ([0.0; 3], [200.0, 200.0, 100.0]);
        let cam = Camera::fit_box(lo, hi, DEFAULT_AZ_DEG, DEFAULT_EL_DEG, VP, 30.0).unwrap();
        let mut ext = [f64::MAX, f64::MIN, f64::MAX, f64::MIN];
        for p in box_corners(lo, hi) {
            let (x, y, _) = cam.project(p).unwrap();
            ext = [ext[0].min(x), ext[1].max(x), ext[2].min(y), ext[3].max(y)];
        }
        assert!(ext[0] >= 30.0 - 1e-6 && ext[1] <= 770.0 + 1e-6);
        assert!(ext[2] >= 30.0 - 1e-6 && ext[3] <= 570.0 + 1e-6);
        // Tight: one side touches its margin (within 0.5 px).
        let slack = [ext[0] - 30.0, 770.0 - ext[1], ext[2] - 30.0, 570.0 - ext[3]];
        assert!(
            slack.iter().cloned().fold(f64::MAX, f64::min) < 0.5,
            "{slack:?}"
        );
        close(cam.dist, cam.eye.distance(DVec3::new(100.0, 100.0, 50.0)));
    }

    #[test]
    fn corners_faces_and_parsing() {
        let c = box_corners([0.0; 3], [1.0, 2.0, 3.0]);
        assert_eq!(c[0], [0.0, 0.0, 0.0]);
        assert_eq!(c[5], [1.0, 0.0, 3.0]);
        assert_eq!(c[7], [1.0, 2.0, 3.0]);
        let cam = Camera::orbit([0.0; 3], 0.0, 30.0, 10.0, 30.0, VP).unwrap();
        assert!(cam.faces([1.0, 0.0, 0.0], [1.0, 0.0, 0.0]));
        assert!(!cam.faces([-1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]));
        assert!(cam.faces([0.0, 0.0, 1.0], [0.0, 0.0, 1.0]));
        assert_eq!(parse_camera("-60, 30").unwrap(), (-60.0, 30.0, None));
        assert_eq!(
            parse_camera("10,20,300").unwrap(),
            (10.0, 20.0, Some(300.0))
        );
        assert!(parse_camera("10").unwrap_err().is_input());
        assert!(parse_camera("a,b").unwrap_err().is_input());
        let e = Camera::orbit([0.0; 3], 0.0, 90.0, 1.0, 30.0, VP).unwrap_err();
        assert!(e.is_input() && e.to_string().contains("elevation"), "{e}");
    }
}
