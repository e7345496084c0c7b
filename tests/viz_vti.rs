//! `field.vti`: VTK ImageData that ParaView opens; values round-trip exactly.

use crate::vti_reader;

use base64::Engine;
use covsim::viz::vti::{write_vti, write_vti_ascii};
use vti_reader::read_vti;

/// A field whose value encodes its (i, j, k): any transposition shows.
fn field(shape: [usize; 3]) -> Vec<f32> {
    let [nz, ny, nx] = shape;
    let mut f = Vec::with_capacity(nx * ny * nz);
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                f.push(i as f32 + 100.0 * j as f32 + 10_000.0 * k as f32 + 0.125);
            }
        }
    }
    // Awkward values too.
    f[1] = 1.0e-40; // subnormal
    f[2] = -0.0;
    f[3] = f32::MAX;
    f[4] = 0.1;
    f[5] = std::f32::consts::PI;
    f
}

#[test]
fn binary_round_trip_is_exact() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("field.vti");
    let shape = [3, 4, 7]; // nz, ny, nx
    let f = field(shape);
    write_vti(&path, &f, [-10.0, 2.5, 0.0], 0.5, shape).unwrap();
    let img = read_vti(&path).unwrap();
    assert_eq!(img.cells, [7, 4, 3]);
    assert_eq!(img.origin, [-10.0, 2.5, 0.0]);
    assert_eq!(img.spacing, [0.5, 0.5, 0.5]);
    assert_eq!(img.name, "coverage");
    assert_eq!(img.values.len(), f.len());
    for (a, b) in img.values.iter().zip(&f) {
        assert_eq!(a.to_bits(), b.to_bits());
    }
    // Cell (i, j, k) = (5, 2, 1) is at x-fastest index (1·4 + 2)·7 + 5.
    assert_eq!(img.values[(4 + 2) * 7 + 5], 5.0 + 200.0 + 10_000.0 + 0.125);
}

#[test]
fn ascii_round_trip_is_exact() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("field_ascii.vti");
    let shape = [2, 3, 5];
    let f = field(shape);
    write_vti_ascii(&path, &f, [0.0, 0.0, 0.0], 1.0, shape).unwrap();
    let img = read_vti(&path).unwrap();
    assert_eq!(img.cells, [5, 3, 2]);
    for (a, b) in img.values.iter().zip(&f) {
        assert_eq!(a.to_bits(), b.to_bits());
    }
}

#[test]
fn xml_is_what_paraview_expects() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("field.vti");
    let shape = [2, 3, 4];
    let f = field(shape);
    write_vti(&path, &f, [1.0, 2.0, 3.0], 2.0, shape).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.starts_with("<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\""));
    for needle in [
        "byte_order=\"LittleEndian\"",
        "header_type=\"UInt64\"",
        "WholeExtent=\"0 4 0 3 0 2\"",
        "Origin=\"1.0 2.0 3.0\"",
        "Spacing=\"2.0 2.0 2.0\"",
        "<Piece Extent=\"0 4 0 3 0 2\">",
        "<CellData Scalars=\"coverage\">",
        "type=\"Float32\" Name=\"coverage\" NumberOfComponents=\"1\" format=\"binary\"",
        "</DataArray>",
        "</CellData>",
        "</Piece>",
        "</ImageData>",
        "</VTKFile>",
    ] {
        assert!(text.contains(needle), "missing {needle}\n{text}");
    }
    // The base64 block: an 8-byte little-endian byte count, then the floats.
    let start = text.find("format=\"binary\">").unwrap() + "format=\"binary\">".len();
    let end = text.find("</DataArray>").unwrap();
    let raw = base64::engine::general_purpose::STANDARD
        .decode(text[start..end].trim())
        .unwrap();
    assert_eq!(u64::from_le_bytes(raw[..8].try_into().unwrap()), 4 * 24);
    assert_eq!(raw.len(), 8 + 4 * 24);
    assert_eq!(f32::from_le_bytes(raw[8..12].try_into().unwrap()), f[0]);
}

#[test]
fn bad_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.vti");
    assert!(write_vti(&path, &[0.0; 5], [0.0; 3], 1.0, [1, 2, 3]).is_err());
    assert!(write_vti(&path, &[0.0; 6], [0.0; 3], 0.0, [1, 2, 3]).is_err());
    std::fs::write(&path, "<VTKFile type=\"PolyData\">").unwrap();
    assert!(read_vti(&path).unwrap_err().contains("ImageData"));
    assert!(write_vti(
        &dir.path().join("no/such/dir/x.vti"),
        &[0.0; 6],
        [0.0; 3],
        1.0,
        [1, 2, 3]
    )
    .is_err());
}
