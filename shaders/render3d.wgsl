// The 3-D view of the coverage field (src/viz/render3d/): one invocation per
// pixel casts the camera ray (src/viz/render3d/camera.rs), intersects the
// agents' spheres, and walks the voxels of the domain box front to back
// (Amanatides-Woo traversal), skipping bricks that are wholly covered.
// Uncovered voxels (level < 255, i.e. Q < C*) are a translucent fog coloured
// by the slice colormap at Q; where the ray passes from a covered voxel into an
// uncovered one it meets the surface Q = C*, drawn shaded by the face crossed.
// Levels: src/viz/render3d/volume.rs (255 = covered, else floor(255 Q / C*)).
// Solid voxels (a run among obstacles: one bit each in `solid`, bricks holding
// one flagged by SOLID_BRICK) are opaque: the ray stops at the first one and
// draws the face it crossed, lit by the face's normal, so buildings, walls
// and hulls read as lit blocks in front of the fog behind them.

const BRICK: u32 = 8u; // keep in sync with volume::BRICK
const NONE: u32 = 256u; // no voxel yet
const OPAQUE: f32 = 0.985;
const SOLID_BRICK: u32 = 65536u; // keep in sync with volume::SOLID_BRICK
const SOLID_COLOUR: vec3<f32> = vec3<f32>(0.80, 0.77, 0.72);

// Keep in sync with ViewUniform in src/viz/render3d/gpu.rs.
struct View {
    eye: vec3<f32>,
    f: f32,
    right: vec3<f32>,
    cx: f32,
    up: vec3<f32>,
    cy: f32,
    fwd: vec3<f32>,
    density: f32,
    box_min: vec3<f32>,
    surface_alpha: f32,
    voxel: vec3<f32>,
    n_spheres: u32,
    n: vec3<u32>,
    width: u32,
    bricks: vec3<u32>,
    height: u32,
    light: vec3<f32>,
    vmax_frac: f32,
    background: vec4<f32>,
}

// Keep in sync with SphereRec in src/viz/render3d/gpu.rs.
struct Sphere {
    centre: vec3<f32>,
    radius: f32,
    colour: vec4<f32>,
}

@group(0) @binding(0) var<uniform> view: View;
@group(0) @binding(1) var<storage, read> vol: array<u32>;
@group(0) @binding(2) var<storage, read> bricks: array<u32>;
@group(0) @binding(3) var<storage, read> spheres: array<Sphere>;
@group(0) @binding(4) var<storage, read> lut: array<u32>;
@group(0) @binding(5) var<storage, read_write> out_px: array<u32>;
@group(0) @binding(6) var<storage, read> solid: array<u32>;

// Whether render voxel idx (x fastest) is solid.
fn is_solid(idx: u32) -> bool {
    return ((solid[idx >> 5u] >> (idx & 31u)) & 1u) == 1u;
}

// Lowest (bits 0-7) and highest (bits 8-15) level of brick b.
fn brick_at(b: vec3<u32>) -> u32 {
    return bricks[(b.z * view.bricks.y + b.y) * view.bricks.x + b.x];
}

// The slice colour of Q = level / 255 * C*: viridis(Q / vmax) by the CPU's
// table index rule (src/viz/colormap.rs).
fn fog_colour(level: u32) -> vec3<f32> {
    let t = f32(level) / 255.0 * view.vmax_frac;
    let k = min(u32(max(t, 0.0) * 256.0), 255u);
    return unpack4x8unorm(lut[k]).rgb;
}

// 1 / d with zero components replaced by a huge value of the same sign.
fn safe_inv(d: vec3<f32>) -> vec3<f32> {
    let tiny = vec3<f32>(1e-20);
    let s = select(vec3<f32>(1.0), vec3<f32>(-1.0), d < vec3<f32>(0.0));
    return 1.0 / select(d, s * tiny, abs(d) < tiny);
}

// Entry and exit distances of the ray o + t d through the box [lo, hi].
fn box_hit(o: vec3<f32>, inv: vec3<f32>, lo: vec3<f32>, hi: vec3<f32>) -> vec2<f32> {
    let t0 = (lo - o) * inv;
    let t1 = (hi - o) * inv;
    let tn = min(t0, t1);
    let tf = max(t0, t1);
    return vec2<f32>(max(max(tn.x, tn.y), tn.z), min(min(tf.x, tf.y), tf.z));
}

// The axis through whose face the ray leaves the box [lo, hi].
fn exit_axis(o: vec3<f32>, inv: vec3<f32>, lo: vec3<f32>, hi: vec3<f32>) -> u32 {
    let tf = max((lo - o) * inv, (hi - o) * inv);
    if tf.x <= tf.y && tf.x <= tf.z {
        return 0u;
    }
    if tf.y <= tf.z {
        return 1u;
    }
    return 2u;
}

