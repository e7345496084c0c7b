// sensing.wgsl: the spherical-sector sensing function S (paper eq. 3-5) and its
// analytic derivatives in the agent's position, pitch and yaw.
//
// Mirrors src/model/sensing.rs function by function (same names); keep the two
// in sync. Prepended to every kernel source (src/field/gpu/source.rs).
//
// Differences forced by f32 and WGSL, none of them changing the mathematics:
// - Points are passed as the apex-relative Offset r = p~ - p = l - f (below),
//   formed by the caller from integer voxel offsets (common.wgsl), so that
//   |r| <= R carries f32's full relative precision instead of that of 200 m
//   world coordinates, and c1 = R^2 - d^2 is evaluated without the cancellation
//   of R^2 - dot(r, r) near the sphere, where dS/dC1 -> 1 makes grad S jump.
// - The camera axis and its Theta/Psi derivatives are precomputed by the host
//   in f64 (Sensor below; SensorRec::new in src/field/gpu/layout.rs, from
//   camera_axis in src/model/sensing.rs): WGSL only guarantees 2^-11 absolute error for
//   sin/cos, so the kernels never evaluate the axis themselves.
// - phi = atan2(|r x x_B|, r . x_B) (polar_angle, a portable polynomial) instead
//   of acos(mu), which loses half the f32 digits near phi = 0.
// - (1/C3^2 - 1/C2^2) / sin(phi) is evaluated as -4 alpha phi / ((C2 C3)^2 sin(phi)),
//   the same quantity without cancellation; its limit -4/alpha^3 at phi -> 0 is
//   reached by replacing phi/sin(phi) with 1 below PHI_SMALL.

// Below this polar angle (rad), phi / sin(phi) is taken as 1 (docs/model.md 2).
const PHI_SMALL: f32 = 1e-4;
// Below this distance (m) from the apex the direction is undefined: the point
// is taken to lie on the camera axis (apex_value).
const D_MIN: f32 = 1e-9;
const PI: f32 = 3.14159265358979;

// A sensor pose and its cone as the kernels need it.
// Keep in sync with SensorRec in src/field/gpu/layout.rs.
struct Sensor {
    // Camera axis x_B = (cPsi cTheta, sPsi cTheta, -sTheta) (eq. 4).
    axis: vec3<f32>,
    // Range R, m.
    range: f32,
    // d x_B / d Theta.
    axis_dtheta: vec3<f32>,
    // Half-angle alpha, rad.
    half_angle: f32,
    // d x_B / d Psi.
    axis_dpsi: vec3<f32>,
    // cos(alpha).
    cos_half: f32,
    // R^2 = range_sq_hi + range_sq_lo (f32 pair of the f64 value).
    range_sq_hi: f32,
    range_sq_lo: f32,
    // The pitch axis w_Theta = (-sPsi, cPsi, 0) without its zero z, host-computed
    // in f64 (pitch_axis in src/model/quadrature.rs; the by-parts quadrature).
    pitch: vec2<f32>,
}

// A voxel centre relative to a point: r = l - f with l = n h the lattice part
// (integer voxel offset n times h, exact for dyadic h) and f the point's offset
// from its anchor voxel centre (|f| <= h/2); l2 = |l|^2 (exact) and
// lf = f . (2 l - f), so that d^2 = |r|^2 = l2 - lf.
struct Offset {
    r: vec3<f32>,
    l2: f32,
    lf: f32,
}

// rho^2 - d^2 for rho^2 = hi + lo: (hi - l2) is exact near the sphere (Sterbenz).
fn margin(rho2_hi: f32, rho2_lo: f32, o: Offset) -> f32 {
    return (rho2_hi - o.l2) + (rho2_lo + o.lf);
}

// S and its derivatives with respect to the agent's state at one point.
struct SensingGrad {
    s: f32,
    dp: vec3<f32>,
    dtheta: f32,
    dpsi: f32,
}

// atan2(y, x) for y >= 0, in [0, pi], to about 1e-7 rad on every GPU:
// reduction to [0, tan(pi/8)] and the alternating Taylor series of atan to t^15
// (truncation error below 0.4143^17 / 17 = 2e-8).
fn polar_angle(y: f32, x: f32) -> f32 {
    let ax = abs(x);
    let big = max(ax, y);
    let small = min(ax, y);
    var t = 0.0;
    if (big > 0.0) {
        t = small / big;
    }
    var base = 0.0;
    if (t > 0.41421356) {
        t = (t - 1.0) / (t + 1.0);
        base = 0.25 * PI;
    }
    let t2 = t * t;
    let p = t * (1.0 + t2 * (-1.0 / 3.0 + t2 * (1.0 / 5.0 + t2 * (-1.0 / 7.0 + t2 * (1.0 / 9.0
        + t2 * (-1.0 / 11.0 + t2 * (1.0 / 13.0 - t2 / 15.0)))))));
    var a = base + p;
    if (y > ax) {
        a = 0.5 * PI - a;
    }
    if (x < 0.0) {
        a = PI - a;
    }
    return a;
}

