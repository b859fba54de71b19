//! A part's mesh as the GPU draws it: three f32 corners per triangle with crease-aware
//! normals (smooth across gentle bends, sharp at cut edges), built off the UI thread.

use glam::{DVec3, Vec3};

use screwsplit_core::Mesh;

/// Faces meeting at more than this angle get a sharp edge, degrees.
pub const CREASE_DEG: f64 = 40.0;

/// Unindexed triangle corners and their normals, model coordinates (mm).
#[derive(Debug, Default)]
pub struct RenderMesh {
    /// Corner positions, three per triangle.
    pub positions: Vec<Vec3>,
    /// Corner normals, unit length.
    pub normals: Vec<Vec3>,
}

impl RenderMesh {
    /// Builds the render data of `mesh` (any triangle soup; degenerate faces get any normal).
    pub fn new(mesh: &Mesh) -> RenderMesh {
        let nv = mesh.positions.len();
        let face_n: Vec<DVec3> = mesh
            .triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
                (b - a).cross(c - a)
            })
            .collect();
        // Vertex → incident faces (CSR).
        let mut start = vec![0usize; nv + 1];
        for t in &mesh.triangles {
            for &v in t {
                start[v as usize + 1] += 1;
            }
        }
        for i in 0..nv {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut faces = vec![0u32; start[nv]];
        for (f, t) in mesh.triangles.iter().enumerate() {
            for &v in t {
                faces[fill[v as usize]] = f as u32;
                fill[v as usize] += 1;
            }
        }
        let cos_crease = CREASE_DEG.to_radians().cos();
        let mut positions = Vec::with_capacity(mesh.triangles.len() * 3);
        let mut normals = Vec::with_capacity(mesh.triangles.len() * 3);
        for (f, t) in mesh.triangles.iter().enumerate() {
            let nf = face_n[f].normalize_or_zero();
            for &v in t {
                let v = v as usize;
                let mut n = DVec3::ZERO;
                for &g in &faces[start[v]..start[v + 1]] {
                    let ng = face_n[g as usize];
                    if ng.normalize_or_zero().dot(nf) >= cos_crease {
                        n += ng;
                    }
                }
                let n = if n.length_squared() > 0.0 {
                    n.normalize()
                } else {
                    nf
                };
                positions.push(mesh.positions[v].as_vec3());
                normals.push(n.as_vec3());
            }
        }
        RenderMesh { positions, normals }
    }
}
