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
//
// Among obstacles (the occluded variant, docs/model.md 12; twin of
// local_terms_reference_in in src/field/reference.rs and of
// local_terms_one_occluded in src/field/cpu/occluded.rs): every voxel weighs
// with u = V A h'(w) (weight_seen: -1 where the voxel is not active or not
// seen from the apex), so that a0 and h1_s sum over what is seen and, by
// parts, g is the central difference of the product V A h' while every
// footprint voxel with S > 0 adds S g, seen or not (frozen visibility). V
// comes from the agent's table, filled just before by
// local_terms_visibility (one DDA per voxel the kernel may read, not seven);
// an agent whose reach the host found free and active (SIGHT_OPEN) runs the
// open box's lines.

// Quadrature::code() values (src/model/quadrature.rs).
const QUADRATURE_MIDPOINT: u32 = 0u;
const QUADRATURE_BY_PARTS: u32 = 1u;

@group(0) @binding(0) var<uniform> params: ItemParams;
@group(0) @binding(1) var<storage, read> agents: array<AgentRec>;
@group(0) @binding(2) var<storage, read> balls: array<BallRec>;
// Per workgroup: (grad_p.xyz, d_theta), (d_psi, a0, h1_s, 0).
@group(0) @binding(3) var<storage, read_write> partials: array<vec4<f32>>;
//#if occluded
// Per agent with a table (agents[a].vis_at < SIGHT_NO_TABLE): bit v of the
// words from agents[a].vis_at is V at box voxel v (box_coords order), where
// sight_fills holds; local_terms_visibility writes it, local_terms reads it.
@group(0) @binding(4) var<storage, read_write> vis: array<u32>;
//#endif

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

//#if occluded
// The shift from box voxels to grid voxels of this dispatch's records: by
// parts the box is the ghost box, box voxel v being grid voxel v - 1.
fn box_shift() -> vec3<i32> {
    if (params.quadrature == QUADRATURE_BY_PARTS) {
        return vec3<i32>(1);
    }
    return vec3<i32>(0);
}

// Whether local_terms_visibility fills V at the signed voxel u of agent ag's
// box: a voxel of the grid in the agent's sight region, active and under C*
// (the only voxels whose V local_terms reads: weight_seen asks for V last).
fn sight_fills(ag: AgentRec, base: u32, u: vec3<i32>) -> bool {
    if (!in_grid_i(u) || !in_sight_region(ag, u)) {
        return false;
    }
    let idx = voxel_index(vec3<u32>(u));
    return active_at(idx) && is_under(q_load(base + idx));
}

// V at the signed voxel u of the grid (active and under C*) for agent ag:
// from its table where local_terms_visibility filled it, else by the DDA.
fn seen(ag: AgentRec, u: vec3<i32>) -> bool {
    let at = u + box_shift() - vec3<i32>(ag.b0);
    if (all(at >= vec3<i32>(0)) && all(vec3<u32>(at) < ag.bn) && in_sight_region(ag, u)) {
        let i = (u32(at.z) * ag.bn.y + u32(at.y)) * ag.bn.x + u32(at.x);
        return ((vis[ag.vis_at + (i >> 5u)] >> (i & 31u)) & 1u) != 0u;
    }
    return visible_fixed(ag.apex, vec3<u32>(u));
}

// weight_at among obstacles: also -1 where voxel u is not active or not seen
// from the apex (u = V A h', weight_ext in src/field/reference.rs).
fn weight_seen(ag: AgentRec, base: u32, u: vec3<i32>) -> f32 {
    if (!in_grid_i(u) || !active_at(voxel_index(vec3<u32>(u)))) {
        return -1.0;
    }
    let w = weight_at(base, ag.ball_start, ag.ball_count, u);
    if (w < 0.0 || !seen(ag, u)) {
        return -1.0;
    }
    return w;
}

// grad_h_prime among obstacles: the central difference of V A h' (the
// frozen-visibility by-parts stencil, grad_weight in src/field/reference.rs).
fn grad_seen(ag: AgentRec, base: u32, u: vec3<i32>) -> vec3<f32> {
    let ex = vec3<i32>(1, 0, 0);
    let ey = vec3<i32>(0, 1, 0);
    let ez = vec3<i32>(0, 0, 1);
    let minus = vec3<f32>(
        penalty_prime(weight_seen(ag, base, u - ex)),
        penalty_prime(weight_seen(ag, base, u - ey)),
        penalty_prime(weight_seen(ag, base, u - ez)),
    );
    let plus = vec3<f32>(
        penalty_prime(weight_seen(ag, base, u + ex)),
        penalty_prime(weight_seen(ag, base, u + ey)),
        penalty_prime(weight_seen(ag, base, u + ez)),
    );
    return central_gradient(minus, plus, grid.h);
}

// Each agent's table of V (VisTable::fill_line in src/field/occlusion.rs):
// invocation t of the agent's params.vis_wg workgroups writes word t, the
// 32 box voxels from 32 t, one DDA (visible_fixed) per voxel sight_fills
// names. Dispatch (vis_wg, n_agents, 1), before local_terms over the same
// records and field.
@compute @workgroup_size(256)
fn local_terms_visibility(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let ag = agents[wid.y];
    if (ag.vis_at >= SIGHT_NO_TABLE) {
        return;
    }
    let base = member_base(ag.member);
    let nb = ag.bn.x * ag.bn.y * ag.bn.z;
    let words = (nb + 31u) / 32u;
    let shift = box_shift();
    for (var t = wid.x * WG + lid; t < words; t += params.vis_wg * WG) {
        var walk = box_walk(ag.bn, 32u * t, 1u);
        let n = min(32u, nb - 32u * t);
        var bits = 0u;
        for (var k = 0u; k < n; k++) {
            let u = vec3<i32>(ag.b0 + walk.at) - shift;
            box_walk_next(&walk);
            if (sight_fills(ag, base, u) && visible_fixed(ag.apex, vec3<u32>(u))) {
                bits |= 1u << k;
            }
        }
        vis[ag.vis_at + t] = bits;
    }
}
//#endif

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
//#if occluded
            var w: f32;
            var g: vec3<f32>;
            if (ag.vis_at == SIGHT_OPEN) {
                w = weight_at(base, ag.ball_start, ag.ball_count, u);
                g = grad_h_prime(base, ag.ball_start, ag.ball_count, u);
            } else {
                w = weight_seen(ag, base, u);
                g = grad_seen(ag, base, u);
            }
//#else
            let w = weight_at(base, ag.ball_start, ag.ball_count, u);
            let g = grad_h_prime(base, ag.ball_start, ag.ball_count, u);
//#endif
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
//#if occluded
            if (ag.vis_at != SIGHT_OPEN
                && !(active_at(voxel_index(g)) && seen(ag, vec3<i32>(g)))) {
                continue;
            }
//#endif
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
