//! A reader of the `.vti` files `covsim::output::vti` writes, for the tests
//! only (the library writes VTK and never reads it back; ParaView and the
//! `vtk` Python package are the readers users have). It parses the XML with
//! `quick-xml` and the inline binary arrays with `base64`, both
//! dev-dependencies, and reads only what the writers produce: one piece of
//! uncompressed cell-data arrays, the first `Float32` (`coverage`), the
//! others `UInt8` masks (`solid`, `region`).
#![allow(dead_code)]

use base64::Engine;
use quick_xml::events::{BytesStart, Event};
use quick_xml::Reader;
use std::collections::HashMap;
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
    /// The first cell array's `Name`.
    pub name: String,
    /// Its values, x fastest.
    pub values: Vec<f32>,
    /// The `UInt8` cell arrays after it, by name, x fastest.
    pub masks: Vec<(String, Vec<u8>)>,
}

fn attrs(e: &BytesStart) -> Result<HashMap<String, String>, String> {
    e.attributes()
        .map(|a| {
            let a = a.map_err(|e| format!("bad attribute: {e}"))?;
            Ok((a.key.as_ref().to_string(), a.value.to_string()))
        })
        .collect()
}

fn numbers<T: std::str::FromStr>(s: &str, n: usize, key: &str) -> Result<Vec<T>, String> {
    let v: Vec<T> = s
        .split_whitespace()
        .map(|x| {
            x.parse::<T>()
                .map_err(|_| format!("{key}: bad number {x:?}"))
        })
        .collect::<Result<_, _>>()?;
    if v.len() != n {
        return Err(format!("{key}: expected {n} numbers, found {s:?}"));
    }
    Ok(v)
}

/// One `DataArray` being read: its attributes and its text.
struct Array {
    attrs: HashMap<String, String>,
    text: String,
}

/// Decode one array's payload into its little-endian bytes.
fn payload(a: &Array, header_u64: bool, size: usize) -> Result<Vec<u8>, String> {
    let body = a.text.trim();
    match a.attrs.get("format").map(String::as_str) {
        Some("ascii") if size == 4 => Ok(body
            .split_whitespace()
            .map(|x| x.parse::<f32>().map(f32::to_le_bytes))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|_| "bad ascii number".to_string())?
            .concat()),
        Some("ascii") => body
            .split_whitespace()
            .map(|x| x.parse::<u8>().map_err(|_| "bad ascii number".to_string()))
            .collect(),
        Some("binary") => {
            let compact: String = body.split_whitespace().collect();
            let raw = base64::engine::general_purpose::STANDARD
                .decode(compact)
                .map_err(|e| format!("bad base64: {e}"))?;
            let hl = if header_u64 { 8 } else { 4 };
            if raw.len() < hl {
                return Err("binary block too short".into());
            }
            let nbytes = if header_u64 {
                u64::from_le_bytes(raw[..8].try_into().unwrap()) as usize
            } else {
                u32::from_le_bytes(raw[..4].try_into().unwrap()) as usize
            };
            if raw.len() != hl + nbytes || nbytes % size != 0 {
                return Err("binary block length does not match its header".into());
            }
            Ok(raw[hl..].to_vec())
        }
        other => Err(format!("format {other:?} is not read")),
    }
}

/// Read a `.vti` written by `write_vti` or `write_vti_ascii`.
pub fn read_vti(path: &Path) -> Result<VtiImage, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut reader = Reader::from_str(&text);
    let mut header_u64 = false;
    let mut extent: Option<Vec<i64>> = None;
    let (mut origin, mut spacing) = ([0.0; 3], [0.0; 3]);
    let mut in_cells = false;
    let mut arrays: Vec<Array> = Vec::new();
    let mut open: Option<Array> = None;
    loop {
        match reader.read_event().map_err(|e| format!("bad XML: {e}"))? {
            Event::Eof => break,
            Event::Start(e) | Event::Empty(e) => {
                let a = attrs(&e)?;
                match e.name().as_ref() {
                    "VTKFile" => {
                        if a.get("type").map(String::as_str) != Some("ImageData") {
                            return Err("type: not ImageData".into());
                        }
                        if a.get("byte_order").map_or("LittleEndian", String::as_str)
                            != "LittleEndian"
                        {
                            return Err("byte_order: only LittleEndian is read".into());
                        }
                        header_u64 = a.get("header_type").map(String::as_str) == Some("UInt64");
                    }
                    "ImageData" => {
                        let get = |k: &str| a.get(k).ok_or(format!("{k}: attribute missing"));
                        extent = Some(numbers(get("WholeExtent")?, 6, "WholeExtent")?);
                        origin = numbers(get("Origin")?, 3, "Origin")?.try_into().unwrap();
                        spacing = numbers(get("Spacing")?, 3, "Spacing")?.try_into().unwrap();
                    }
                    "CellData" => in_cells = true,
                    "DataArray" if in_cells => {
                        open = Some(Array {
                            attrs: a,
                            text: String::new(),
                        })
                    }
                    _ => {}
                }
            }
            Event::Text(t) => {
                if let Some(a) = open.as_mut() {
                    a.text.push_str(&t);
                }
            }
            Event::End(e) => match e.name().as_ref() {
                "DataArray" => arrays.extend(open.take()),
                "CellData" => in_cells = false,
                _ => {}
            },
            _ => {}
        }
    }
    let ext = extent.ok_or("ImageData: element missing")?;
    if ext[1] < ext[0] || ext[3] < ext[2] || ext[5] < ext[4] {
        return Err("WholeExtent: expected lo hi lo hi lo hi".into());
    }
    let cells = [
        (ext[1] - ext[0]) as usize,
        (ext[3] - ext[2]) as usize,
        (ext[5] - ext[4]) as usize,
    ];
    let n = cells.iter().product::<usize>();
    let (first, rest) = arrays.split_first().ok_or("DataArray: element missing")?;
    if first.attrs.get("type").map(String::as_str) != Some("Float32") {
        return Err("DataArray.type: only Float32 is read first".into());
    }
    let raw = payload(first, header_u64, 4)?;
    if raw.len() != 4 * n {
        return Err(format!("{} values for {n} cells", raw.len() / 4));
    }
    let values = raw
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    let mut masks = Vec::new();
    for a in rest {
        if a.attrs.get("type").map(String::as_str) != Some("UInt8") {
            return Err("DataArray.type: only UInt8 is read after the first array".into());
        }
        let raw = payload(a, header_u64, 1)?;
        if raw.len() != n {
            return Err(format!("{} values for {n} cells", raw.len()));
        }
        masks.push((a.attrs.get("Name").cloned().unwrap_or_default(), raw));
    }
    Ok(VtiImage {
        origin,
        spacing,
        cells,
        name: first.attrs.get("Name").cloned().unwrap_or_default(),
        values,
        masks,
    })
}
