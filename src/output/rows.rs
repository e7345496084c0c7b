//! The rows of `metrics.csv` and `trajectory.csv`, each format defined once
//! as a serde type: [`output::records`](super::records) writes them with the
//! `csv` crate and the run directory's reader parses them back with it.
//!
//! Numbers are [`Num`] cells: written as Rust's `{}` prints an `f64` (the
//! shortest form that reads back to the same bits, never an exponent), a
//! non-finite value as an empty cell; read back as a finite number, with
//! the error naming what was found. [`Lenient`] cells are written the same
//! way and read as NaN when empty or not a number (the separation margin
//! of a single agent, `ê_i`).

use std::fmt;

use serde::de::{self, Deserializer, Visitor};
use serde::ser::{SerializeTuple, Serializer};
use serde::{Deserialize, Serialize};

use crate::model::automaton::Mode;

/// A number cell: `{x}`, or empty when `x` is not finite; read back it must
/// be a finite number.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Num(pub f64);

/// A number cell read leniently: empty, `inf`, `nan` or text read as NaN
/// (or ±∞ where it says so); written as [`Num`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lenient(pub f64);

impl Default for Lenient {
    fn default() -> Lenient {
        Lenient(f64::NAN)
    }
}

fn write_number<S: Serializer>(x: f64, s: S) -> Result<S::Ok, S::Error> {
    if x.is_finite() {
        s.collect_str(&x)
    } else {
        s.serialize_str("")
    }
}

impl Serialize for Num {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        write_number(self.0, s)
    }
}

impl Serialize for Lenient {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        write_number(self.0, s)
    }
}

/// Deserialize a cell as the text it holds and turn it into `T` with `f`,
/// whose error message becomes the cell's.
fn from_text<'de, D, T>(d: D, f: fn(&str) -> Result<T, String>) -> Result<T, D::Error>
where
    D: Deserializer<'de>,
{
    struct Text<T>(fn(&str) -> Result<T, String>);
    impl<T> Visitor<'_> for Text<T> {
        type Value = T;
        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            f.write_str("a CSV cell")
        }
        fn visit_str<E: de::Error>(self, s: &str) -> Result<T, E> {
            (self.0)(s).map_err(E::custom)
        }
    }
    d.deserialize_str(Text(f))
}

impl<'de> Deserialize<'de> for Num {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Num, D::Error> {
        from_text(d, |s| {
            let s = s.trim();
            match s.parse::<f64>() {
                Ok(x) if x.is_finite() => Ok(Num(x)),
                Ok(x) => Err(format!("expected a finite number, found {x}")),
                Err(_) => Err(format!("expected a number, found {s:?}")),
            }
        })
    }
}

impl<'de> Deserialize<'de> for Lenient {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Lenient, D::Error> {
        from_text(d, |s| Ok(Lenient(s.trim().parse().unwrap_or(f64::NAN))))
    }
}

/// An agent's mode as a cell: [`Mode::name`], read back by [`Mode::parse`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ModeCell(pub Mode);

impl Serialize for ModeCell {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.0.name())
    }
}

impl<'de> Deserialize<'de> for ModeCell {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<ModeCell, D::Error> {
        from_text(d, |s| {
            Mode::parse(s).map(ModeCell).ok_or_else(|| {
                let [a, b, c, d] = Mode::ALL.map(Mode::name);
                format!("expected {a}, {b}, {c} or {d}, found {:?}", s.trim())
            })
        })
    }
}

/// An agent's number, from 1.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(transparent)]
pub struct AgentNo(pub usize);

impl<'de> Deserialize<'de> for AgentNo {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<AgentNo, D::Error> {
        from_text(d, |s| {
            let s = s.trim();
            match s.parse() {
                Ok(a) if a >= 1 => Ok(AgentNo(a)),
                _ => Err(format!("expected an agent number from 1, found {s:?}")),
            }
        })
    }
}

/// One row of `trajectory.csv`: agent `agent`'s state at time `t` and its
/// command over `[t, t + dt)`. The field names are the columns, in order.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryRow {
    /// Time, s.
    pub t: Num,
    /// The agent, from 1.
    pub agent: AgentNo,
    /// Its mode.
    pub mode: ModeCell,
    /// Position `x`, m.
    pub x: Num,
    /// Position `y`, m.
    pub y: Num,
    /// Position `z`, m.
    pub z: Num,
    /// Attitude `Φ`, rad.
    pub phi: Num,
    /// Attitude `Θ`, rad.
    pub theta: Num,
    /// Attitude `Ψ`, rad.
    pub psi: Num,
    /// Commanded velocity `u`, m/s.
    pub u: Num,
    /// Commanded velocity `v`, m/s.
    pub v: Num,
    /// Commanded velocity `w`, m/s.
    pub w: Num,
    /// Commanded rate `q`, rad/s.
    pub q: Num,
    /// Commanded rate `r`, rad/s.
    pub r: Num,
    /// Commanded rate `s`, rad/s.
    pub s: Num,
    /// `ê_i` (a column older files may lack: NaN then).
    #[serde(default)]
    pub e_hat: Lenient,
}

