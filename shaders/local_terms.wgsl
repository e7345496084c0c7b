// local_terms.wgsl: twin of `local_terms_one` in src/field/cpu.rs.
//
// Per agent, over the voxels of its sensing ball (the box of side 2R/h + 1
// around the apex), with w = C* - Q'_i (map augmentation, eq. 24-26: inside a
// neighbour ball w <= 0, so h' = h'' = 0 and the voxel adds nothing):
//   grad_p = sum h'(w) dS/dp,  d_theta = sum h'(w) dS/dTheta,  d_psi = sum h'(w) dS/dPsi,
//   a0 = sum h''(w) S^2,       h1_s = sum h'(w) S              (eq. 12, 15-21; times h^3 on the host)
// Dispatch (wg_per_agent, n_agents, 1). Each workgroup reduces its share to one
// partial (two vec4) in f32; the host sums the partials of an agent in f64.

// Keep in sync with ItemParams in src/field/gpu/layout.rs.
struct ItemParams {
    n_items: u32,
    wg_per_item: u32,
    dt: f32,
    _pad0: u32,
}

@group(0) @binding(0) var<uniform> params: ItemParams;
@group(0) @binding(1) var<storage, read> agents: array<AgentRec>;
@group(0) @binding(2) var<storage, read> balls: array<BallRec>;
// Per workgroup: (grad_p.xyz, d_theta), (d_psi, a0, h1_s, 0).
@group(0) @binding(3) var<storage, read_write> partials: array<vec4<f32>>;

var<workgroup> red_a: array<vec4<f32>, WG>;
var<workgroup> red_b: array<vec4<f32>, WG>;

@compute @workgroup_size(256)
fn local_terms(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let a = wid.y;
    let ag = agents[a];
    let sensor = ag.sensor;
    let nb = ag.bn.x * ag.bn.y * ag.bn.z;
    let stride = params.wg_per_item * WG;
    var acc_a = vec4<f32>(0.0);
    var acc_b = vec4<f32>(0.0);
    for (var v = wid.x * WG + lid; v < nb; v += stride) {
        let g = box_voxel(ag.b0, ag.bn, v);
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
        let q = q_load(voxel_index(g));
        if (!is_under(q)) {
            continue;
        }
        let w = deficit(q);
        let sg = sensing_grad(sensor, o);
        if (sg.s > 0.0) {
            let h1 = h_prime(w);
            acc_a += vec4<f32>(h1 * sg.dp, h1 * sg.dtheta);
            acc_b += vec4<f32>(h1 * sg.dpsi, h_second(w) * sg.s * sg.s, h1 * sg.s, 0.0);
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
