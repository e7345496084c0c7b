// local_terms.wgsl: twin of `local_terms_one` in src/field/cpu.rs (midpoint)
// and of `local_terms_reference` in src/field/reference.rs (both quadratures).
//
// Per agent, with w = C* - Q'_i (map augmentation, eq. 24-26: inside a
// neighbour ball w <= 0, so h' = h'' = 0 and the voxel adds nothing):
//   a0 = sum h''(w) S^2,  h1_s = sum h'(w) S   over the voxels of D  (eq. 12)
// and the gradient terms (eq. 15-21) by the quadrature params.quadrature
// (Quadrature::code, src/model/quadrature.rs):
// - midpoint (0), over the voxels of D in the footprint (the agent's box is
//   the host's footprint_box, within the box of side 2R/h + 1 around the apex):
//     grad_p = sum h'(w) dS/dp,  d_theta = sum h'(w) dS/dTheta,  d_psi = sum h'(w) dS/dPsi;
// - by parts (1), over the voxels of D and of its ghost layer in the
//   footprint (the agent's box is the host's ghost_footprint_box, shifted by
//   one), with
//   g = grad h' by central differences of h' (zero outside D and in the balls):
//     grad_p = sum S g,  d_theta = sum S w_Theta . (r x g),  d_psi = sum S z . (r x g).
// All times h^3 on the host.
// Dispatch (wg_per_item, n_agents, 1): agent a takes its first agents[a].wg
// workgroups (the others exit), so its partials do not depend on the other
// agents of the dispatch (a group's members: src/field/gpu/group.rs). Each
// workgroup reduces its share to one
// partial (two vec4) in f32, in the packed order of LocalIntegrals::from_array
// (src/model/coverage.rs; keep in sync): (grad_p.xyz, d_theta), (d_psi, a0,
// h1_s, 0). The host sums the partials of an agent in f64.

// Quadrature::code() values (src/model/quadrature.rs).
const QUADRATURE_MIDPOINT: u32 = 0u;
const QUADRATURE_BY_PARTS: u32 = 1u;

@group(0) @binding(0) var<uniform> params: ItemParams;
@group(0) @binding(1) var<storage, read> agents: array<AgentRec>;
@group(0) @binding(2) var<storage, read> balls: array<BallRec>;
// Per workgroup: (grad_p.xyz, d_theta), (d_psi, a0, h1_s, 0).
@group(0) @binding(3) var<storage, read_write> partials: array<vec4<f32>>;

var<workgroup> red_a: array<vec4<f32>, WG>;
var<workgroup> red_b: array<vec4<f32>, WG>;

// w = C* - Q'_u at the signed voxel u of the field at `base` (member_base)
// for the agent's balls [ball_start, ball_start + ball_count), or -1 (no
// weight: h' = h'' = 0) outside the grid, inside a ball (eq. 24-26) or where
// Q >= C* (`deficit` in src/field/reference.rs).
fn weight_at(base: u32, ball_start: u32, ball_count: u32, u: vec3<i32>) -> f32 {
    if (!in_grid_i(u)) {
        return -1.0;
    }
    let g = vec3<u32>(u);
    for (var b = 0u; b < ball_count; b++) {
        if (in_ball(balls[ball_start + b], g)) {
            return -1.0;
        }
    }
    let q = q_load(base + voxel_index(g));
    if (!is_under(q)) {
        return -1.0;
    }
    return deficit(q);
}

// grad h' at voxel x by central differences (eq. 15-21 by parts):
// (h'(x + h e_a) - h'(x - h e_a)) / 2h for each axis a, from the values of h'
// at the six neighbours (minus, plus; zero outside D).
// Keep in sync with central_gradient in src/model/quadrature.rs.
fn central_gradient(minus: vec3<f32>, plus: vec3<f32>, h: f32) -> vec3<f32> {
    return (plus - minus) * (0.5 / h);
}

// One voxel's share of the gradient terms in the by-parts form (eq. 15-21 by
// parts): with S at the voxel, g = grad h' there and r = p~ - p,
// (S g, S w_Theta . (r x g), S z . (r x g)), the integrands of
// int h' grad_p S, int h' dS/dTheta and int h' dS/dPsi.
// Keep in sync with by_parts_terms in src/model/quadrature.rs.
struct ByPartsTerms {
    grad_p: vec3<f32>,
    d_theta: f32,
    d_psi: f32,
}

fn by_parts_terms(s: f32, g: vec3<f32>, r: vec3<f32>, pitch: vec3<f32>) -> ByPartsTerms {
    let c = cross(r, g);
    return ByPartsTerms(s * g, s * dot(pitch, c), s * c.z);
}