fn axis_vec(a: u32) -> vec3<f32> {
    return select(select(vec3<f32>(0.0, 0.0, 1.0), vec3<f32>(0.0, 1.0, 0.0), a == 1u),
                  vec3<f32>(1.0, 0.0, 0.0), a == 0u);
}

// Front-to-back "over": a layer of colour col and opacity a behind what is
// already accumulated.
fn over(acc: ptr<function, vec3<f32>>, alpha: ptr<function, f32>, col: vec3<f32>, a: f32) {
    *acc += (1.0 - *alpha) * a * col;
    *alpha += (1.0 - *alpha) * a;
}

// The ray reaches a voxel of level lv at distance t, through a face across
// normal nrm (towards the eye). A change of level ends the current run (its fog is
// composited over its length); passing from covered into uncovered crosses
// the surface Q = C*, drawn shaded by that face. Fog opacity and surface
// opacity grow with the deficit 1 - Q/C*, so nearly covered voxels are faint
// and never-seen space is dense.
fn visit(lv: u32, t: f32, nrm: vec3<f32>, run_lv: ptr<function, u32>, run_t0: ptr<function, f32>,
         acc: ptr<function, vec3<f32>>, alpha: ptr<function, f32>) {
    if lv == *run_lv {
        return;
    }
    let prev = *run_lv;
    if prev < 255u {
        let deficit = 1.0 - f32(prev) / 255.0;
        let a = 1.0 - exp(-view.density * (0.1 + 0.9 * deficit) * max(t - *run_t0, 0.0));
        over(acc, alpha, fog_colour(prev), a);
    }
    if lv < 255u && prev == 255u {
        let shade = 0.45 + 0.55 * max(dot(nrm, view.light), 0.0);
        let deficit = 1.0 - f32(lv) / 255.0;
        over(acc, alpha, fog_colour(lv) * shade, view.surface_alpha * (0.25 + 0.75 * deficit));
    }
    *run_lv = lv;
    *run_t0 = t;
}

// The ray meets a solid voxel at distance t through a face across normal nrm:
// the fog run so far ends there, and the face is drawn opaque, lit by its
// normal (top faces brightest, the faces turned from the light darker).
fn hit_solid(t: f32, nrm: vec3<f32>, run_lv: ptr<function, u32>, run_t0: ptr<function, f32>,
             acc: ptr<function, vec3<f32>>, alpha: ptr<function, f32>) {
    let prev = *run_lv;
    if prev < 255u {
        let deficit = 1.0 - f32(prev) / 255.0;
        let a = 1.0 - exp(-view.density * (0.1 + 0.9 * deficit) * max(t - *run_t0, 0.0));
        over(acc, alpha, fog_colour(prev), a);
    }
    let shade = 0.32 + 0.68 * max(dot(nrm, view.light), 0.0) + 0.1 * max(nrm.z, 0.0);
    over(acc, alpha, SOLID_COLOUR * min(shade, 1.0), 1.0);
    *alpha = 1.0;
    *run_lv = NONE;
}

// The axis through whose face the ray enters the box [lo, hi].
fn entry_axis(o: vec3<f32>, inv: vec3<f32>, lo: vec3<f32>, hi: vec3<f32>) -> u32 {
    let tn = min((lo - o) * inv, (hi - o) * inv);
    if tn.x >= tn.y && tn.x >= tn.z {
        return 0u;
    }
    if tn.y >= tn.z {
        return 1u;
    }
    return 2u;
}

