//! The host's total of the per-subdomain errors, as a pairwise tree.

/// Leaves per block: the tree's nodes below a block are not stored but
/// summed from the block's leaves (512 contiguous bytes) when one of them
/// changes, so an update touches a few cache lines instead of a node per
/// level per leaf (a batch's members take turns on a core, so their trees
/// are cold).
const BLOCK: usize = 64;

/// Pairwise sums of the per-subdomain errors, as a complete binary tree: an
/// update costs O(log M) and the total depends only on the current leaves (not
/// on the history of updates), so a run resumed from `Q` gives the same `E`
/// bit for bit, and the sum of non-negative terms keeps its relative precision.
///
/// Stored as the leaves and the nodes from the blocks of [`BLOCK`] leaves
/// up (a heap: node `k`'s children are `2k` and `2k + 1`); a block's node is
/// the pairwise sum of its leaves, the same node the full tree has there.
#[derive(Clone, Debug, Default)]
pub(super) struct SumTree {
    /// The leaves, zero beyond the subdomains (a power of two of them).
    leaves: Vec<f64>,
    /// Leaves per block (`BLOCK`, or all of them when fewer).
    block: usize,
    /// The nodes from the blocks up: block `b` at `top[blocks + b]`, the
    /// total at `top[1]`.
    top: Vec<f64>,
}

impl SumTree {
    pub(super) fn new(n: usize) -> SumTree {
        let leaves = n.next_power_of_two().max(1);
        let block = BLOCK.min(leaves);
        SumTree {
            leaves: vec![0.0; leaves],
            block,
            top: vec![0.0; 2 * (leaves / block)],
        }
    }

    /// Leaf `i`.
    #[cfg(test)]
    fn leaf(&self, i: usize) -> f64 {
        self.leaves[i]
    }

    /// Number of blocks.
    fn blocks(&self) -> usize {
        self.leaves.len() / self.block
    }

    /// The pairwise sum of block `b`'s leaves: neighbours first, then
    /// neighbouring pairs, and so on (the full tree's order).
    fn block_sum(&self, b: usize) -> f64 {
        let mut s = [0.0f64; BLOCK];
        let n = self.block;
        s[..n].copy_from_slice(&self.leaves[b * n..(b + 1) * n]);
        let mut w = n;
        while w > 1 {
            w /= 2;
            for i in 0..w {
                s[i] = s[2 * i] + s[2 * i + 1];
            }
        }
        s[0]
    }

    #[cfg(test)]
    pub(super) fn set(&mut self, i: usize, v: f64) {
        self.leaves[i] = v;
        let nb = self.blocks();
        let mut k = nb + i / self.block;
        self.top[k] = self.block_sum(i / self.block);
        while k > 1 {
            k /= 2;
            self.top[k] = self.top[2 * k] + self.top[2 * k + 1];
        }
    }

    /// Set the leaves `(i, v)` of `items`, then every node above them once:
    /// the same tree as setting each in turn (a node is the sum of its two
    /// children either way), without walking the shared upper levels once
    /// per leaf. `scratch` is working space.
    pub(super) fn set_many(
        &mut self,
        items: impl IntoIterator<Item = (usize, f64)>,
        scratch: &mut Vec<usize>,
    ) {
        scratch.clear();
        for (i, v) in items {
            self.leaves[i] = v;
            scratch.push(i / self.block);
        }
        scratch.sort_unstable();
        scratch.dedup();
        let nb = self.blocks();
        for b in scratch.iter_mut() {
            self.top[nb + *b] = self.block_sum(*b);
            *b = (nb + *b) / 2;
        }
        while !scratch.is_empty() && scratch[0] > 0 {
            scratch.dedup();
            for &k in scratch.iter() {
                self.top[k] = self.top[2 * k] + self.top[2 * k + 1];
            }
            for k in scratch.iter_mut() {
                *k /= 2;
            }
        }
    }

    /// Set every leaf at once (O(M)).
    pub(super) fn rebuild(&mut self, v: &[f64]) {
        self.leaves[..v.len()].copy_from_slice(v);
        let nb = self.blocks();
        for b in 0..nb {
            self.top[nb + b] = self.block_sum(b);
        }
        for k in (1..nb).rev() {
            self.top[k] = self.top[2 * k] + self.top[2 * k + 1];
        }
    }

    pub(super) fn total(&self) -> f64 {
        // One block: its node is the total.
        self.top[1]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The pairwise sum the tree stands for: neighbours first, and so on up.
    fn pairwise(v: &[f64]) -> f64 {
        let mut s: Vec<f64> = v.to_vec();
        s.resize(v.len().next_power_of_two().max(1), 0.0);
        while s.len() > 1 {
            s = s.chunks(2).map(|p| p[0] + p[1]).collect();
        }
        s[0]
    }

    #[test]
    fn sum_tree_total_is_history_free() {
        for n in [1, 2, 37, 64, 65, 300, 4000] {
            let v: Vec<f64> = (0..n).map(|i| 1e6 / (1.0 + i as f64).powi(7)).collect();
            let mut a = SumTree::new(v.len());
            a.rebuild(&v);
            let mut b = SumTree::new(v.len());
            for (i, &x) in v.iter().enumerate().rev() {
                b.set(i, x + 1.0);
                b.set(i, x);
            }
            assert_eq!(a.total().to_bits(), b.total().to_bits(), "{n} leaves");
            assert_eq!(a.total().to_bits(), pairwise(&v).to_bits(), "{n} leaves");
            let exact: f64 = v.iter().sum();
            assert!((a.total() - exact).abs() <= 1e-14 * exact);
            if n > 3 {
                a.set(3, 0.0);
                assert!((a.total() - (exact - v[3])).abs() <= 1e-14 * exact);
            }
        }
    }

    #[test]
    fn set_many_builds_the_tree_that_set_does() {
        // Scattered and clustered leaves, some twice (the last value wins),
        // over several rounds: every node equals the one-by-one tree's, and
        // the total is the pairwise sum of the leaves.
        for n in [5, 300, 4000] {
            let mut one = SumTree::new(n);
            let mut many = SumTree::new(n);
            let mut scratch = Vec::new();
            let mut v = vec![0.0; n];
            for round in 0..5u64 {
                let items: Vec<(usize, f64)> = (0..40u64)
                    .map(|k| {
                        let i = ((k * k * 7 + round * 13) % n as u64) as usize;
                        (i, 1.0 / (1.0 + (k + round) as f64).powi(3))
                    })
                    .chain((0..10).map(|i| ((100 + i) % n, round as f64 + 0.5)))
                    .collect();
                for &(i, x) in &items {
                    one.set(i, x);
                    v[i] = x;
                }
                many.set_many(items.iter().copied(), &mut scratch);
                let bits = |t: &SumTree| t.top.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&one), bits(&many), "{n} leaves, round {round}");
                assert_eq!(many.total().to_bits(), pairwise(&v).to_bits());
                assert_eq!(many.leaf(n - 1), v[n - 1]);
            }
            assert!(one.total() > 0.0);
        }
    }
}
