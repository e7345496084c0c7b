//! What obstacles and a region of interest change in a coverage field
//! (docs/model.md §11): which voxels are solid, and which carry error.
//!
//! The scene layer builds a [`Clutter`] from `[[obstacles]]` and
//! `[coverage] region`; the field backends take it at set-up. A scene
//! without either has no `Clutter` at all, and every backend then runs its
//! obstacle-free path unchanged, bit for bit.

use super::voxel_mask::VoxelMask;

/// The solid voxels and the voxels that carry error, on one grid.
///
/// Invariants (checked by [`Clutter::new`]): both masks are of the same
/// grid, and no solid voxel is active.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Clutter {
    solid: VoxelMask,
    active: VoxelMask,
}

impl Clutter {
    /// `solid`: the voxels whose centres lie inside or on an obstacle; they
    /// block every camera's line of sight (`model::visibility`) and never
    /// gain coverage. `active`: the voxels that carry error, the coverable
    /// voxels of the region of interest; every other voxel counts as covered
    /// in `E`, `Ĉ_j`, `ê`, `a0..a5` and eq. 32. `None` when the masks are of
    /// different grids or a solid voxel is active.
    pub fn new(solid: VoxelMask, active: VoxelMask) -> Option<Clutter> {
        if solid.n() != active.n() {
            return None;
        }
        let mut both = solid.clone();
        both.and_with(&active);
        if !both.none() {
            return None;
        }
        Some(Clutter { solid, active })
    }

    /// The solid voxels.
    pub fn solid(&self) -> &VoxelMask {
        &self.solid
    }

    /// The voxels that carry error.
    pub fn active(&self) -> &VoxelMask {
        &self.active
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solid_voxels_cannot_be_active() {
        let n = [4, 4, 4];
        let solid = VoxelMask::from_fn(n, |i, _, _| i == 0);
        let active = solid.complement();
        let c = Clutter::new(solid.clone(), active.clone()).expect("disjoint");
        assert_eq!(c.solid().count() + c.active().count(), 64);
        assert!(Clutter::new(solid.clone(), VoxelMask::full(n)).is_none());
        assert!(Clutter::new(solid, VoxelMask::empty([4, 4, 5])).is_none());
    }
}