@compute @workgroup_size(8, 8, 1)
fn render3d(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= view.width || gid.y >= view.height {
        return;
    }
    let px = f32(gid.x) + 0.5;
    let py = f32(gid.y) + 0.5;
    let dir = normalize(view.fwd + ((px - view.cx) / view.f) * view.right
                        - ((py - view.cy) / view.f) * view.up);
    let o = view.eye;
    let inv = safe_inv(dir);

    // The nearest sphere in front of the eye.
    var ts = 3.0e38;
    var scol = vec3<f32>(0.0);
    for (var s = 0u; s < view.n_spheres; s++) {
        let sp = spheres[s];
        let oc = o - sp.centre;
        let b = dot(oc, dir);
        let c = dot(oc, oc) - sp.radius * sp.radius;
        let disc = b * b - c;
        if disc > 0.0 {
            let t = -b - sqrt(disc);
            if t > 0.0 && t < ts {
                ts = t;
                let nrm = normalize(oc + dir * t);
                let lam = max(dot(nrm, view.light), 0.0);
                let spec = pow(max(dot(reflect(-view.light, nrm), -dir), 0.0), 24.0);
                var col = sp.colour.rgb * (0.4 + 0.6 * lam) + vec3<f32>(0.3 * spec);
                // A dark rim outlines the sphere.
                let edge = dot(nrm, -dir);
                col = col * smoothstep(0.12, 0.3, edge);
                scol = col;
            }
        }
    }

    var acc = vec3<f32>(0.0);
    var alpha = 0.0;
    let lo = view.box_min;
    let hi = lo + vec3<f32>(view.n) * view.voxel;
    let tb = box_hit(o, inv, lo, hi);
    let t_end = min(tb.y, ts);
    var t = max(tb.x, 0.0);
    let eps = 1e-4 * min(min(view.voxel.x, view.voxel.y), view.voxel.z);
    let stp = vec3<i32>(select(vec3<i32>(-1), vec3<i32>(1), dir >= vec3<f32>(0.0)));
    let tdelta = abs(view.voxel * inv);
    let nmax = vec3<i32>(view.n) - vec3<i32>(1);
    // The current run of equal levels along the ray: its level (NONE before
    // the first voxel) and where it began. A run is composited when the level
    // changes, so long stretches of one level cost one exp.
    var run_lv = NONE;
    var run_t0 = t;
    var last_axis = entry_axis(o, inv, lo, hi);
    let cap = 4u * (view.n.x + view.n.y + view.n.z) + 64u;
    var iters = 0u;
    var done = t >= t_end;
    loop {
        if done || alpha > OPAQUE || iters > cap {
            break;
        }
        iters += 1u;
        let p = o + dir * (t + eps);
        var c = clamp(vec3<i32>(floor((p - lo) / view.voxel)), vec3<i32>(0), nmax);
        let b = vec3<u32>(c) / BRICK;
        let bw = brick_at(b);
        let bmin = bw & 255u;
        if bmin == ((bw >> 8u) & 255u) && (bw & SOLID_BRICK) == 0u {
            // One level in the whole brick (covered, or never seen), no solid: cross it in one step.
            visit(bmin, t, -vec3<f32>(stp) * axis_vec(last_axis), &run_lv, &run_t0, &acc, &alpha);
            let blo = lo + vec3<f32>(b * BRICK) * view.voxel;
            let bhi = min(blo + f32(BRICK) * view.voxel, hi);
            last_axis = exit_axis(o, inv, blo, bhi);
            t = max(box_hit(o, inv, blo, bhi).y, t + eps);
            done = t >= t_end;
            continue;
        }
        // Voxel traversal inside the brick: the linear index moves with the
        // voxel, and the brick is left when the stepped coordinate reaches
        // its exit value on that axis (the brick's far face or the grid's).
        let bstart = vec3<i32>(b * BRICK);
        let bend = min(bstart + vec3<i32>(i32(BRICK)), vec3<i32>(view.n));
        let exit = select(bstart - vec3<i32>(1), bend, stp > vec3<i32>(0));
        let strides = vec3<i32>(1, i32(view.n.x), i32(view.n.x * view.n.y)) * stp;
        var idx = (c.z * i32(view.n.y) + c.y) * i32(view.n.x) + c.x;
        let next = lo + vec3<f32>(c + max(stp, vec3<i32>(0))) * view.voxel;
        var tmax = (next - o) * inv;
        loop {
            iters += 1u;
            let nrm = -vec3<f32>(stp) * axis_vec(last_axis);
            if is_solid(u32(idx)) {
                hit_solid(t, nrm, &run_lv, &run_t0, &acc, &alpha);
                done = true;
                break;
            }
            let lv = (vol[u32(idx) >> 2u] >> ((u32(idx) & 3u) * 8u)) & 255u;
            visit(lv, t, nrm, &run_lv, &run_t0, &acc, &alpha);
            t = min(min(tmax.x, tmax.y), tmax.z);
            if t >= t_end || alpha > OPAQUE || iters > cap {
                done = true;
                break;
            }
            if tmax.x <= tmax.y && tmax.x <= tmax.z {
                c.x += stp.x;
                idx += strides.x;
                tmax.x += tdelta.x;
                last_axis = 0u;
                if c.x == exit.x {
                    break;
                }
            } else if tmax.y <= tmax.z {
                c.y += stp.y;
                idx += strides.y;
                tmax.y += tdelta.y;
                last_axis = 1u;
                if c.y == exit.y {
                    break;
                }
            } else {
                c.z += stp.z;
                idx += strides.z;
                tmax.z += tdelta.z;
                last_axis = 2u;
                if c.z == exit.z {
                    break;
                }
            }
        }
    }
    // The last run ends where the ray leaves the box or meets a sphere.
    visit(NONE, min(t, t_end), vec3<f32>(0.0), &run_lv, &run_t0, &acc, &alpha);

    var rgb = acc;
    if ts < 3.0e38 {
        rgb += (1.0 - alpha) * scol;
    } else {
        rgb += (1.0 - alpha) * view.background.rgb;
    }
    out_px[gid.y * view.width + gid.x] = pack4x8unorm(vec4<f32>(rgb, 1.0));
}