impl TrajectoryRow {
    /// The columns, in order: the field names.
    pub fn columns() -> &'static [&'static str] {
        field_names::<TrajectoryRow>()
    }

    /// Columns a reader may find missing (read as their default).
    pub const OPTIONAL: &'static [&'static str] = &["e_hat"];
}

/// One row of `metrics.csv`: `t, error_norm, min_separation_margin`, then
/// `mode_i, effort_i` of each agent `i` from 1 (see [`MetricsRow::header`]).
/// A row is a flat tuple of cells in that order, both ways.
#[derive(Clone, Debug, PartialEq)]
pub struct MetricsRow {
    /// Time, s.
    pub t: Num,
    /// `E/E0`.
    pub error_norm: Num,
    /// `min d_ij − r_i − r_j` (∞ with one agent: an empty cell).
    pub min_separation_margin: Lenient,
    /// Each agent's mode and cumulative effort.
    pub agents: Vec<(ModeCell, Num)>,
}

impl MetricsRow {
    /// The columns before the agents'.
    pub const FIXED: [&'static str; 3] = ["t", "error_norm", "min_separation_margin"];

    /// The two columns of agent `i` (from 1): `mode_i`, `effort_i`.
    pub fn agent_columns(i: usize) -> [String; 2] {
        [format!("mode_{i}"), format!("effort_{i}")]
    }

    /// The header of `n` agents.
    pub fn header(n: usize) -> Vec<String> {
        let mut h: Vec<String> = MetricsRow::FIXED.map(String::from).into();
        h.extend((1..=n).flat_map(MetricsRow::agent_columns));
        h
    }
}

impl Serialize for MetricsRow {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut t = s.serialize_tuple(3 + 2 * self.agents.len())?;
        t.serialize_element(&self.t)?;
        t.serialize_element(&self.error_norm)?;
        t.serialize_element(&self.min_separation_margin)?;
        for (mode, effort) in &self.agents {
            t.serialize_element(mode)?;
            t.serialize_element(effort)?;
        }
        t.end()
    }
}

impl<'de> Deserialize<'de> for MetricsRow {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<MetricsRow, D::Error> {
        struct Row;
        impl<'de> Visitor<'de> for Row {
            type Value = MetricsRow;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a metrics.csv row")
            }
            fn visit_seq<A: de::SeqAccess<'de>>(self, mut a: A) -> Result<MetricsRow, A::Error> {
                let missing = || de::Error::custom("row too short");
                let t = a.next_element()?.ok_or_else(missing)?;
                let error_norm = a.next_element()?.ok_or_else(missing)?;
                let min_separation_margin = a.next_element()?.ok_or_else(missing)?;
                let mut agents = Vec::new();
                while let Some(mode) = a.next_element()? {
                    agents.push((mode, a.next_element()?.ok_or_else(missing)?));
                }
                Ok(MetricsRow {
                    t,
                    error_norm,
                    min_separation_margin,
                    agents,
                })
            }
        }
        d.deserialize_seq(Row)
    }
}

/// A row `T` whose deserialization error says at which cell (from 0) it
/// failed, for the reader to name the column: the `csv` crate gives no
/// index with a cell's own error, so the index is tracked
/// (`serde_path_to_error`) and put before the message ([`Located::split`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Located<T>(pub T);

/// Between the cell's index and the message in a [`Located`] error.
const CELL_SEP: char = '\u{1f}';

impl<T> Located<T> {
    /// The cell index and the message of a [`Located`] error's text.
    pub fn split(msg: &str) -> (Option<usize>, &str) {
        match msg.split_once(CELL_SEP) {
            Some((k, m)) => (k.parse().ok(), m),
            None => (None, msg),
        }
    }
}

impl<'de, T: Deserialize<'de>> Deserialize<'de> for Located<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Located<T>, D::Error> {
        serde_path_to_error::deserialize(d)
            .map(Located)
            .map_err(|e| {
                let cell = e.path().iter().rev().find_map(|s| match s {
                    serde_path_to_error::Segment::Seq { index } => Some(*index),
                    _ => None,
                });
                let msg = e.into_inner().to_string();
                match cell {
                    Some(k) => de::Error::custom(format!("{k}{CELL_SEP}{msg}")),
                    None => de::Error::custom(msg),
                }
            })
    }
}

