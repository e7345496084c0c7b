//! How the field is split into chunk buffers of whole z-slabs, so that a grid
//! larger than the adapter's largest storage binding still fits (see
//! [`super::source`] for how kernels address the chunks).

use crate::error::Error;
use crate::model::grid::Grid;

/// How the field is split into chunk buffers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ChunkPlan {
    /// Number of chunk buffers (bindings).
    pub chunks: usize,
    /// Voxels per chunk (a whole number of z-slabs; the last chunk may be shorter).
    pub chunk_len: u64,
}

impl ChunkPlan {
    /// The split of `grid` into bindings of at most `max_binding` bytes, refused
    /// when it needs more than `max_chunks` bindings or a z-slab is too large.
    pub fn new(grid: &Grid, max_binding: u64, max_chunks: usize) -> Result<ChunkPlan, Error> {
        let slab = (grid.n[0] * grid.n[1]) as u64;
        let total = grid.len() as u64;
        let gib = |b: u64| b as f64 / (1u64 << 30) as f64;
        if slab * 4 > max_binding {
            return Err(Error::Gpu(format!(
                "one z-slab of the field ({}×{} f32 = {} bytes) exceeds the adapter's largest \
                 storage binding ({max_binding} bytes)",
                grid.n[0],
                grid.n[1],
                slab * 4
            )));
        }
        let slabs = (max_binding / (slab * 4)).min(grid.n[2] as u64).max(1);
        let chunk_len = slabs * slab;
        let chunks = total.div_ceil(chunk_len) as usize;
        if chunks > max_chunks {
            return Err(Error::Gpu(format!(
                "the field ({}×{}×{} f32 = {:.2} GiB) needs {chunks} storage bindings of at most \
                 {max_binding} bytes, the adapter allows {max_chunks}",
                grid.n[0],
                grid.n[1],
                grid.n[2],
                gib(total * 4)
            )));
        }
        Ok(ChunkPlan { chunks, chunk_len })
    }

    /// Voxels in chunk `c` of a field of `total` voxels.
    pub(super) fn len_of(&self, c: usize, total: u64) -> u64 {
        (total - c as u64 * self.chunk_len).min(self.chunk_len)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chunk_plan_splits_by_slabs_and_refuses() {
        let g = Grid {
            min: [0.0; 3],
            h: 1.0,
            n: [10, 10, 10],
        };
        let p = ChunkPlan::new(&g, 4 * 100 * 3, 8).unwrap();
        assert_eq!(
            p,
            ChunkPlan {
                chunks: 4,
                chunk_len: 300
            }
        );
        assert_eq!(p.len_of(3, 1000), 100);
        let one = ChunkPlan::new(&g, 1 << 20, 8).unwrap();
        assert_eq!(
            one,
            ChunkPlan {
                chunks: 1,
                chunk_len: 1000
            }
        );
        let e = ChunkPlan::new(&g, 4 * 100 * 3, 3).unwrap_err().to_string();
        assert!(
            e.contains("needs 4 storage bindings") && e.contains("allows 3"),
            "{e}"
        );
        let e = ChunkPlan::new(&g, 399, 8).unwrap_err().to_string();
        assert!(e.contains("400 bytes"), "{e}");
    }
}
