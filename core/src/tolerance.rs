//! Every geometric tolerance of the pipeline, in one place.
//!
//! Tolerances are relative to the model's size where that makes sense: a mesh of a 300 mm
//! bear and one of a 3 mm bead use the same code. Functions that need a tolerance take a
//! [`Tolerances`] (or use `Tolerances::default()`), never a literal epsilon.

use serde::{Deserialize, Serialize};

/// Tolerances for the cut pipeline. All lengths in mm unless the name says `rel`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Tolerances {
    /// Vertices closer than this (relative to the bounding-box diagonal) are welded on load.
    pub weld_rel: f64,
    /// A vertex whose distance to the cutting plane is below this (relative to the
    /// bounding-box diagonal) is taken to lie on the plane. Keeps cuts through vertices
    /// and edges robust.
    pub on_plane_rel: f64,
    /// A triangle whose area is below this times diagonal² counts as degenerate.
    pub degenerate_area_rel: f64,
    /// A part whose volume is below this fraction of its parent's volume is taken as
    /// "the section only touches the model".
    pub min_part_volume_rel: f64,
    /// Pixels across the section's bounding box for the paper's K3M center.
    pub k3m_resolution_px: usize,
    /// Precision of the inscribed-circle search, relative to the section's size.
    pub inscribed_precision_rel: f64,
    /// Repair (`repair::clean`): vertices closer than this times the bounding-box diagonal
    /// are merged, and a face whose height over its longest edge is at most this times the
    /// diagonal is zero-area. Larger than `weld_rel`: it closes the gaps exporters leave
    /// by rounding, still far below any printable feature (1e-7 of a 300 mm model is 30 nm).
    pub repair_merge_rel: f64,
    /// Repair: a closed shell whose |volume| is at most this times diagonal³ is too small
    /// to print and is dropped (1e-12: a cube of 1e-4 of the diagonal on a side).
    pub repair_tiny_shell_rel: f64,
}

impl Default for Tolerances {
    fn default() -> Self {
        Self {
            weld_rel: 1e-9,
            on_plane_rel: 1e-10,
            degenerate_area_rel: 1e-18,
            min_part_volume_rel: 1e-9,
            k3m_resolution_px: 256,
            inscribed_precision_rel: 1e-4,
            repair_merge_rel: 1e-7,
            repair_tiny_shell_rel: 1e-12,
        }
    }
}

/// The connector (`construct`, `wall`): a corner within this times the part's diagonal
/// of the cut plane lies on the cut face (3 nm on a 300 mm part; above the cut's own
/// on-plane snapping, `on_plane_rel` of the whole model's diagonal, for parts down to a
/// hundredth of the model).
pub const CUT_FACE_REL: f64 = 1e-8;

/// The local self-intersection repair (`repair::local`): a slab's plane is kept at least
/// this times the bounding-box diagonal from every vertex (30 nm on a 300 mm model), so
/// no piece of a clipped triangle is a sliver thinner than that.
pub const SLAB_PLANE_CLEAR_REL: f64 = 1e-7;

/// A direction whose length is within this of 1 is already a unit vector and is kept as
/// it is (normalizing it again could move its last bit: see `geom::unit_once`).
pub const UNIT_LENGTH_SLACK: f64 = 4.0 * f64::EPSILON;

/// For the sampling stages (voxel fields, collision lines, marching tetrahedra): lengths
/// below this times the geometry's size count as zero (an overlap that short is a
/// contact, a vertex that close to a plane lies on it, an iso-value that close is
/// nudged off the corner).
pub const SAMPLE_REL: f64 = 1e-9;

/// The swept-volume check reports a collision only when I holds more than this many
/// voxels' volume (less is the rounding of the iso-surface at a contact).
pub const MIN_COLLISION_VOXELS: f64 = 1e-3;

/// Solidify: every grid corner's value is kept at least this times the voxel size away
/// from the iso-level (on its own side), so marching-tetrahedra vertices stay that far
/// from grid corners, no two of them coincide, and welding at [`SAMPLE_REL`] times the
/// voxel size merges only exact duplicates (no output triangle collapses).
pub const SOLIDIFY_OFFSET_REL: f64 = 1e-6;
