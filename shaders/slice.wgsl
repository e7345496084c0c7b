// The field area of a 2-D slice (src/viz/gpu_slice.rs), the GPU twin of step
// 1 of render_slice (src/viz/slice.rs): each plot pixel shows the voxel under
// its centre (column and row indices from the host, the CPU's own
// voxel_of_pixel), coloured viridis(Q / vmax) by matplotlib's table rule
// (entry floor(256 t), clamped; src/viz/colormap.rs), from the CPU's table.

// Keep in sync with SliceParams in src/viz/gpu_slice.rs.
struct SliceParams {
    pw: u32,
    ph: u32,
    nu: u32,
    vmax: f32,
}

@group(0) @binding(0) var<uniform> params: SliceParams;
@group(0) @binding(1) var<storage, read> values: array<f32>;
@group(0) @binding(2) var<storage, read> cols: array<u32>;
@group(0) @binding(3) var<storage, read> rows: array<u32>;
@group(0) @binding(4) var<storage, read> lut: array<u32>;
@group(0) @binding(5) var<storage, read_write> out_px: array<u32>;

// The table entry of t (colormap::viridis_index): 0 for t <= 0 or NaN.
fn viridis_index(t: f32) -> u32 {
    if !(t > 0.0) {
        return 0u;
    }
    return min(u32(min(t, 1.0) * 256.0), 255u);
}

@compute @workgroup_size(8, 8, 1)
fn slice(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= params.pw || gid.y >= params.ph {
        return;
    }
    let q = values[rows[gid.y] * params.nu + cols[gid.x]];
    out_px[gid.y * params.pw + gid.x] = lut[viridis_index(q / params.vmax)];
}
