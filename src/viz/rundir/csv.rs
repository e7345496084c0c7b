//! The CSV reading shared by `metrics.csv` and `trajectory.csv`: a header of
//! column names, then rows split on commas (covsim writes no quoting), with
//! errors that name the file, the line and the column.

use crate::error::Error;
use crate::model::automaton::Mode;
use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};

/// A CSV file read as a header and rows of fields (no quoting: covsim writes none).
pub(super) struct Csv {
    pub(super) path: PathBuf,
    pub(super) columns: HashMap<String, usize>,
    pub(super) header: Vec<String>,
}

impl Csv {
    pub(super) fn col(&self, name: &str) -> Result<usize, Error> {
        self.columns.get(name).copied().ok_or_else(|| {
            Error::input(
                &self.path,
                name,
                format!("column missing (header: {})", self.header.join(",")),
            )
        })
    }
    pub(super) fn err(&self, line: usize, col: usize, msg: impl Into<String>) -> Error {
        let name = self.header.get(col).map(String::as_str).unwrap_or("?");
        Error::input(&self.path, format!("line {line}, column {name}"), msg)
    }
    pub(super) fn num(&self, fields: &[&str], line: usize, col: usize) -> Result<f64, Error> {
        let s = fields[col].trim();
        match s.parse::<f64>() {
            Ok(x) if x.is_finite() => Ok(x),
            Ok(x) => Err(self.err(line, col, format!("expected a finite number, found {x}"))),
            Err(_) => Err(self.err(line, col, format!("expected a number, found {s:?}"))),
        }
    }
    /// A number where `inf`/`nan`/empty are tolerated (read as NaN or ±inf).
    pub(super) fn lenient(&self, fields: &[&str], col: usize) -> f64 {
        fields[col].trim().parse::<f64>().unwrap_or(f64::NAN)
    }
    pub(super) fn mode(&self, fields: &[&str], line: usize, col: usize) -> Result<Mode, Error> {
        Mode::parse(fields[col]).ok_or_else(|| {
            let [a, b, c, d] = Mode::ALL.map(Mode::name);
            self.err(
                line,
                col,
                format!(
                    "expected {a}, {b}, {c} or {d}, found {:?}",
                    fields[col].trim()
                ),
            )
        })
    }
}

/// An open CSV whose header has been read.
pub(super) struct CsvReader {
    pub(super) csv: Csv,
    lines: std::io::Lines<BufReader<std::fs::File>>,
}

/// Open a CSV and read its header.
pub(super) fn open_csv(path: &Path) -> Result<CsvReader, Error> {
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut lines = BufReader::new(file).lines();
    let header_line = match lines.next() {
        Some(l) => l.map_err(|e| csv_io(path, e))?,
        None => return Err(Error::input(path, "-", "empty file (no header)")),
    };
    let header: Vec<String> = header_line
        .trim_start_matches('\u{feff}')
        .split(',')
        .map(|s| s.trim().to_string())
        .collect();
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
        lines,
    })
}

/// Call `row(csv, line_number, fields)` for each data row; error when none.
pub(super) fn for_each_row(
    reader: CsvReader,
    mut row: impl FnMut(&Csv, usize, &[&str]) -> Result<(), Error>,
) -> Result<usize, Error> {
    let CsvReader { csv, lines } = reader;
    let path = csv.path.clone();
    let mut rows = 0;
    for (k, line) in lines.enumerate() {
        let line = line.map_err(|e| csv_io(&path, e))?;
        let line_no = k + 2;
        if line.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').collect();
        if fields.len() != csv.header.len() {
            return Err(Error::input(
                &path,
                format!("line {line_no}"),
                format!(
                    "expected {} fields as in the header, found {}",
                    csv.header.len(),
                    fields.len()
                ),
            ));
        }
        row(&csv, line_no, &fields)?;
        rows += 1;
    }
    if rows == 0 {
        return Err(Error::input(&path, "-", "no data rows"));
    }
    Ok(rows)
}

/// A read error of a CSV file: invalid UTF-8 is an input error, the rest I/O.
fn csv_io(path: &Path, e: std::io::Error) -> Error {
    if e.kind() == std::io::ErrorKind::InvalidData {
        Error::input(path, "-", "not UTF-8 text")
    } else {
        Error::io(path, e)
    }
}
