//! The host's total of the per-subdomain errors, as a pairwise tree.

/// Pairwise sums of the per-subdomain errors, as a complete binary tree: an
/// update costs O(log M) and the total depends only on the current leaves (not
/// on the history of updates), so a run resumed from `Q` gives the same `E`
/// bit for bit, and the sum of non-negative terms keeps its relative precision.
#[derive(Clone, Debug, Default)]
pub(super) struct SumTree {
    leaves: usize,
    t: Vec<f64>,
}

impl SumTree {
    pub(super) fn new(n: usize) -> SumTree {
        let leaves = n.next_power_of_two().max(1);
        SumTree {
            leaves,
            t: vec![0.0; 2 * leaves],
        }
    }

    pub(super) fn set(&mut self, i: usize, v: f64) {
        let mut k = self.leaves + i;
        self.t[k] = v;
        while k > 1 {
            k /= 2;
            self.t[k] = self.t[2 * k] + self.t[2 * k + 1];
        }
    }

    /// Set every leaf at once (O(M)).
    pub(super) fn rebuild(&mut self, v: &[f64]) {
        self.t[self.leaves..self.leaves + v.len()].copy_from_slice(v);
        for k in (1..self.leaves).rev() {
            self.t[k] = self.t[2 * k] + self.t[2 * k + 1];
        }
    }

    pub(super) fn total(&self) -> f64 {
        self.t[1]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sum_tree_total_is_history_free() {
        let v: Vec<f64> = (0..37).map(|i| 1e6 / (1.0 + i as f64).powi(7)).collect();
        let mut a = SumTree::new(v.len());
        a.rebuild(&v);
        let mut b = SumTree::new(v.len());
        for (i, &x) in v.iter().enumerate().rev() {
            b.set(i, x + 1.0);
            b.set(i, x);
        }
        assert_eq!(a.total().to_bits(), b.total().to_bits());
        let exact: f64 = v.iter().sum();
        assert!((a.total() - exact).abs() <= 1e-15 * exact);
        a.set(3, 0.0);
        assert!((a.total() - (exact - v[3])).abs() <= 1e-15 * exact);
    }
}
