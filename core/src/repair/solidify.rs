//! Solidify: the iso-surface at 1/2 of the mesh's generalized winding number.

use super::RepairReport;
use crate::error::Result;
use crate::mesh::Mesh;

/// Replaces `mesh` by a closed solid at `voxels` along the longest side. (Being written:
/// returns the mesh as is.)
pub fn solidify(mesh: &Mesh, _voxels: usize) -> Result<(Mesh, RepairReport)> {
    Ok((mesh.clone(), RepairReport::default()))
}
