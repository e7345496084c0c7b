//! Checkpoint support of the CPU backend: export and import of the
//! incremental per-subdomain sums, so that a run resumed from a checkpoint
//! continues bit for bit (sums recomputed from `Q` differ in the last bits
//! from sums kept incrementally over a run).

use super::CpuField;
use crate::error::Error;
use crate::field::IncrementalSums;

impl CpuField {
    /// The per-subdomain error and coverage sums as kept incrementally.
    pub(super) fn export_incremental(&self) -> IncrementalSums {
        IncrementalSums {
            error: self.sub_error.clone(),
            covered: self.sub_covered.clone(),
        }
    }

    /// Replace the sums recomputed from `Q` by `s`, after checking that they
    /// belong to this field: one value per subdomain, finite, within rounding
    /// of the recomputed sums, and zero error where every voxel is covered.
    pub(super) fn import_incremental(&mut self, s: &IncrementalSums) -> Result<(), String> {
        let m = self.subs.len();
        if s.error.len() != m || s.covered.len() != m {
            return Err(format!(
                "{} / {} subdomain sums for a field of {m} subdomains",
                s.error.len(),
                s.covered.len()
            ));
        }
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-6 * (1.0 + b.abs());
        for j in 0..m {
            let (e, c) = (s.error[j], s.covered[j]);
            if !(e.is_finite() && c.is_finite()) {
                return Err(format!("non-finite sums of subdomain {j}"));
            }
            if !close(e, self.sub_error[j]) || !close(c, self.sub_covered[j]) {
                return Err(format!(
                    "the sums of subdomain {j} ({e}, {c}) do not match the field ({}, {})",
                    self.sub_error[j], self.sub_covered[j]
                ));
            }
            if self.sub_under[j] == 0 && e != 0.0 {
                return Err(format!(
                    "subdomain {j} is fully covered but its error sum is {e}"
                ));
            }
        }
        self.sub_error.clone_from(&s.error);
        self.sub_covered.clone_from(&s.covered);
        Ok(())
    }
}

/// Map an import failure to the error the trait returns.
pub(super) fn import_error(msg: String) -> Error {
    Error::Other(format!("checkpoint sums: {msg}"))
}