/// The field names of a struct `T` that derives `Deserialize`, in order, as
/// serde hands them to a deserializer (so that a header and the struct it
/// names cannot drift apart).
pub fn field_names<T: for<'de> Deserialize<'de>>() -> &'static [&'static str] {
    struct Fields(&'static [&'static str]);
    impl<'de> Deserializer<'de> for &mut Fields {
        type Error = de::value::Error;
        fn deserialize_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, Self::Error> {
            Err(de::Error::custom("not a struct"))
        }
        fn deserialize_struct<V: Visitor<'de>>(
            self,
            _: &'static str,
            fields: &'static [&'static str],
            _: V,
        ) -> Result<V::Value, Self::Error> {
            self.0 = fields;
            Err(de::Error::custom("names taken"))
        }
        serde::forward_to_deserialize_any! {
            bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string
            bytes byte_buf option unit unit_struct newtype_struct seq tuple
            tuple_struct map enum identifier ignored_any
        }
    }
    let mut f = Fields(&[]);
    let _ = T::deserialize(&mut f);
    f.0
}

/// A `csv` writer of rows (no header: the writers put theirs first) into `w`.
pub fn writer<W: std::io::Write>(w: W) -> csv::Writer<W> {
    csv::WriterBuilder::new()
        .has_headers(false)
        .buffer_capacity(4096)
        .from_writer(w)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn text<T: Serialize>(rows: &[T]) -> String {
        let mut w = writer(Vec::new());
        for r in rows {
            w.serialize(r).unwrap();
        }
        String::from_utf8(w.into_inner().unwrap()).unwrap()
    }

    #[test]
    fn numbers_are_written_as_rust_prints_them() {
        let row = MetricsRow {
            t: Num(1.0),
            error_norm: Num(1e-7),
            min_separation_margin: Lenient(f64::INFINITY),
            agents: vec![
                (ModeCell(Mode::Scan), Num(2113.0)),
                (ModeCell(Mode::Local), Num(0.1)),
            ],
        };
        assert_eq!(text(&[row]), "1,0.0000001,,scan,2113,local,0.1\n");
        assert_eq!(
            MetricsRow::header(2).join(","),
            "t,error_norm,min_separation_margin,mode_1,effort_1,mode_2,effort_2"
        );
    }

    #[test]
    fn trajectory_columns_are_its_fields() {
        assert_eq!(
            TrajectoryRow::columns().join(","),
            "t,agent,mode,x,y,z,phi,theta,psi,u,v,w,q,r,s,e_hat"
        );
    }

    #[test]
    fn rows_read_back() {
        let line = "0.5,2,hold,1,2,3,0,0.25,-1,0,0,0,0,0,0,\n";
        let mut r = csv::ReaderBuilder::new()
            .has_headers(false)
            .from_reader(line.as_bytes());
        let row: TrajectoryRow = r.deserialize().next().unwrap().unwrap();
        assert_eq!(row.agent, AgentNo(2));
        assert_eq!(row.mode, ModeCell(Mode::Hold));
        assert!(row.e_hat.0.is_nan());
        assert_eq!(text(&[row]), line);
        let bad = |s: &str| {
            let mut r = csv::ReaderBuilder::new()
                .has_headers(false)
                .from_reader(s.as_bytes());
            let e = r
                .deserialize::<Located<TrajectoryRow>>()
                .next()
                .unwrap()
                .unwrap_err();
            match e.kind() {
                csv::ErrorKind::Deserialize { err, .. } => match err.kind() {
                    csv::DeserializeErrorKind::Message(m) => {
                        let (k, m) = Located::<()>::split(m);
                        (k, m.to_string())
                    }
                    k => panic!("{k:?}"),
                },
                k => panic!("{k:?}"),
            }
        };
        let (field, msg) = bad("0,1,local,1,abc,3,0,0,0,0,0,0,0,0,0,0\n");
        assert_eq!(field, Some(4));
        assert!(msg.contains("expected a number, found \"abc\""), "{msg}");
        let (field, msg) = bad("0,0,local,1,2,3,0,0,0,0,0,0,0,0,0,0\n");
        assert_eq!(field, Some(1));
        assert!(
            msg.contains("expected an agent number from 1, found \"0\""),
            "{msg}"
        );
        let (_, msg) = bad("0,1,idle,1,2,3,0,0,0,0,0,0,0,0,0,0\n");
        assert!(msg.contains("expected local, global, scan or hold, found \"idle\""));
        let (_, msg) = bad("inf,1,local,1,2,3,0,0,0,0,0,0,0,0,0,0\n");
        assert!(msg.contains("expected a finite number, found inf"), "{msg}");
    }
}
