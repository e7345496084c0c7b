// orientation_scores.wgsl: twin of `orientation_scores` in src/field/cpu.rs:
// eq. 32's objective  sum h'(C* - Q'_i) S((p, Omega_c), p~)  (times h^3 on the
// host) for a whole batch of candidate orientations in one dispatch.
// Dispatch (wg_per_cand, y_groups, z): candidate c = z * y_groups + y; each
// workgroup sums a share of the sensing-ball box of the sensor at p.
//
// Among obstacles (the occluded variant, docs/model.md 12; twin of
// orientation_scores_reference in src/field/reference.rs and of
// orientation_scores_occluded in src/field/cpu/occluded.rs):
// sum V(p, .) A h'(w) S over the voxels seen from p and active. V depends on
// the position only, so orientation_scores_visibility fills one table of it
// over the ball's box for every candidate.

// Keep in sync with OrientParams in src/field/gpu/layout.rs.
struct OrientParams {
    // The sensor at p (its axes are replaced by each candidate's) and the
    // member whose field it sees.
    agent: AgentRec,
    n_cand: u32,
    wg_per_cand: u32,
    y_groups: u32,
    n_balls: u32,
    // Workgroups of orientation_scores_visibility (among obstacles).
    vis_wg: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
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
//#if occluded
// Bit v of the words from params.agent.vis_at is V at voxel v of the ball's
// box, where sight_fills holds.
@group(0) @binding(4) var<storage, read_write> vis: array<u32>;
//#endif

var<workgroup> red: array<f32, WG>;

//#if occluded
// Whether orientation_scores_visibility fills V at voxel g of the box: in
// the sight region, active and under C* (where the scores read V).
fn sight_fills(ag: AgentRec, base: u32, g: vec3<u32>) -> bool {
    if (!in_sight_region(ag, vec3<i32>(g))) {
        return false;
    }
    let idx = voxel_index(g);
    return active_at(idx) && is_under(q_load(base + idx));
}

// V at voxel g (active and under C*) from the table, else by the DDA.
fn seen(ag: AgentRec, g: vec3<u32>) -> bool {
    if (in_box(ag.b0, ag.bn, g) && in_sight_region(ag, vec3<i32>(g))) {
        let at = g - ag.b0;
        let i = (at.z * ag.bn.y + at.y) * ag.bn.x + at.x;
        return ((vis[ag.vis_at + (i >> 5u)] >> (i & 31u)) & 1u) != 0u;
    }
    return visible_fixed(ag.apex, g);
}

// The table of V from p over the ball's box (as local_terms_visibility):
// invocation t of params.vis_wg workgroups writes word t. Dispatch
// (vis_wg, 1, 1), before orientation_scores.
@compute @workgroup_size(256)
fn orientation_scores_visibility(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let ag = params.agent;
    if (ag.vis_at >= SIGHT_NO_TABLE) {
        return;
    }
    let base = member_base(ag.member);
    let nb = ag.bn.x * ag.bn.y * ag.bn.z;
    let words = (nb + 31u) / 32u;
    for (var t = wid.x * WG + lid; t < words; t += params.vis_wg * WG) {
        var walk = box_walk(ag.bn, 32u * t, 1u);
        let n = min(32u, nb - 32u * t);
        var bits = 0u;
        for (var k = 0u; k < n; k++) {
            let g = ag.b0 + walk.at;
            box_walk_next(&walk);
            if (sight_fills(ag, base, g) && visible_fixed(ag.apex, g)) {
                bits |= 1u << k;
            }
        }
        vis[ag.vis_at + t] = bits;
    }
}
//#endif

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
//#if occluded
            if (is_under(q)
                && (ag.vis_at == SIGHT_OPEN || (active_at(voxel_index(g)) && seen(ag, g)))) {
//#else
            if (is_under(q)) {
//#endif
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
