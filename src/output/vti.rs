//! VTK ImageData XML (`.vti`) export of the coverage field, for ParaView.
//!
//! The field is written as **cell data** named `coverage` on an image of
//! `nx × ny × nz` cells: `WholeExtent="0 nx 0 ny 0 nz"` (point extents),
//! `Origin` = the domain's lower corner, `Spacing` = the voxel edge. VTK orders
//! cells with x fastest, then y, then z: exactly the C order of the
//! `(nz, ny, nx)` array, so the values are written as they are.
//!
//! [`write_vti`] writes the inline `binary` format (base64 of a `UInt64` byte
//! count followed by little-endian `Float32`s, `header_type="UInt64"`); the
//! values round-trip bit for bit. [`write_vti_ascii`] writes the `ascii`
//! format. The library never reads them back: ParaView and the `vtk` Python
//! package do, and the tests' own reader (`tests/vti_reader`, on `quick-xml`
//! and `base64`) checks what is written.
//!
//! Among obstacles (docs/model.md §11) [`write_vti_with`] adds `UInt8` cell
//! arrays after `coverage`: a run writes `solid` (1 where the voxel is
//! solid) and `region` (1 where it lies in the region of interest), from
//! the same classes as `voxels.npy` (`output::voxels`). A scene with
//! neither obstacles nor a region writes `coverage` alone, byte for byte as
//! before.

use crate::error::Error;
use std::io::Write;
use std::path::Path;

/// A `UInt8` cell array written after `coverage`: its name and one byte per cell.
pub type CellMask<'a> = (&'a str, &'a [u8]);

fn check_shape(path: &Path, field: &[f32], shape_zyx: [usize; 3], voxel: f64) -> Result<(), Error> {
    let n = shape_zyx[0] * shape_zyx[1] * shape_zyx[2];
    if n != field.len() || n == 0 {
        return Err(Error::Other(format!(
            "{}: field has {} values, shape {:?} needs {}",
            path.display(),
            field.len(),
            shape_zyx,
            n
        )));
    }
    if !(voxel > 0.0 && voxel.is_finite()) {
        return Err(Error::Other(format!(
            "{}: voxel edge must be positive, got {voxel}",
            path.display()
        )));
    }
    Ok(())
}

fn header(grid_min: [f64; 3], voxel: f64, shape_zyx: [usize; 3], format: &str) -> String {
    let [nz, ny, nx] = shape_zyx;
    let mut s = String::new();
    s.push_str("<?xml version=\"1.0\"?>\n");
    s.push_str(
        "<VTKFile type=\"ImageData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n",
    );
    s.push_str(&format!(
        "  <ImageData WholeExtent=\"0 {nx} 0 {ny} 0 {nz}\" Origin=\"{:?} {:?} {:?}\" Spacing=\"{voxel:?} {voxel:?} {voxel:?}\">\n",
        grid_min[0], grid_min[1], grid_min[2]
    ));
    s.push_str(&format!("    <Piece Extent=\"0 {nx} 0 {ny} 0 {nz}\">\n"));
    s.push_str("      <PointData>\n      </PointData>\n");
    s.push_str("      <CellData Scalars=\"coverage\">\n");
    s.push_str(&array_open("Float32", "coverage", format));
    s
}

fn array_open(ty: &str, name: &str, format: &str) -> String {
    format!(
        "        <DataArray type=\"{ty}\" Name=\"{name}\" NumberOfComponents=\"1\" format=\"{format}\">\n"
    )
}

/// Between two arrays: the end of one, the start of the next.
fn array_between(ty: &str, name: &str) -> String {
    format!(
        "\n        </DataArray>\n{}          ",
        array_open(ty, name, "binary")
    )
}

const FOOTER: &str =
    "\n        </DataArray>\n      </CellData>\n    </Piece>\n  </ImageData>\n</VTKFile>\n";

