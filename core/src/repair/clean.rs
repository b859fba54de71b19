//! The lossless repairs: merge, drop degenerate and duplicate faces, split non-manifold
//! edges and vertices, orient shells, drop tiny and inner shells.

use super::RepairReport;
use crate::mesh::Mesh;
use crate::tolerance::Tolerances;

/// Cleans `mesh` without changing its shape. (Being written: returns the mesh as is.)
pub fn clean(mesh: &Mesh, _tol: &Tolerances) -> (Mesh, RepairReport) {
    (mesh.clone(), RepairReport::default())
}
