//! The checks of a value read from a scene file ([`Ctx`]): each refusal
//! is a one-line [`Error::Input`] naming the file and the key.

use std::path::Path;

use crate::error::Error;

/// The file being read, for the errors of its checks.
pub(super) struct Ctx<'a> {
    pub(super) file: &'a Path,
}

impl Ctx<'_> {
    pub(super) fn err(&self, key: &str, msg: impl Into<String>) -> Error {
        Error::input(self.file, key, msg)
    }

    pub(super) fn finite(&self, key: &str, v: f64) -> Result<f64, Error> {
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.err(key, format!("must be a finite number, got {v}")))
        }
    }

    pub(super) fn positive(&self, key: &str, v: f64) -> Result<f64, Error> {
        let v = self.finite(key, v)?;
        if v > 0.0 {
            Ok(v)
        } else {
            Err(self.err(key, format!("must be positive, got {v}")))
        }
    }

    pub(super) fn non_negative(&self, key: &str, v: f64) -> Result<f64, Error> {
        let v = self.finite(key, v)?;
        if v >= 0.0 {
            Ok(v)
        } else {
            Err(self.err(key, format!("must not be negative, got {v}")))
        }
    }

    pub(super) fn array<const N: usize>(&self, key: &str, v: &[f64]) -> Result<[f64; N], Error> {
        if v.len() != N {
            return Err(self.err(key, format!("expected {N} numbers, got {}", v.len())));
        }
        let mut out = [0.0; N];
        for (i, x) in v.iter().enumerate() {
            out[i] = self.finite(&format!("{key}[{i}]"), *x)?;
        }
        Ok(out)
    }

    pub(super) fn array_nonneg<const N: usize>(
        &self,
        key: &str,
        v: &[f64],
    ) -> Result<[f64; N], Error> {
        let a = self.array::<N>(key, v)?;
        for (i, x) in a.iter().enumerate() {
            self.non_negative(&format!("{key}[{i}]"), *x)?;
        }
        Ok(a)
    }
}
