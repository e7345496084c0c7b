// deposit.wgsl: twin of `deposit` in src/field/cpu.rs: Q <- Q + dt sum_i S(q_i, .)
// (eq. 6, explicit Euler), over the agents' footprint boxes (footprint_box in
// src/field/gpu/layout.rs: every voxel an agent's S reaches).
//
// Race-free without atomics: a voxel is written only by the invocation of the
// lowest-numbered agent whose box contains it (its owner), which adds the
// contributions of every agent covering it in agent order, as the CPU does.
// The agents of one member (its field: member_base) are consecutive, and only
// they meet in a voxel. Dispatch (wg_per_item, n_agents, 1): agent a takes its
// first agents[a].wg workgroups.
//
// Among obstacles (the occluded variant, docs/model.md 12; twin of
// deposit_reference in src/field/reference.rs): Q <- Q + dt sum_i S_i V_i, V
// by the DDA (visible_fixed) at each voxel an agent's S reaches, unless the
// host found the agent's reach free (SIGHT_OPEN). A solid voxel is never
// seen, so it keeps its 0.

@group(0) @binding(0) var<uniform> params: ItemParams;
@group(0) @binding(1) var<storage, read> agents: array<AgentRec>;

@compute @workgroup_size(256)
fn deposit(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let a = wid.y;
    let me = agents[a];
    if (wid.x >= me.wg) {
        return;
    }
    let b0 = me.b0;
    let bn = me.bn;
    let nb = bn.x * bn.y * bn.z;
    let stride = me.wg * WG;
    let base = member_base(me.member);
    var walk = box_walk(bn, wid.x * WG + lid, stride);
    for (var v = wid.x * WG + lid; v < nb; v += stride) {
        let g = b0 + walk.at;
        box_walk_next(&walk);
        // Owner: no earlier agent of the member has g in its box.
        var owner = true;
        var b = a;
        while (b > 0u) {
            b -= 1u;
            if (agents[b].member != me.member) {
                break;
            }
            if (in_box(agents[b].b0, agents[b].bn, g)) {
                owner = false;
                break;
            }
        }
        if (!owner) {
            continue;
        }
        let idx = base + voxel_index(g);
        var q = q_load(idx);
        var changed = false;
        for (var b = a; b < params.n_items; b++) {
            let o = agents[b];
            if (o.member != me.member) {
                break;
            }
            if (!in_box(o.b0, o.bn, g)) {
                continue;
            }
            let s = sensing(o.sensor, offset_to(o.anchor, o.frac, g));
//#if occluded
            if (s > 0.0 && (o.vis_at == SIGHT_OPEN || visible_fixed(o.apex, g))) {
//#else
            if (s > 0.0) {
//#endif
                q = q + params.dt * s;
                changed = true;
            }
        }
        if (changed) {
            q_store(idx, q);
        }
    }
}
