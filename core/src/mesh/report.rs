//! The mesh report (what `screwsplit info` prints) and the "is this a cuttable solid" check.

use serde::{Deserialize, Serialize};

use super::bvh::Bvh;
use super::Mesh;
use crate::error::{Error, Result};
use crate::geom::Aabb;
use crate::tolerance::Tolerances;

/// Counts and measures of a mesh, and what is wrong with it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MeshReport {
    /// Number of triangles.
    pub triangles: usize,
    /// Number of vertices used by triangles.
    pub vertices: usize,
    /// Connected components (by shared vertices).
    pub components: usize,
    /// Edges with exactly one face.
    pub boundary_edges: usize,
    /// Edges with more than two faces.
    pub non_manifold_edges: usize,
    /// Edges whose two faces traverse it in the same direction.
    pub inconsistent_edges: usize,
    /// Faces with a repeated vertex or (near) zero area.
    pub degenerate_faces: usize,
    /// Genus (from the Euler characteristic), when the mesh is a closed 2-manifold.
    pub genus: Option<i64>,
    /// Signed volume, mm³ (positive for outward normals).
    pub signed_volume_mm3: f64,
    /// Bounding box, mm.
    pub bbox_mm: Aabb,
    /// Number of self-intersecting triangle pairs found (capped at `SELF_X_LIMIT`).
    pub self_intersecting_pairs: usize,
    /// Up to five offending edges `[a, b]` (vertex indices), boundary or non-manifold first.
    pub first_bad_edges: Vec<[u32; 2]>,
}

/// The self-intersection scan stops after this many pairs.
pub const SELF_X_LIMIT: usize = 1000;

impl MeshReport {
    /// Analyses `mesh`. `check_self_intersections` runs the BVH scan (O(n log n)).
    pub fn of(mesh: &Mesh, check_self_intersections: bool, tol: &Tolerances) -> MeshReport {
        MeshReport::scanned(mesh, check_self_intersections, tol).0
    }

    /// [`MeshReport::of`] with the self-intersection scan, also handing back the pairs it
    /// found (triangle indices into `mesh`, at most [`SELF_X_LIMIT`]: the list is complete
    /// when shorter).
    pub fn with_pairs(mesh: &Mesh, tol: &Tolerances) -> (MeshReport, Vec<(usize, usize)>) {
        MeshReport::scanned(mesh, true, tol)
    }

    /// The report and pairs of `after`, a mesh made from `before` by a change, given
    /// `before`'s report and pairs ([`MeshReport::with_pairs`]): `before`'s own where
    /// nothing changed; otherwise the self-intersection scan of only what changed
    /// ([`Bvh::self_intersections_after_change`]: the same pairs as a whole scan below
    /// [`SELF_X_LIMIT`], the same count at it). With `origin`, the triangle of `before`
    /// each triangle of `after` was made from, the old triangles are found from it.
    pub fn after_change(
        before: &Mesh,
        before_report: &MeshReport,
        before_pairs: &[(usize, usize)],
        after: &Mesh,
        origin: Option<&[u32]>,
        tol: &Tolerances,
    ) -> (MeshReport, Vec<(usize, usize)>) {
        if after == before {
            return (before_report.clone(), before_pairs.to_vec());
        }
        let (mut report, pairs) = rayon::join(
            || MeshReport::of(after, false, tol),
            || {
                Bvh::self_intersections_after_change(
                    before,
                    before_pairs,
                    after,
                    origin,
                    SELF_X_LIMIT,
                )
            },
        );
        report.self_intersecting_pairs = pairs.len();
        (report, pairs)
    }

    fn scanned(
        mesh: &Mesh,
        check_self_intersections: bool,
        tol: &Tolerances,
    ) -> (MeshReport, Vec<(usize, usize)>) {
        use rayon::prelude::*;
        // The independent passes run side by side on every core.
        let scan = || match check_self_intersections {
            true => Bvh::self_intersections(mesh, SELF_X_LIMIT),
            false => Vec::new(),
        };
        let ((topo, components), pairs) = rayon::join(
            || rayon::join(|| EdgeStats::of(mesh), || components(mesh)),
            scan,
        );
        let bbox = mesh.bbox();
        let diag = bbox.diagonal();
        let area_tol = tol.degenerate_area_rel * diag * diag;
        let degenerate_faces = (0..mesh.triangles.len())
            .into_par_iter()
            .with_min_len(1 << 14)
            .filter(|&t| {
                let tri = mesh.triangles[t];
                if tri[0] == tri[1] || tri[1] == tri[2] || tri[0] == tri[2] {
                    return true;
                }
                let [a, b, c] = mesh.corners(t);
                0.5 * (b - a).cross(c - a).length() <= area_tol
            })
            .count();
        let closed = topo.boundary == 0 && topo.non_manifold == 0 && topo.inconsistent == 0;
        let genus = closed.then(|| {
            let chi = topo.vertices as i64 - topo.edges as i64 + mesh.triangles.len() as i64;
            (2 * components as i64 - chi) / 2
        });
        let report = MeshReport {
            triangles: mesh.triangles.len(),
            vertices: topo.vertices,
            components,
            boundary_edges: topo.boundary,
            non_manifold_edges: topo.non_manifold,
            inconsistent_edges: topo.inconsistent,
            degenerate_faces,
            genus,
            signed_volume_mm3: mesh.signed_volume(),
            bbox_mm: bbox,
            self_intersecting_pairs: pairs.len(),
            first_bad_edges: topo.first_bad,
        };
        (report, pairs)
    }

