//! Reading mesh files of `[[obstacles]] mesh`: Wavefront `.obj` (through
//! `tobj`, faces triangulated, materials ignored) and `.stl`, binary or
//! ASCII (through `stl_io`).
//!
//! A mesh too large to voxelize in reasonable time is refused before it is
//! loaded: a binary STL by the triangle count of its header, any other file
//! by an estimate from its size (a triangle takes at least
//! [`OBJ_BYTES_PER_TRIANGLE`] bytes of OBJ text and
//! [`ASCII_STL_BYTES_PER_TRIANGLE`] of ASCII STL, as the shortest real
//! files write them), and after loading by the actual count.

use std::io::Read;
use std::path::Path;

use crate::model::mesh::TriMesh;

/// The most triangles a mesh may have.
pub const MAX_MESH_TRIANGLES: u64 = 4_000_000;
/// Bytes an OBJ file spends per triangle, at the least, for the estimate
/// (`f 1 2 3` and half a vertex line).
pub const OBJ_BYTES_PER_TRIANGLE: u64 = 20;
/// Bytes an ASCII STL file spends per triangle, at the least, for the estimate.
pub const ASCII_STL_BYTES_PER_TRIANGLE: u64 = 100;

/// Read the mesh at `path` (`.obj` or `.stl` by its extension). The message
/// says what is wrong otherwise: missing, empty, too large, unparsable, or
/// without triangles.
pub fn read_mesh(path: &Path) -> Result<TriMesh, String> {
    let meta = std::fs::metadata(path).map_err(|e| e.to_string())?;
    if !meta.is_file() {
        return Err("not a regular file".into());
    }
    let size = meta.len();
    if size == 0 {
        return Err("the file is empty".into());
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    let mesh = match ext.as_str() {
        "obj" => {
            refuse_estimate(size, OBJ_BYTES_PER_TRIANGLE, "OBJ")?;
            read_obj(path)?
        }
        "stl" => read_stl(path, size)?,
        _ => return Err("a mesh file ends in .obj or .stl".into()),
    };
    if mesh.triangles.is_empty() {
        return Err("the mesh holds no triangles".into());
    }
    if mesh.triangles.len() as u64 > MAX_MESH_TRIANGLES {
        return Err(format!(
            "{} triangles, more than the {MAX_MESH_TRIANGLES} a mesh may have",
            mesh.triangles.len()
        ));
    }
    if let Some(v) = mesh
        .vertices
        .iter()
        .find(|v| v.iter().any(|x| !x.is_finite()))
    {
        return Err(format!("a vertex is not finite ({v:?})"));
    }
    Ok(mesh)
}

fn refuse_estimate(size: u64, per: u64, kind: &str) -> Result<(), String> {
    let est = size / per;
    if est > MAX_MESH_TRIANGLES {
        return Err(format!(
            "{size} bytes of {kind}: about {est} triangles or more ({per} bytes each at the least), more than the {MAX_MESH_TRIANGLES} a mesh may have"
        ));
    }
    Ok(())
}

fn read_obj(path: &Path) -> Result<TriMesh, String> {
    let f = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let mut r = std::io::BufReader::new(f);
    let opts = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
    };
    let (models, _) = tobj::load_obj_buf(&mut r, &opts, |_| Err(tobj::LoadError::OpenFileFailed))
        .map_err(|e| format!("not a readable OBJ file ({e})"))?;
    let mut mesh = TriMesh::default();
    for m in &models {
        let base = mesh.vertices.len() as u64;
        let pos = &m.mesh.positions;
        let n = pos.len() / 3;
        for v in pos.chunks_exact(3) {
            mesh.vertices.push([v[0] as f64, v[1] as f64, v[2] as f64]);
        }
        for t in m.mesh.indices.chunks_exact(3) {
            if t.iter().any(|&i| i as usize >= n) {
                return Err(format!(
                    "a face names vertex {} of {n}",
                    t.iter().max().unwrap_or(&0) + 1
                ));
            }
            let idx = |i: u32| (base + i as u64) as u32;
            mesh.triangles.push([idx(t[0]), idx(t[1]), idx(t[2])]);
        }
    }
    Ok(mesh)
}

fn read_stl(path: &Path, size: u64) -> Result<TriMesh, String> {
    let mut f = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let mut head = [0u8; 84];
    let got = read_up_to(&mut f, &mut head)?;
    let ascii = head[..got].starts_with(b"solid");
    let binary_count =
        (got == 84).then(|| u32::from_le_bytes([head[80], head[81], head[82], head[83]]) as u64);
    // An ASCII file starts with "solid"; some binary files do too, and are
    // told apart by their size matching their header's count.
    let binary = match binary_count {
        Some(n) => !ascii || size == 84 + 50 * n,
        None => false,
    };
    if binary {
        let n = binary_count.unwrap_or(0);
        if n > MAX_MESH_TRIANGLES {
            return Err(format!(
                "binary STL whose header announces {n} triangles, more than the {MAX_MESH_TRIANGLES} a mesh may have"
            ));
        }
        if size != 84 + 50 * n {
            return Err(format!(
                "binary STL of {size} bytes, its header announces {n} triangles ({} bytes)",
                84 + 50 * n
            ));
        }
    } else if ascii {
        refuse_estimate(size, ASCII_STL_BYTES_PER_TRIANGLE, "ASCII STL")?;
    } else {
        return Err(format!(
            "not an STL file ({size} bytes, no \"solid\" and too short for a binary header)"
        ));
    }
    let mut f = std::io::BufReader::new(std::fs::File::open(path).map_err(|e| e.to_string())?);
    let m = stl_io::read_stl(&mut f).map_err(|e| format!("not a readable STL file ({e})"))?;
    let n = m.vertices.len();
    let mut mesh = TriMesh {
        vertices: m
            .vertices
            .iter()
            .map(|v| [v.0[0] as f64, v.0[1] as f64, v.0[2] as f64])
            .collect(),
        triangles: Vec::with_capacity(m.faces.len()),
    };
    for t in &m.faces {
        if t.vertices.iter().any(|&i| i >= n) {
            return Err("a facet names a vertex that does not exist".into());
        }
        mesh.triangles.push(t.vertices.map(|i| i as u32));
    }
    Ok(mesh)
}

/// Fill as much of `buf` as the reader has; the count read.
fn read_up_to(r: &mut impl Read, buf: &mut [u8]) -> Result<usize, String> {
    let mut got = 0;
    while got < buf.len() {
        match r.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(k) => got += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e.to_string()),
        }
    }
    Ok(got)
}
