//! Hole filling: boundary loops closed with a fair triangulation.

use super::RepairReport;
use crate::mesh::Mesh;
use crate::tolerance::Tolerances;

/// Fills every boundary loop of `mesh`. (Being written: returns the mesh as is.)
pub fn fill_holes(mesh: &Mesh, _tol: &Tolerances) -> (Mesh, RepairReport) {
    (mesh.clone(), RepairReport::default())
}