    /// True when the mesh is a closed, consistently oriented 2-manifold.
    pub fn is_closed_manifold(&self) -> bool {
        self.boundary_edges == 0 && self.non_manifold_edges == 0 && self.inconsistent_edges == 0
    }

    /// Ok when the mesh can be cut: closed, oriented, outward (positive volume).
    /// Otherwise a one-line error naming what is wrong, how much, and where.
    pub fn require_solid(&self) -> Result<()> {
        let edges = || {
            self.first_bad_edges
                .iter()
                .map(|e| format!("{}-{}", e[0], e[1]))
                .collect::<Vec<_>>()
                .join(", ")
        };
        if self.boundary_edges > 0 {
            return Err(Error::BadMesh(format!(
                "it is open: {} boundary edges (first: {})",
                self.boundary_edges,
                edges()
            )));
        }
        if self.non_manifold_edges > 0 {
            return Err(Error::BadMesh(format!(
                "{} edges have more than two faces (first: {})",
                self.non_manifold_edges,
                edges()
            )));
        }
        if self.inconsistent_edges > 0 {
            return Err(Error::BadMesh(format!(
                "{} edges join faces of opposite orientation (first: {})",
                self.inconsistent_edges,
                edges()
            )));
        }
        if self.signed_volume_mm3 <= 0.0 {
            return Err(Error::BadMesh(format!(
                "its volume is {:.3} mm³, so it is flat or inside out",
                self.signed_volume_mm3
            )));
        }
        Ok(())
    }

    /// Warnings worth showing for a mesh that can still be cut.
    pub fn warnings(&self) -> Vec<String> {
        let mut w = Vec::new();
        if self.degenerate_faces > 0 {
            w.push(format!("{} degenerate faces", self.degenerate_faces));
        }
        if self.components > 1 {
            w.push(format!("{} separate shells", self.components));
        }
        w
    }
}

struct EdgeStats {
    vertices: usize,
    edges: usize,
    boundary: usize,
    non_manifold: usize,
    inconsistent: usize,
    first_bad: Vec<[u32; 2]>,
}

impl EdgeStats {
    fn of(mesh: &Mesh) -> EdgeStats {
        // (min, max, forward?) per half-edge, sorted: deterministic and cache-friendly.
        let mut he: Vec<(u32, u32, bool)> = Vec::with_capacity(mesh.triangles.len() * 3);
        let mut used = vec![false; mesh.positions.len()];
        for t in &mesh.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                if let Some(u) = used.get_mut(a as usize) {
                    *u = true;
                }
                if a != b {
                    he.push((a.min(b), a.max(b), a < b));
                }
            }
        }
        super::sort_by_vertex(&mut he, mesh.positions.len(), |e| e.0);
        let mut s = EdgeStats {
            vertices: used.iter().filter(|&&u| u).count(),
            edges: 0,
            boundary: 0,
            non_manifold: 0,
            inconsistent: 0,
            first_bad: Vec::new(),
        };
        let mut inconsistent_edges = Vec::new();
        let mut i = 0;
        while i < he.len() {
            let mut j = i;
            while j < he.len() && he[j].0 == he[i].0 && he[j].1 == he[i].1 {
                j += 1;
            }
            s.edges += 1;
            let e = [he[i].0, he[i].1];
            match j - i {
                1 => {
                    s.boundary += 1;
                    if s.first_bad.len() < 5 {
                        s.first_bad.push(e);
                    }
                }
                2 => {
                    if he[i].2 == he[i + 1].2 {
                        s.inconsistent += 1;
                        if inconsistent_edges.len() < 5 {
                            inconsistent_edges.push(e);
                        }
                    }
                }
                _ => {
                    s.non_manifold += 1;
                    if s.first_bad.len() < 5 {
                        s.first_bad.push(e);
                    }
                }
            }
            i = j;
        }
        for e in inconsistent_edges {
            if s.first_bad.len() < 5 {
                s.first_bad.push(e);
            }
        }
        s
    }
}

/// Number of connected components, where triangles sharing a vertex are connected.
pub fn components(mesh: &Mesh) -> usize {
    let mut parent: Vec<u32> = (0..mesh.positions.len() as u32).collect();
    fn find(p: &mut [u32], mut x: u32) -> u32 {
        while p[x as usize] != x {
            p[x as usize] = p[p[x as usize] as usize];
            x = p[x as usize];
        }
        x
    }
    let mut used = vec![false; mesh.positions.len()];
    for t in &mesh.triangles {
        if t.iter().any(|&i| i as usize >= parent.len()) {
            continue;
        }
        for &i in t {
            used[i as usize] = true;
        }
        let a = find(&mut parent, t[0]);
        for &i in &t[1..] {
            let b = find(&mut parent, i);
            if a != b {
                parent[b as usize] = a;
            }
        }
    }
    (0..mesh.positions.len() as u32)
        .filter(|&v| used[v as usize] && find(&mut parent, v) == v)
        .count()
}
