//! Signed distance to a closed mesh with angle-weighted pseudonormals (Bærentzen & Aanæs
//! 2005, the sign rule of the paper's Eq. 2), and sampling it on a voxel grid in any frame.
//!
//! The sign at a query point `c` with closest surface point `p` is the sign of
//! `n_A · (c − p)`, where `n_A` is the face normal when `p` is inside a face, the sum of
//! the two face normals for an edge, and the angle-weighted sum of the incident face
//! normals for a vertex. That rule is exact for a closed, oriented manifold, which is what
//! the pipeline cuts.

use std::collections::HashMap;

use glam::{DMat3, DVec3};
use rayon::prelude::*;

use crate::mesh::bvh::{Bvh, Feature};
use crate::mesh::Mesh;

/// Signed distance queries on one closed, oriented mesh: negative inside, positive outside,
/// in mm.
#[derive(Clone, Debug)]
pub struct SignedDistance<'a> {
    mesh: &'a Mesh,
    bvh: Bvh,
    face_n: Vec<DVec3>,
    vert_n: Vec<DVec3>,
    /// Per triangle, per edge `i` (corners `i`, `i+1`): the sum of the two face normals.
    edge_n: Vec<[DVec3; 3]>,
}

impl<'a> SignedDistance<'a> {
    /// Builds the BVH and the pseudonormals of `mesh` (closed and oriented; a boundary edge
    /// just uses its one face's normal).
    pub fn new(mesh: &'a Mesh) -> SignedDistance<'a> {
        let face_n: Vec<DVec3> = (0..mesh.triangles.len())
            .map(|t| {
                let [a, b, c] = mesh.corners(t);
                (b - a).cross(c - a).normalize_or_zero()
            })
            .collect();
        let mut vert_n = vec![DVec3::ZERO; mesh.positions.len()];
        let mut edges: HashMap<(u32, u32), DVec3> =
            HashMap::with_capacity(mesh.triangles.len() * 2);
        for (t, tri) in mesh.triangles.iter().enumerate() {
            let p = mesh.corners(t);
            for i in 0..3 {
                let e1 = p[(i + 1) % 3] - p[i];
                let e2 = p[(i + 2) % 3] - p[i];
                let angle = e1.angle_between(e2);
                if angle.is_finite() {
                    vert_n[tri[i] as usize] += face_n[t] * angle;
                }
                let (a, b) = (tri[i], tri[(i + 1) % 3]);
                *edges.entry((a.min(b), a.max(b))).or_insert(DVec3::ZERO) += face_n[t];
            }
        }
        let edge_n = mesh
            .triangles
            .iter()
            .map(|tri| {
                std::array::from_fn(|i| {
                    let (a, b) = (tri[i], tri[(i + 1) % 3]);
                    edges
                        .get(&(a.min(b), a.max(b)))
                        .copied()
                        .unwrap_or(DVec3::ZERO)
                })
            })
            .collect();
        SignedDistance {
            mesh,
            bvh: Bvh::build(mesh),
            face_n,
            vert_n,
            edge_n,
        }
    }

    /// The mesh queried.
    pub fn mesh(&self) -> &Mesh {
        self.mesh
    }

    /// The BVH over the mesh.
    pub fn bvh(&self) -> &Bvh {
        &self.bvh
    }

    /// Signed distance of `p`, mm (negative inside). `f64::INFINITY` for an empty mesh.
    pub fn distance(&self, p: DVec3) -> f64 {
        self.distance_within(p, f64::INFINITY)
            .unwrap_or(f64::INFINITY)
    }

    /// Signed distance of `p` when the surface is within `max_mm` of it, else `None`.
    pub fn distance_within(&self, p: DVec3, max_mm: f64) -> Option<f64> {
        let c = self.bvh.closest_point(self.mesh, p, max_mm)?;
        let tri = self.mesh.triangles[c.triangle];
        let n = match c.feature {
            Feature::Face => self.face_n[c.triangle],
            Feature::Edge(i) => self.edge_n[c.triangle][i as usize],
            Feature::Vertex(i) => self.vert_n[tri[i as usize] as usize],
        };
        let s = n.dot(p - c.point);
        Some(if s < 0.0 {
            -c.distance_mm
        } else {
            c.distance_mm
        })
    }
}

/// A regular grid of sample points (voxel corners) in a rotated frame.
///
/// Corner `(i, j, k)` sits at `origin_mm + axes · (min_local_mm + h_mm·(i, j, k))`, where
/// the columns of `axes` are the frame's unit x, y, z axes in world coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridFrame {
    /// The frame's origin in world coordinates, mm.
    pub origin_mm: DVec3,
    /// Columns: the frame's x, y, z axes (orthonormal, right-handed).
    pub axes: DMat3,
    /// Local coordinates of corner (0, 0, 0), mm.
    pub min_local_mm: DVec3,
    /// Edge length of a voxel, mm (> 0).
    pub h_mm: f64,
    /// Corner counts along x, y, z (each ≥ 2).
    pub corners: [usize; 3],
}