// S = C1 C2 C3 / (C2 C3 + C1 C3 + C1 C2) (eq. 5); zero when any Ck is zero.
fn sector_combine(c1: f32, c2: f32, c3: f32) -> f32 {
    if (c1 <= 0.0 || c2 <= 0.0 || c3 <= 0.0) {
        return 0.0;
    }
    return c1 * c2 * c3 / (c2 * c3 + c1 * c3 + c1 * c2);
}

// S at the apex itself: the limit along the camera axis, S(phi = 0, d = 0); the
// derivatives vanish there (a parked agent still covers its own voxel).
fn apex_value(range: f32, half_angle: f32) -> f32 {
    return sector_combine(range * range, half_angle, half_angle);
}

// The sensing function S(q, p~) (eq. 3-5) at the apex-relative offset o (r = p~ - p).
fn sensing(sensor: Sensor, o: Offset) -> f32 {
    let r = o.r;
    let d2 = o.l2 - o.lf;
    let c1 = margin(sensor.range_sq_hi, sensor.range_sq_lo, o);
    if (c1 <= 0.0) {
        return 0.0;
    }
    // At the apex the point is taken to lie on the axis (phi = 0).
    if (d2 < D_MIN * D_MIN) {
        return apex_value(sensor.range, sensor.half_angle);
    }
    let d = sqrt(d2);
    let along = dot(r, sensor.axis);
    // Reject by the dot product before any angle: phi < alpha <=> mu > cos(alpha).
    if (along <= sensor.cos_half * d) {
        return 0.0;
    }
    let phi = polar_angle(length(cross(r, sensor.axis)), along);
    return sector_combine(c1, sensor.half_angle - phi, sensor.half_angle + phi);
}

// S and its analytic derivatives in the agent's position, pitch and yaw at the
// apex-relative offset o (r = p~ - p).
// With r^ = r/d, mu = r^ . x_B = cos(phi) (docs/model.md 2): dS/dCk = S^2/Ck^2,
// dc1/dp = 2 r, dmu/dp = -(x_B - mu r^)/d, dphi/d(.) = -dmu/d(.) / sin(phi),
// dS/dphi = S^2 (1/C3^2 - 1/C2^2).
fn sensing_grad(sensor: Sensor, o: Offset) -> SensingGrad {
    var out = SensingGrad(0.0, vec3<f32>(0.0), 0.0, 0.0);
    let r = o.r;
    let d2 = o.l2 - o.lf;
    let c1 = margin(sensor.range_sq_hi, sensor.range_sq_lo, o);
    if (c1 <= 0.0) {
        return out;
    }
    if (d2 < D_MIN * D_MIN) {
        out.s = apex_value(sensor.range, sensor.half_angle);
        return out;
    }
    let d = sqrt(d2);
    let along = dot(r, sensor.axis);
    if (along <= sensor.cos_half * d) {
        return out;
    }
    let alpha = sensor.half_angle;
    let cross_len = length(cross(r, sensor.axis));
    let phi = polar_angle(cross_len, along);
    let c2 = alpha - phi;
    let c3 = alpha + phi;
    let s = sector_combine(c1, c2, c3);
    if (s <= 0.0) {
        return out;
    }
    let s2 = s * s;
    let ds_dc1 = s2 / (c1 * c1);
    // k = (1/C3^2 - 1/C2^2) / sin(phi) = -4 alpha phi / ((C2 C3)^2 sin(phi)),
    // finite as phi -> 0 (limit -4/alpha^3).
    let sin_phi = cross_len / d;
    var phi_over_sin = 1.0;
    if (phi >= PHI_SMALL) {
        phi_over_sin = phi / sin_phi;
    }
    let c23 = c2 * c3;
    let k = -4.0 * alpha * phi_over_sin / (c23 * c23);
    // dS/d(.) = dS/dphi * dphi/d(.) = -S^2 k dmu/d(.).
    let rhat = r / d;
    let mu = along / d;
    let dmu_dp = -(sensor.axis - mu * rhat) / d;
    out.s = s;
    out.dp = ds_dc1 * 2.0 * r - s2 * k * dmu_dp;
    out.dtheta = -s2 * k * dot(rhat, sensor.axis_dtheta);
    out.dpsi = -s2 * k * dot(rhat, sensor.axis_dpsi);
    return out;
}
