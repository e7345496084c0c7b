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
//! format. [`read_vti`] reads either back (only what these writers produce:
//! one piece, uncompressed cell-data arrays).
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

/// A `.vti` file read back by [`read_vti`].
#[derive(Clone, Debug, PartialEq)]
pub struct VtiImage {
    /// `Origin`, m.
    pub origin: [f64; 3],
    /// `Spacing`, m.
    pub spacing: [f64; 3],
    /// Cell counts `(nx, ny, nz)` from `WholeExtent`.
    pub cells: [usize; 3],
    /// The cell array's `Name`.
    pub name: String,
    /// Cell values, x fastest.
    pub values: Vec<f32>,
    /// The `UInt8` cell arrays after it (`solid`, `region`), by name, x fastest.
    pub masks: Vec<(String, Vec<u8>)>,
}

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

fn attr<'a>(path: &Path, tag: &'a str, name: &str) -> Result<&'a str, Error> {
    let pat = format!(" {name}=\"");
    let start = tag
        .find(&pat)
        .ok_or_else(|| Error::input(path, name, "attribute missing"))?
        + pat.len();
    let len = tag[start..]
        .find('"')
        .ok_or_else(|| Error::input(path, name, "unterminated attribute"))?;
    Ok(&tag[start..start + len])
}

fn tag<'a>(path: &Path, text: &'a str, name: &str) -> Result<(&'a str, usize), Error> {
    let open = format!("<{name}");
    let start = text
        .find(&open)
        .ok_or_else(|| Error::input(path, name, "element missing"))?;
    let end = text[start..]
        .find('>')
        .ok_or_else(|| Error::input(path, name, "unterminated element"))?
        + start;
    Ok((&text[start..end], end + 1))
}

fn floats3(path: &Path, s: &str, key: &str) -> Result<[f64; 3], Error> {
    let v: Vec<f64> = s
        .split_whitespace()
        .map(|x| x.parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| Error::input(path, key, format!("expected 3 numbers, found {s:?}")))?;
    v.try_into()
        .map_err(|_| Error::input(path, key, format!("expected 3 numbers, found {s:?}")))
}

