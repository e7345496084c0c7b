//! A bit per voxel of a grid (docs/model.md §11): the solid voxels of the
//! obstacles, a region of interest, the coverable set.
//!
//! Bits follow the grid's `(nz, ny, nx)` C order: voxel `idx = (k·ny + j)·nx + i`
//! is bit `idx % 64` of word `idx / 64`. On a little-endian host the words
//! reinterpret as `u32`s with the low half first, which is the layout the
//! WGSL kernels read (`words_u32`): bit `idx % 32` of `u32` word `idx / 32`.

/// A bit per voxel of a grid of `n = (nx, ny, nz)` voxels.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct VoxelMask {
    n: [usize; 3],
    words: Vec<u64>,
}

impl VoxelMask {
    /// No voxel set.
    pub fn empty(n: [usize; 3]) -> VoxelMask {
        let len = n[0] * n[1] * n[2];
        VoxelMask {
            n,
            words: vec![0; len.div_ceil(64)],
        }
    }

    /// Every voxel set.
    pub fn full(n: [usize; 3]) -> VoxelMask {
        let mut m = VoxelMask::empty(n);
        m.words.iter_mut().for_each(|w| *w = !0);
        m.clear_tail();
        m
    }

    /// The voxels `(i, j, k)` for which `f` holds.
    pub fn from_fn(n: [usize; 3], mut f: impl FnMut(usize, usize, usize) -> bool) -> VoxelMask {
        let mut m = VoxelMask::empty(n);
        let mut idx = 0;
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    if f(i, j, k) {
                        m.words[idx / 64] |= 1 << (idx % 64);
                    }
                    idx += 1;
                }
            }
        }
        m
    }

    /// Voxel counts `(nx, ny, nz)`.
    pub fn n(&self) -> [usize; 3] {
        self.n
    }

    /// Number of voxels (set or not).
    pub fn len(&self) -> usize {
        self.n[0] * self.n[1] * self.n[2]
    }

    /// Whether the grid has no voxels.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Whether voxel `idx` is set.
    #[inline]
    pub fn get(&self, idx: usize) -> bool {
        (self.words[idx / 64] >> (idx % 64)) & 1 == 1
    }

    /// Whether voxel `(i, j, k)` is set.
    #[inline]
    pub fn get3(&self, i: usize, j: usize, k: usize) -> bool {
        self.get((k * self.n[1] + j) * self.n[0] + i)
    }

    /// Set or clear voxel `idx`.
    #[inline]
    pub fn set(&mut self, idx: usize, on: bool) {
        let (w, b) = (idx / 64, idx % 64);
        if on {
            self.words[w] |= 1 << b;
        } else {
            self.words[w] &= !(1 << b);
        }
    }

    /// Number of voxels set.
    pub fn count(&self) -> usize {
        self.words.iter().map(|w| w.count_ones() as usize).sum()
    }

    /// Whether no voxel is set.
    pub fn none(&self) -> bool {
        self.words.iter().all(|&w| w == 0)
    }

    /// The flat indices of the voxels set, ascending.
    pub fn ones(&self) -> impl Iterator<Item = usize> + '_ {
        self.words.iter().enumerate().flat_map(|(w, &word)| {
            let mut rest = word;
            std::iter::from_fn(move || {
                if rest == 0 {
                    return None;
                }
                let b = rest.trailing_zeros() as usize;
                rest &= rest - 1;
                Some(w * 64 + b)
            })
        })
    }

    /// The words, bit `idx % 64` of word `idx / 64`; bits past the last voxel are 0.
    pub fn words(&self) -> &[u64] {
        &self.words
    }

    /// The bits as `u32` words (bit `idx % 32` of word `idx / 32`), the layout
    /// of the WGSL kernels' bit-packed storage buffers.
    pub fn words_u32(&self) -> Vec<u32> {
        self.words
            .iter()
            .flat_map(|&w| [w as u32, (w >> 32) as u32])
            .take(self.len().div_ceil(32))
            .collect()
    }

    /// Set every voxel that is set in `other` (same grid).
    pub fn or_with(&mut self, other: &VoxelMask) {
        assert_eq!(self.n, other.n, "masks of different grids");
        self.words
            .iter_mut()
            .zip(&other.words)
            .for_each(|(a, b)| *a |= b);
    }

    /// Clear every voxel that is not set in `other` (same grid).
    pub fn and_with(&mut self, other: &VoxelMask) {
        assert_eq!(self.n, other.n, "masks of different grids");
        self.words
            .iter_mut()
            .zip(&other.words)
            .for_each(|(a, b)| *a &= b);
    }

    /// Clear every voxel that is set in `other` (same grid).
    pub fn and_not(&mut self, other: &VoxelMask) {
        assert_eq!(self.n, other.n, "masks of different grids");
        self.words
            .iter_mut()
            .zip(&other.words)
            .for_each(|(a, b)| *a &= !b);
    }

    /// Every voxel flipped.
    pub fn complement(&self) -> VoxelMask {
        let mut m = VoxelMask {
            n: self.n,
            words: self.words.iter().map(|w| !w).collect(),
        };
        m.clear_tail();
        m
    }

    fn clear_tail(&mut self) {
        let len = self.len();
        if !len.is_multiple_of(64) {
            if let Some(last) = self.words.last_mut() {
                *last &= (1u64 << (len % 64)) - 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bits_follow_the_grid_order() {
        let n = [5, 3, 7];
        let m = VoxelMask::from_fn(n, |i, j, k| (i + 2 * j + 3 * k) % 4 == 0);
        let mut want = 0;
        for k in 0..7 {
            for j in 0..3 {
                for i in 0..5 {
                    let on = (i + 2 * j + 3 * k) % 4 == 0;
                    assert_eq!(m.get3(i, j, k), on);
                    assert_eq!(m.get((k * 3 + j) * 5 + i), on);
                    want += on as usize;
                }
            }
        }
        assert_eq!(m.count(), want);
        let ones: Vec<usize> = m.ones().collect();
        assert_eq!(ones.len(), want);
        assert!(ones.windows(2).all(|w| w[0] < w[1]));
        assert!(ones.iter().all(|&i| m.get(i)));
        let u = m.words_u32();
        assert_eq!(u.len(), 105usize.div_ceil(32));
        for idx in 0..105 {
            assert_eq!((u[idx / 32] >> (idx % 32)) & 1 == 1, m.get(idx), "{idx}");
        }
    }

    #[test]
    fn set_algebra_keeps_the_tail_clear() {
        let n = [10, 1, 7];
        let full = VoxelMask::full(n);
        assert_eq!(full.count(), 70);
        assert!(VoxelMask::empty(n).none());
        let a = VoxelMask::from_fn(n, |i, _, _| i < 3);
        assert_eq!(a.complement().count(), 49);
        let mut b = a.clone();
        b.and_not(&VoxelMask::from_fn(n, |_, _, k| k == 0));
        assert_eq!(b.count(), 18);
        b.or_with(&VoxelMask::from_fn(n, |i, _, k| i == 9 && k == 6));
        assert_eq!(b.count(), 19);
        b.and_with(&VoxelMask::from_fn(n, |_, _, k| k >= 6));
        assert_eq!(b.count(), 4);
        let mut c = VoxelMask::empty(n);
        c.set(69, true);
        c.set(3, true);
        c.set(3, false);
        assert_eq!(c.ones().collect::<Vec<_>>(), vec![69]);
    }
}