impl GridFrame {
    /// Local coordinates of corner `(i, j, k)`, mm.
    pub fn local(&self, i: usize, j: usize, k: usize) -> DVec3 {
        self.min_local_mm + DVec3::new(i as f64, j as f64, k as f64) * self.h_mm
    }
    /// World position of corner `(i, j, k)`, mm.
    pub fn world(&self, i: usize, j: usize, k: usize) -> DVec3 {
        self.origin_mm + self.axes * self.local(i, j, k)
    }
    /// Local coordinates of the world point `p`, mm.
    pub fn to_local(&self, p: DVec3) -> DVec3 {
        self.axes.transpose() * (p - self.origin_mm)
    }
    /// Linear index of corner `(i, j, k)` (x fastest).
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.corners[0] * (j + self.corners[1] * k)
    }
    /// Number of corners.
    pub fn len(&self) -> usize {
        self.corners.iter().product()
    }
    /// True when the grid has no corners.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Samples the signed distance at every corner of `grid`, clamped to `±band_mm`
/// (`band_mm > 0`). Far from the surface one query answers a run of corners along x: a
/// corner at distance `d` has no surface within `|d|`, so the next
/// `⌊(|d| − band)/h⌋` corners share its sign and are at least `band` away. Rows run on
/// all cores.
pub fn sample_grid(sdf: &SignedDistance, grid: &GridFrame, band_mm: f64) -> Vec<f64> {
    let [nx, ny, nz] = grid.corners;
    let mut values = vec![0.0; grid.len()];
    values
        .par_chunks_mut(nx.max(1))
        .enumerate()
        .for_each(|(row, out)| {
            let j = row % ny.max(1);
            let k = row / ny.max(1);
            if k >= nz {
                return;
            }
            let mut i = 0;
            while i < nx {
                let d = sdf.distance(grid.world(i, j, k));
                let clamped = d.clamp(-band_mm, band_mm);
                out[i] = clamped;
                let skip = ((d.abs() - band_mm) / grid.h_mm).floor();
                let skip = if skip.is_finite() && skip > 0.0 {
                    (skip as usize).min(nx - i - 1)
                } else {
                    0
                };
                let fill = band_mm.copysign(d);
                for v in &mut out[i + 1..i + 1 + skip] {
                    *v = fill;
                }
                i += skip + 1;
            }
        });
    values
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube(s: f64) -> Mesh {
        let p = [
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(s, 0.0, 0.0),
            DVec3::new(s, s, 0.0),
            DVec3::new(0.0, s, 0.0),
            DVec3::new(0.0, 0.0, s),
            DVec3::new(s, 0.0, s),
            DVec3::new(s, s, s),
            DVec3::new(0.0, s, s),
        ];
        let t = vec![
            [0, 2, 1],
            [0, 3, 2],
            [4, 5, 6],
            [4, 6, 7],
            [0, 1, 5],
            [0, 5, 4],
            [1, 2, 6],
            [1, 6, 5],
            [2, 3, 7],
            [2, 7, 6],
            [3, 0, 4],
            [3, 4, 7],
        ];
        Mesh::new(p.to_vec(), t)
    }

    #[test]
    fn cube_distances_and_signs_at_faces_edges_and_corners() {
        let m = cube(10.0);
        let sdf = SignedDistance::new(&m);
        assert!((sdf.distance(DVec3::splat(5.0)) + 5.0).abs() < 1e-12);
        assert!((sdf.distance(DVec3::new(5.0, 5.0, 12.0)) - 2.0).abs() < 1e-12);
        // Nearest to an edge and to a corner from outside: positive, Euclidean.
        let e = sdf.distance(DVec3::new(12.0, 5.0, 12.0));
        assert!((e - 8f64.sqrt()).abs() < 1e-12, "{e}");
        let c = sdf.distance(DVec3::new(-1.0, -1.0, -1.0));
        assert!((c - 3f64.sqrt()).abs() < 1e-12, "{c}");
        // Just inside near an edge and near a corner: negative.
        assert!(sdf.distance(DVec3::new(9.9, 5.0, 9.9)) < 0.0);
        assert!(sdf.distance(DVec3::new(0.1, 0.1, 0.1)) < 0.0);
    }

    #[test]
    fn grid_sampling_with_skips_matches_direct_queries_inside_the_band() {
        let m = cube(10.0);
        let sdf = SignedDistance::new(&m);
        let grid = GridFrame {
            origin_mm: DVec3::ZERO,
            axes: DMat3::IDENTITY,
            min_local_mm: DVec3::splat(-20.0),
            h_mm: 0.7,
            corners: [72, 9, 7],
        };
        let v = sample_grid(&sdf, &grid, 2.0);
        for k in 0..7 {
            for j in 0..9 {
                for i in 0..72 {
                    let d = sdf.distance(grid.world(i, j, k));
                    let got = v[grid.index(i, j, k)];
                    assert_eq!(got.signum(), d.signum());
                    assert!((got - d.clamp(-2.0, 2.0)).abs() < 1e-12, "{got} vs {d}");
                }
            }
        }
    }
}