/// Read a `.vti` written by [`write_vti`] or [`write_vti_ascii`].
pub fn read_vti(path: &Path) -> Result<VtiImage, Error> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let (vtk, _) = tag(path, &text, "VTKFile")?;
    if attr(path, vtk, "type")? != "ImageData" {
        return Err(Error::input(path, "type", "not ImageData"));
    }
    let header_u64 = attr(path, vtk, "header_type")
        .map(|h| h == "UInt64")
        .unwrap_or(false);
    if attr(path, vtk, "byte_order").unwrap_or("LittleEndian") != "LittleEndian" {
        return Err(Error::input(
            path,
            "byte_order",
            "only LittleEndian is read",
        ));
    }
    let (img, _) = tag(path, &text, "ImageData")?;
    let ext: Vec<i64> = attr(path, img, "WholeExtent")?
        .split_whitespace()
        .map(|x| x.parse::<i64>())
        .collect::<Result<_, _>>()
        .map_err(|_| Error::input(path, "WholeExtent", "expected 6 integers"))?;
    if ext.len() != 6 || ext[1] < ext[0] || ext[3] < ext[2] || ext[5] < ext[4] {
        return Err(Error::input(
            path,
            "WholeExtent",
            "expected 6 integers lo hi lo hi lo hi",
        ));
    }
    let cells = [
        (ext[1] - ext[0]) as usize,
        (ext[3] - ext[2]) as usize,
        (ext[5] - ext[4]) as usize,
    ];
    let origin = floats3(path, attr(path, img, "Origin")?, "Origin")?;
    let spacing = floats3(path, attr(path, img, "Spacing")?, "Spacing")?;
    let cd_start = text
        .find("<CellData")
        .ok_or_else(|| Error::input(path, "CellData", "element missing"))?;
    let cd_end = text[cd_start..]
        .find("</CellData>")
        .ok_or_else(|| Error::input(path, "CellData", "unterminated"))?
        + cd_start;
    let n = cells[0] * cells[1] * cells[2];
    let mut name = String::new();
    let mut values = Vec::new();
    let mut masks = Vec::new();
    let mut have_first = false;
    let mut at = cd_start;
    while let Some(off) = text[at..cd_end].find("<DataArray") {
        let (da, body_start) = tag(path, &text[at + off..], "DataArray")?;
        let body_start = body_start + at + off;
        let body_end = text[body_start..]
            .find("</DataArray>")
            .ok_or_else(|| Error::input(path, "DataArray", "unterminated"))?
            + body_start;
        let body = text[body_start..body_end].trim();
        at = body_end;
        let arr = attr(path, da, "Name")?.to_string();
        let first = !have_first;
        let (ty, size) = match attr(path, da, "type")? {
            "Float32" if first => ("Float32", 4),
            "UInt8" if !first => ("UInt8", 1),
            _ if first => return Err(Error::input(path, "DataArray.type", "only Float32 is read")),
            _ => {
                return Err(Error::input(
                    path,
                    "DataArray.type",
                    "only UInt8 is read after the first array",
                ))
            }
        };
        let raw: Vec<u8> = match attr(path, da, "format")? {
            "ascii" if ty == "Float32" => body
                .split_whitespace()
                .map(|x| x.parse::<f32>().map(f32::to_le_bytes))
                .collect::<Result<Vec<_>, _>>()
                .map_err(|_| Error::input(path, "DataArray", "bad ascii number"))?
                .concat(),
            "ascii" => body
                .split_whitespace()
                .map(|x| x.parse::<u8>())
                .collect::<Result<_, _>>()
                .map_err(|_| Error::input(path, "DataArray", "bad ascii number"))?,
            "binary" => {
                let raw = base64_decode(body)
                    .ok_or_else(|| Error::input(path, "DataArray", "bad base64"))?;
                let hl = if header_u64 { 8 } else { 4 };
                if raw.len() < hl {
                    return Err(Error::input(path, "DataArray", "binary block too short"));
                }
                let nbytes = if header_u64 {
                    u64::from_le_bytes(raw[..8].try_into().expect("8 bytes")) as usize
                } else {
                    u32::from_le_bytes(raw[..4].try_into().expect("4 bytes")) as usize
                };
                if raw.len() != hl + nbytes || nbytes % size != 0 {
                    return Err(Error::input(
                        path,
                        "DataArray",
                        "binary block length does not match its header",
                    ));
                }
                raw[hl..].to_vec()
            }
            other => {
                return Err(Error::input(
                    path,
                    "DataArray.format",
                    format!("{other} is not read (ascii or binary)"),
                ))
            }
        };
        if raw.len() != n * size {
            return Err(Error::input(
                path,
                "DataArray",
                format!("{arr}: {} values for {n} cells", raw.len() / size),
            ));
        }
        if first {
            values = raw
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            name = arr;
            have_first = true;
        } else {
            masks.push((arr, raw));
        }
    }
    if !have_first {
        return Err(Error::input(path, "DataArray", "element missing"));
    }
    Ok(VtiImage {
        origin,
        spacing,
        cells,
        name,
        values,
        masks,
    })
}

const B64: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

/// Standard base64 with `=` padding.
pub fn base64_encode(data: &[u8]) -> String {
    let mut out = String::with_capacity(data.len().div_ceil(3) * 4);
    for chunk in data.chunks(3) {
        let b = [
            chunk[0],
            chunk.get(1).copied().unwrap_or(0),
            chunk.get(2).copied().unwrap_or(0),
        ];
        let n = (b[0] as u32) << 16 | (b[1] as u32) << 8 | b[2] as u32;
        out.push(B64[(n >> 18) as usize & 63] as char);
        out.push(B64[(n >> 12) as usize & 63] as char);
        out.push(if chunk.len() > 1 {
            B64[(n >> 6) as usize & 63] as char
        } else {
            '='
        });
        out.push(if chunk.len() > 2 {
            B64[n as usize & 63] as char
        } else {
            '='
        });
    }
    out
}

/// Decode standard base64 (whitespace ignored); `None` if malformed.
pub fn base64_decode(text: &str) -> Option<Vec<u8>> {
    let mut out = Vec::with_capacity(text.len() / 4 * 3);
    let mut acc = 0u32;
    let mut bits = 0;
    let mut pad = 0;
    for c in text.bytes() {
        let v = match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            b'=' => {
                pad += 1;
                continue;
            }
            b' ' | b'\n' | b'\r' | b'\t' => continue,
            _ => return None,
        };
        if pad > 0 {
            return None;
        }
        acc = acc << 6 | v as u32;
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    if pad > 2 {
        return None;
    }
    Some(out)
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
            assert_eq!(base64_decode(enc).unwrap(), raw.as_bytes());
        }
        assert!(base64_decode("Zm9v!").is_none());
    }
}
