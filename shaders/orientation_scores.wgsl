// orientation_scores.wgsl: twin of `orientation_scores` in src/field/cpu.rs:
// eq. 32's objective  sum h'(C* - Q'_i) S((p, Omega_c), p~)  (times h^3 on the
// host) for a whole batch of candidate orientations in one dispatch.
// Dispatch (wg_per_cand, y_groups, z): candidate c = z * y_groups + y; each
// workgroup sums a share of the sensing-ball box of the sensor at p.

// Keep in sync with OrientParams in src/field/gpu/layout.rs.
struct OrientParams {
    // The sensor at p (its axes are replaced by each candidate's) and the
    // member whose field it sees.
    agent: AgentRec,
    n_cand: u32,
    wg_per_cand: u32,
    y_groups: u32,
    n_balls: u32,
}

// Keep in sync with CandRec in src/field/gpu/layout.rs.
struct CandRec {
    // Camera axis of the candidate (host-computed in f64).
    axis: vec3<f32>,
    _pad0: f32,
}

@group(0) @binding(0) var<uniform> params: OrientParams;
@group(0) @binding(1) var<storage, read> cands: array<CandRec>;
@group(0) @binding(2) var<storage, read> balls: array<BallRec>;
@group(0) @binding(3) var<storage, read_write> partials: array<f32>;

var<workgroup> red: array<f32, WG>;

@compute @workgroup_size(256)
fn orientation_scores(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let c = wid.z * params.y_groups + wid.y;
    let live = c < params.n_cand;
    var acc = 0.0;
    if (live) {
        let ag = params.agent;
        var sensor = ag.sensor;
        sensor.axis = cands[c].axis;
        let base = member_base(ag.member);
        let nb = ag.bn.x * ag.bn.y * ag.bn.z;
        let stride = params.wg_per_cand * WG;
        var walk = box_walk(ag.bn, wid.x * WG + lid, stride);
        for (var v = wid.x * WG + lid; v < nb; v += stride) {
            let g = ag.b0 + walk.at;
            box_walk_next(&walk);
            let s = sensing(sensor, offset_to(ag.anchor, ag.frac, g));
            if (s <= 0.0) {
                continue;
            }
            var covered = false;
            for (var b = 0u; b < params.n_balls; b++) {
                if (in_ball(balls[b], g)) {
                    covered = true;
                    break;
                }
            }
            if (covered) {
                continue;
            }
            let q = q_load(base + voxel_index(g));
            if (is_under(q)) {
                acc += penalty_prime(deficit(q)) * s;
            }
        }
    }
    red[lid] = acc;
    workgroupBarrier();
    for (var s = WG / 2u; s > 0u; s = s >> 1u) {
        if (lid < s) {
            red[lid] += red[lid + s];
        }
        workgroupBarrier();
    }
    if (lid == 0u && live) {
        partials[c * params.wg_per_cand + wid.x] = red[0];
    }
}