// h' at the six neighbours of u and their central difference (eq. 15-21 by parts).
fn grad_h_prime(base: u32, ball_start: u32, ball_count: u32, u: vec3<i32>) -> vec3<f32> {
    let ex = vec3<i32>(1, 0, 0);
    let ey = vec3<i32>(0, 1, 0);
    let ez = vec3<i32>(0, 0, 1);
    let minus = vec3<f32>(
        penalty_prime(weight_at(base, ball_start, ball_count, u - ex)),
        penalty_prime(weight_at(base, ball_start, ball_count, u - ey)),
        penalty_prime(weight_at(base, ball_start, ball_count, u - ez)),
    );
    let plus = vec3<f32>(
        penalty_prime(weight_at(base, ball_start, ball_count, u + ex)),
        penalty_prime(weight_at(base, ball_start, ball_count, u + ey)),
        penalty_prime(weight_at(base, ball_start, ball_count, u + ez)),
    );
    return central_gradient(minus, plus, grid.h);
}

@compute @workgroup_size(256)
fn local_terms(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let a = wid.y;
    let ag = agents[a];
    // Uniform in the workgroup: a workgroup beyond the agent's spread exits
    // before any barrier.
    if (wid.x >= ag.wg) {
        return;
    }
    let base = member_base(ag.member);
    let sensor = ag.sensor;
    let nb = ag.bn.x * ag.bn.y * ag.bn.z;
    let stride = ag.wg * WG;
    var acc_a = vec4<f32>(0.0);
    var acc_b = vec4<f32>(0.0);
    if (params.quadrature == QUADRATURE_BY_PARTS) {
        // The box is the ghost box: box voxel v is voxel v - 1 of the grid.
        let pitch = vec3<f32>(sensor.pitch, 0.0);
        var walk = box_walk(ag.bn, wid.x * WG + lid, stride);
        for (var v = wid.x * WG + lid; v < nb; v += stride) {
            let u = vec3<i32>(ag.b0 + walk.at) - vec3<i32>(1);
            box_walk_next(&walk);
            let o = offset_to_i(ag.anchor, ag.frac, u);
            // S only (ghost voxels too); no field read outside the footprint.
            let s = sensing(sensor, o);
            if (s <= 0.0) {
                continue;
            }
            // a0 and h1_s over the voxels of D only (w = -1 at ghost voxels).
            let w = weight_at(base, ag.ball_start, ag.ball_count, u);
            let g = grad_h_prime(base, ag.ball_start, ag.ball_count, u);
            let t = by_parts_terms(s, g, o.r, pitch);
            acc_a += vec4<f32>(t.grad_p, t.d_theta);
            acc_b += vec4<f32>(t.d_psi, penalty_second(w) * s * s, penalty_prime(w) * s, 0.0);
        }
    } else {
        var walk = box_walk(ag.bn, wid.x * WG + lid, stride);
        for (var v = wid.x * WG + lid; v < nb; v += stride) {
            let g = ag.b0 + walk.at;
            box_walk_next(&walk);
            let o = offset_to(ag.anchor, ag.frac, g);
            // The closed sensing ball, then the cone (the apex voxel, on the axis by
            // convention, passes), before any field read.
            let d2 = o.l2 - o.lf;
            if (margin(sensor.range_sq_hi, sensor.range_sq_lo, o) < 0.0
                || (d2 >= D_MIN * D_MIN && dot(o.r, sensor.axis) <= sensor.cos_half * sqrt(d2))) {
                continue;
            }
            var covered = false;
            for (var b = 0u; b < ag.ball_count; b++) {
                if (in_ball(balls[ag.ball_start + b], g)) {
                    covered = true;
                    break;
                }
            }
            if (covered) {
                continue;
            }
            let q = q_load(base + voxel_index(g));
            if (!is_under(q)) {
                continue;
            }
            let w = deficit(q);
            let sg = sensing_grad(sensor, o);
            if (sg.s > 0.0) {
                let h1 = penalty_prime(w);
                acc_a += vec4<f32>(h1 * sg.dp, h1 * sg.dtheta);
                acc_b += vec4<f32>(h1 * sg.dpsi, penalty_second(w) * sg.s * sg.s, h1 * sg.s, 0.0);
            }
        }
    }
    red_a[lid] = acc_a;
    red_b[lid] = acc_b;
    workgroupBarrier();
    for (var s = WG / 2u; s > 0u; s = s >> 1u) {
        if (lid < s) {
            red_a[lid] += red_a[lid + s];
            red_b[lid] += red_b[lid + s];
        }
        workgroupBarrier();
    }
    if (lid == 0u) {
        let o = 2u * (a * params.wg_per_item + wid.x);
        partials[o] = red_a[0];
        partials[o + 1u] = red_b[0];
    }
}
