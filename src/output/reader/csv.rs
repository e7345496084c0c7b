//! The CSV reading shared by `metrics.csv` and `trajectory.csv`, with the
//! `csv` crate into the row types the writer uses ([`crate::output::rows`]):
//! a header of column names, found by name in any order, then each row's
//! cells taken in the row type's order and deserialized, with errors that
//! name the file, the line and the column.

use crate::error::Error;
use crate::output::rows::Located;
use serde::de::DeserializeOwned;
use std::collections::HashMap;
use std::fs::File;
use std::path::{Path, PathBuf};

/// A CSV file's header, with the errors that name its lines and columns.
pub(super) struct Csv {
    pub(super) path: PathBuf,
    pub(super) columns: HashMap<String, usize>,
    pub(super) header: Vec<String>,
}

impl Csv {
    /// The index of column `name` (an input error naming it when missing).
    pub(super) fn col(&self, name: &str) -> Result<usize, Error> {
        self.columns.get(name).copied().ok_or_else(|| {
            Error::input(
                &self.path,
                name,
                format!("column missing (header: {})", self.header.join(",")),
            )
        })
    }
    /// An input error at `line`, column `col`.
    pub(super) fn err(&self, line: usize, col: usize, msg: impl Into<String>) -> Error {
        let name = self.header.get(col).map(String::as_str).unwrap_or("?");
        Error::input(&self.path, format!("line {line}, column {name}"), msg)
    }
}

/// An open CSV whose header has been read.
pub(super) struct CsvReader {
    pub(super) csv: Csv,
    reader: csv::Reader<File>,
}

/// Open a CSV and read its header.
pub(super) fn open_csv(path: &Path) -> Result<CsvReader, Error> {
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    let empty = file.metadata().map_err(|e| Error::io(path, e))?.len() == 0;
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(true)
        .from_reader(file);
    if empty {
        return Err(Error::input(path, "-", "empty file (no header)"));
    }
    let mut header: Vec<String> = reader
        .headers()
        .map_err(|e| csv_error(path, e))?
        .iter()
        .map(|s| s.trim().to_string())
        .collect();
    if header.is_empty() {
        header.push(String::new()); // blank lines only: one unnamed column
    }
    header[0] = header[0].trim_start_matches('\u{feff}').to_string();
    let mut columns = HashMap::new();
    for (i, h) in header.iter().enumerate() {
        if columns.insert(h.clone(), i).is_some() {
            return Err(Error::input(
                path,
                h.as_str(),
                "column appears twice in the header",
            ));
        }
    }
    Ok(CsvReader {
        csv: Csv {
            path: path.to_path_buf(),
            columns,
            header,
        },
        reader,
    })
}

/// Deserialize each data row as a `T` from the cells of the columns
/// `select` (in `T`'s order; `None`: a column the file lacks, an empty
/// cell) and call `row(csv, line_number, value)`; error when there is none.
pub(super) fn for_each_row<T: DeserializeOwned>(
    reader: CsvReader,
    select: &[Option<usize>],
    mut row: impl FnMut(&Csv, usize, T) -> Result<(), Error>,
) -> Result<usize, Error> {
    let CsvReader { csv, mut reader } = reader;
    let mut record = csv::StringRecord::new();
    let mut cells = csv::StringRecord::new();
    let mut rows = 0;
    while reader
        .read_record(&mut record)
        .map_err(|e| csv_error(&csv.path, e))?
    {
        let line = record.position().map_or(0, |p| p.line() as usize);
        if record.len() == 1 && record[0].trim().is_empty() {
            continue;
        }
        if record.len() != csv.header.len() {
            return Err(Error::input(
                &csv.path,
                format!("line {line}"),
                format!(
                    "expected {} fields as in the header, found {}",
                    csv.header.len(),
                    record.len()
                ),
            ));
        }
        cells.clear();
        for c in select {
            cells.push_field(c.map_or("", |i| &record[i]));
        }
        let value: Located<T> = cells.deserialize(None).map_err(|e| {
            let msg = match e.kind() {
                csv::ErrorKind::Deserialize { err, .. } => match err.kind() {
                    csv::DeserializeErrorKind::Message(m) => m.clone(),
                    other => other.to_string(),
                },
                other => format!("{other:?}"),
            };
            let (k, msg) = Located::<()>::split(&msg);
            match k.and_then(|k| select.get(k).copied().flatten()) {
                Some(col) => csv.err(line, col, msg),
                None => Error::input(&csv.path, format!("line {line}"), msg),
            }
        })?;
        let Located(value) = value;
        row(&csv, line, value)?;
        rows += 1;
    }
    if rows == 0 {
        return Err(Error::input(&csv.path, "-", "no data rows"));
    }
    Ok(rows)
}

/// A read error of a CSV file: invalid UTF-8 is an input error, I/O an
/// I/O error, the rest an input error naming the file.
fn csv_error(path: &Path, e: csv::Error) -> Error {
    let msg = e.to_string();
    match e.into_kind() {
        csv::ErrorKind::Utf8 { .. } => Error::input(path, "-", "not UTF-8 text"),
        csv::ErrorKind::Io(io) => Error::io(path, io),
        _ => Error::input(path, "-", msg),
    }
}