fn write_all(path: &Path, parts: &[&[u8]]) -> Result<(), Error> {
    let file = std::fs::File::create(path).map_err(|e| Error::io(path, e))?;
    let mut w = std::io::BufWriter::new(file);
    for p in parts {
        w.write_all(p).map_err(|e| Error::io(path, e))?;
    }
    w.flush().map_err(|e| Error::io(path, e))
}

/// Write `field` (`(nz, ny, nx)`, C order) as VTK ImageData with cell data
/// `coverage`, inline base64 binary. `grid_min` is the domain's lower corner
/// and `voxel` the edge `h`.
pub fn write_vti(
    path: &Path,
    field: &[f32],
    grid_min: [f64; 3],
    voxel: f64,
    shape_zyx: [usize; 3],
) -> Result<(), Error> {
    write_vti_with(path, field, grid_min, voxel, shape_zyx, &[])
}

/// [`write_vti`] with `UInt8` cell arrays after `coverage` (`solid`,
/// `region`), each one byte per cell in the field's order.
pub fn write_vti_with(
    path: &Path,
    field: &[f32],
    grid_min: [f64; 3],
    voxel: f64,
    shape_zyx: [usize; 3],
    masks: &[CellMask],
) -> Result<(), Error> {
    check_shape(path, field, shape_zyx, voxel)?;
    if let Some((name, m)) = masks.iter().find(|(_, m)| m.len() != field.len()) {
        return Err(Error::Other(format!(
            "{}: cell array {name} has {} values, the field {}",
            path.display(),
            m.len(),
            field.len()
        )));
    }
    let mut raw = Vec::with_capacity(8 + 4 * field.len());
    raw.extend_from_slice(&((4 * field.len()) as u64).to_le_bytes());
    for v in field {
        raw.extend_from_slice(&v.to_le_bytes());
    }
    let head = header(grid_min, voxel, shape_zyx, "binary");
    let mut parts = vec![
        head.into_bytes(),
        b"          ".to_vec(),
        base64_encode(&raw).into_bytes(),
    ];
    drop(raw);
    for (name, m) in masks {
        parts.push(array_between("UInt8", name).into_bytes());
        let mut raw = Vec::with_capacity(8 + m.len());
        raw.extend_from_slice(&(m.len() as u64).to_le_bytes());
        raw.extend_from_slice(m);
        parts.push(base64_encode(&raw).into_bytes());
    }
    parts.push(FOOTER.as_bytes().to_vec());
    let refs: Vec<&[u8]> = parts.iter().map(|p| &p[..]).collect();
    write_all(path, &refs)
}

/// Like [`write_vti`] but in the `ascii` format (larger; readable by eye).
pub fn write_vti_ascii(
    path: &Path,
    field: &[f32],
    grid_min: [f64; 3],
    voxel: f64,
    shape_zyx: [usize; 3],
) -> Result<(), Error> {
    check_shape(path, field, shape_zyx, voxel)?;
    let head = header(grid_min, voxel, shape_zyx, "ascii");
    let mut body = String::with_capacity(field.len() * 8);
    let nx = shape_zyx[2];
    for (i, v) in field.iter().enumerate() {
        if i % nx == 0 {
            body.push_str(if i == 0 { "          " } else { "\n          " });
        } else {
            body.push(' ');
        }
        // `{:?}` of an f32 is its shortest round-trip decimal form.
        body.push_str(&format!("{v:?}"));
    }
    write_all(path, &[head.as_bytes(), body.as_bytes(), FOOTER.as_bytes()])
}

/// Standard base64 with `=` padding (the `base64` crate), as VTK's inline
/// `binary` format wants.
fn base64_encode(data: &[u8]) -> String {
    use base64::Engine;
    base64::engine::general_purpose::STANDARD.encode(data)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_known_vectors() {
        for (raw, enc) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64_encode(raw.as_bytes()), enc);
        }
    }
}
