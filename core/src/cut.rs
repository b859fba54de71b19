//! Stage 3, the exact cut (SPEC §2.6): split only the triangles the chosen region's loops
//! cross, cap the region on both sides, and flood the surface from the positive side of the
//! contour to find M1.
//!
//! Preconditions: `mesh` is a closed, consistently oriented 2-manifold and `contour` was
//! computed from it. Guarantees: both outputs are closed and oriented (checked in debug
//! builds and in tests), every triangle away from the contour is copied with bit-identical
//! coordinates, and vol(M1) + vol(M2) = vol(M) up to rounding.

use std::collections::BTreeMap;

use rustc_hash::{FxHashMap as HashMap, FxHashSet as HashSet};

use glam::DVec3;
use spade::{ConstrainedDelaunayTriangulation, Point2, Triangulation};

use rayon::prelude::*;

use crate::contour::{Contour, Node};
use crate::error::{Error, Result};
use crate::mesh::Mesh;

/// The two sides of one exact cut.
#[derive(Clone, Debug)]
pub struct CutPieces {
    /// The cut-off piece on the +normal side, closed.
    pub m1: Mesh,
    /// The remainder, closed.
    pub m2: Mesh,
    /// Triangles of the cap (in `m2`'s orientation: normal = +n), as 3D triangles, for
    /// display and for the area of the cut face.
    pub cap_area_mm2: f64,
    /// Number of cap triangles on each side.
    pub cap_triangles: usize,
    /// A point on the cut face's boundary (a contour vertex), mm: used to find which part
    /// later holds this face.
    pub face_probe_mm: DVec3,
}

/// Cuts `mesh` along region `region` of `contour`.
pub fn exact_cut(mesh: &Mesh, contour: &Contour, region: usize) -> Result<CutPieces> {
    let heights = &contour.heights;
    let pos = |v: u32| heights[v as usize] >= 0.0;
    // 1. Output vertex ids for loop nodes.
    let mut positions = mesh.positions.clone();
    let mut node_vertex: HashMap<Node, u32> = HashMap::default();
    let mut cut_tris: Vec<u32> = Vec::new();
    let mut contour_edges: HashSet<(u32, u32)> = HashSet::default();
    let mut seeds: Vec<(u32, u32)> = Vec::new();
    let region_loops: Vec<_> = contour.region_loops(region).collect();
    for lp in &region_loops {
        for (k, &node) in lp.nodes.iter().enumerate() {
            if let std::collections::hash_map::Entry::Vacant(e) = node_vertex.entry(node) {
                let id = match node {
                    Node::Vertex(v) => v,
                    Node::Edge(..) => {
                        positions.push(lp.points[k]);
                        (positions.len() - 1) as u32
                    }
                };
                e.insert(id);
            }
        }
        cut_tris.extend_from_slice(&lp.triangles);
    }
    for lp in &region_loops {
        let n = lp.nodes.len();
        for k in 0..n {
            let a = node_vertex[&lp.nodes[k]];
            let b = node_vertex[&lp.nodes[(k + 1) % n]];
            contour_edges.insert((a.min(b), a.max(b)));
            seeds.push((a, b));
        }
    }
    let mut crossed = vec![false; mesh.triangles.len()];
    for &t in &cut_tris {
        if let Some(c) = crossed.get_mut(t as usize) {
            *c = true;
        }
    }
    // Vertices on the contour: only edges between two of them can be contour edges.
    let mut on_contour = vec![false; positions.len()];
    for &(a, b) in &contour_edges {
        on_contour[a as usize] = true;
        on_contour[b as usize] = true;
    }
    // 2. Split crossed triangles; keep the rest as they are.
    let node_at = |p: u32, q: u32| -> Result<u32> {
        // p positive, q negative.
        let node = if heights[p as usize] == 0.0 {
            Node::Vertex(p)
        } else {
            Node::Edge(p, q)
        };
        node_vertex.get(&node).copied().ok_or_else(|| {
            Error::Section("internal: a crossed triangle's edge is not on the contour".into())
        })
    };
    let mut tris: Vec<[u32; 3]> = Vec::with_capacity(mesh.triangles.len() + 3 * cut_tris.len());
    // The crossed triangles in order; the runs between them are copied whole.
    let mut crossed_in_order: Vec<usize> = cut_tris
        .iter()
        .map(|&t| t as usize)
        .filter(|&t| t < mesh.triangles.len())
        .collect();
    crossed_in_order.sort_unstable();
    crossed_in_order.dedup();
    let mut from = 0;
    for &t in &crossed_in_order {
        tris.extend_from_slice(&mesh.triangles[from..t]);
        from = t + 1;
        let tri = &mesh.triangles[t];
        let s = [pos(tri[0]), pos(tri[1]), pos(tri[2])];
        // Rotate so the lone vertex comes first.
        let lone = if s[0] != s[1] && s[0] != s[2] {
            0
        } else if s[1] != s[0] && s[1] != s[2] {
            1
        } else {
            2
        };
        let v0 = tri[lone];
        let v1 = tri[(lone + 1) % 3];
        let v2 = tri[(lone + 2) % 3];
        let (x01, x20) = if s[lone] {
            (node_at(v0, v1)?, node_at(v0, v2)?)
        } else {
            (node_at(v1, v0)?, node_at(v2, v0)?)
        };
        for t in [[v0, x01, x20], [x01, v1, v2], [x01, v2, x20]] {
            if t[0] != t[1] && t[1] != t[2] && t[0] != t[2] {
                tris.push(t);
            }
        }
    }
    tris.extend_from_slice(&mesh.triangles[from..]);
    // 3. Flood from the +side of every contour half-edge without crossing the contour,
    // through a vertex → triangles table (two counting passes, no hashing). The table
    // first holds only the triangles with a corner on the plane's positive side (or on
    // the contour): the piece cut off usually lies there, and the rest of the model need
    // not be indexed. Where the flood steps past them (the piece reaches back across the
    // plane through another region), it starts again on the whole table.
    let on_plus = |v: u32| heights.get(v as usize).is_none_or(|&h| h >= 0.0);
    let near: Vec<u32> = (0..tris.len() as u32)
        .into_par_iter()
        .with_min_len(1 << 14)
        .filter(|&t| tris[t as usize].iter().any(|&v| on_plus(v)))
        .collect();
    let flood = |vt: &VertexTriangles| -> Option<Vec<u8>> {
        let mut side = vec![0u8; tris.len()]; // 0 unknown, 1 = M1
        let mut stack: Vec<u32> = Vec::new();
        for &(a, b) in &seeds {
            if let Some(t) = vt.with_half_edge(&tris, a, b) {
                if side[t as usize] == 0 {
                    side[t as usize] = 1;
                    stack.push(t);
                }
            }
        }
        while let Some(t) = stack.pop() {
            let tri = tris[t as usize];
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                if on_contour[a as usize]
                    && on_contour[b as usize]
                    && contour_edges.contains(&(a.min(b), a.max(b)))
                {
                    continue;
                }
                // Every triangle on an edge with an end on the positive side is in the
                // partial table, so it answers as the whole one would; past an edge with
                // both ends below the plane it may not.
                if vt.partial && !on_plus(a) && !on_plus(b) {
                    return None;
                }
                match vt.with_half_edge(&tris, b, a) {
                    Some(u) if side[u as usize] == 0 => {
                        side[u as usize] = 1;
                        stack.push(u);
                    }
                    Some(_) => {}
                    // Not in a partial table: flood the whole one.
                    None if vt.partial => return None,
                    None => {}
                }
            }
        }
        Some(side)
    };
    // The flood, and beside it the cap (which needs only the contour).
    let (flooded, cap) = rayon::join(
        || -> Result<(VertexTriangles, Vec<u8>)> {
            let partial = VertexTriangles::new(positions.len(), &tris, &near, true);
            Ok(match flood(&partial) {
                Some(side) => (partial, side),
                None => {
                    let all: Vec<u32> = (0..tris.len() as u32).collect();
                    let vt = VertexTriangles::new(positions.len(), &tris, &all, false);
                    let side = flood(&vt).ok_or_else(|| {
                        Error::Section("internal: the flood of the whole mesh stopped".into())
                    })?;
                    (vt, side)
                }
            })
        },
        || triangulate_region(contour, region, &node_vertex),
    );
    let ((vt, side), cap) = (flooded?, cap?);
    // The triangle across each contour edge has both its ends on the plane, so it is in
    // a partial table too.
    for &(a, b) in &seeds {
        if let Some(t) = vt.with_half_edge(&tris, b, a) {
            if side[t as usize] == 1 {
                return Err(Error::Section(
                    "this contour does not separate the surface: the piece on the positive side joins the rest elsewhere (a handle or loop); add another section through the other connection first, or move this one".into(),
                ));
            }
        }
    }
    // 4. Caps (triangulated above).
    let cap_area_mm2: f64 = cap
        .iter()
        .map(|t| {
            let (a, b, c) = (
                positions[t[0] as usize],
                positions[t[1] as usize],
                positions[t[2] as usize],
            );
            0.5 * (b - a).cross(c - a).length()
        })
        .sum();
    let n1 = side.iter().filter(|&&s| s == 1).count();
    if n1 == 0 || n1 == tris.len() {
        return Err(Error::Section(
            "the section only touches the model; move it into the model".into(),
        ));
    }
    // Each piece gathered and compacted on its own core.
    let piece = |on_m1: bool| {
        let mut out: Vec<[u32; 3]> =
            Vec::with_capacity(if on_m1 { n1 } else { tris.len() - n1 } + cap.len());
        out.extend(
            tris.iter()
                .zip(&side)
                .filter(|(_, &s)| (s == 1) == on_m1)
                .map(|(t, _)| *t),
        );
        out.extend(cap.iter().map(|c| match on_m1 {
            true => [c[0], c[2], c[1]],
            false => *c,
        }));
        compact(&positions, out)
    };
    let face_probe_mm = region_loops[0].points[0];
    let cap_triangles = cap.len();
    let (m1, m2) = rayon::join(|| piece(true), || piece(false));
    Ok(CutPieces {
        m1,
        m2,
        cap_area_mm2,
        cap_triangles,
        face_probe_mm,
    })
}

/// For every vertex, the triangles among `ids` that use it (compressed rows).
struct VertexTriangles {
    start: Vec<u32>,
    tris: Vec<u32>,
    /// Only some of the triangles are in it: a missing neighbour may be outside it.
    partial: bool,
}

impl VertexTriangles {
    fn new(n_vertices: usize, tris: &[[u32; 3]], ids: &[u32], partial: bool) -> VertexTriangles {
        let mut start = vec![0u32; n_vertices + 1];
        for &i in ids {
            for &v in &tris[i as usize] {
                start[v as usize + 1] += 1;
            }
        }
        for i in 0..n_vertices {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut list = vec![0u32; ids.len() * 3];
        for &i in ids {
            for &v in &tris[i as usize] {
                list[fill[v as usize] as usize] = i;
                fill[v as usize] += 1;
            }
        }
        VertexTriangles {
            start,
            tris: list,
            partial,
        }
    }
    /// The triangle holding the directed edge a → b (a closed, oriented mesh has one).
    fn with_half_edge(&self, tris: &[[u32; 3]], a: u32, b: u32) -> Option<u32> {
        let row = &self.tris[self.start[a as usize] as usize..self.start[a as usize + 1] as usize];
        row.iter().copied().find(|&t| {
            let tri = tris[t as usize];
            (0..3).any(|k| tri[k] == a && tri[(k + 1) % 3] == b)
        })
    }
}

/// A mesh of the used vertices only, in first-use order (deterministic).
pub(crate) fn compact(positions: &[DVec3], tris: Vec<[u32; 3]>) -> Mesh {
    let mut remap = vec![u32::MAX; positions.len()];
    let mut out = Vec::new();
    let mut triangles = tris;
    for t in &mut triangles {
        for i in t.iter_mut() {
            let r = &mut remap[*i as usize];
            if *r == u32::MAX {
                *r = out.len() as u32;
                out.push(positions[*i as usize]);
            }
            *i = *r;
        }
    }
    Mesh {
        positions: out,
        triangles,
    }
}

/// Constrained Delaunay triangulation of region `region` (outer + holes) using exactly the
/// contour's vertices. Triangles are oriented with normal +n.
fn triangulate_region(
    contour: &Contour,
    region: usize,
    node_vertex: &HashMap<Node, u32>,
) -> Result<Vec<[u32; 3]>> {
    let mut cdt: ConstrainedDelaunayTriangulation<Point2<f64>> =
        ConstrainedDelaunayTriangulation::new();
    let mut handle_vertex: BTreeMap<usize, u32> = BTreeMap::new();
    let self_touch = || {
        Error::Section(
            "the cut face's outline touches or crosses itself (the mesh self-intersects or pinches here); move the section slightly".into(),
        )
    };
    for lp in contour.region_loops(region) {
        let mut handles = Vec::with_capacity(lp.nodes.len());
        for (k, node) in lp.nodes.iter().enumerate() {
            let q = lp.points_2d[k];
            let h = cdt
                .insert(Point2::new(q.x, q.y))
                .map_err(|e| Error::Section(format!("cannot triangulate the cut face: {e:?}")))?;
            let v = node_vertex[node];
            if let Some(&old) = handle_vertex.get(&h.index()) {
                if old != v {
                    return Err(self_touch());
                }
            }
            handle_vertex.insert(h.index(), v);
            handles.push(h);
        }
        for k in 0..handles.len() {
            let (a, b) = (handles[k], handles[(k + 1) % handles.len()]);
            if a == b {
                continue;
            }
            if cdt.try_add_constraint(a, b).is_empty() && !cdt.exists_constraint(a, b) {
                return Err(self_touch());
            }
            if !cdt.exists_constraint(a, b) {
                return Err(self_touch());
            }
        }
    }
    let parity = inside_faces(&cdt);
    let mut out = Vec::new();
    for f in cdt.inner_faces() {
        if parity[f.fix().index()] != Some(true) {
            continue;
        }
        // spade's faces are counter-clockwise (exact predicates): normal +n.
        let vs = f.vertices();
        let mut ids = [0u32; 3];
        for (k, v) in vs.iter().enumerate() {
            ids[k] = *handle_vertex.get(&v.fix().index()).ok_or_else(|| {
                Error::Section("internal: the cap triangulation added a vertex".into())
            })?;
        }
        out.push(ids);
    }
    Ok(out)
}

/// For every face of `cdt` (by index), whether it lies inside the constraint edges: an
/// odd number of constraint crossings from the outer face. Decided on the triangulation's
/// topology, so slivers along collinear outline points (a plane through a flat patch of
/// the mesh) are classified exactly, never by a rounded point test. `None` for the outer
/// face and faces not reached.
pub(crate) fn inside_faces(
    cdt: &ConstrainedDelaunayTriangulation<Point2<f64>>,
) -> Vec<Option<bool>> {
    let n_faces = cdt.num_all_faces();
    let mut parity: Vec<Option<bool>> = vec![None; n_faces];
    let mut queue = std::collections::VecDeque::new();
    for f in cdt.inner_faces() {
        for e in f.adjacent_edges() {
            if e.rev().face().is_outer() {
                let inside = cdt.is_constraint_edge(e.as_undirected().fix());
                let slot = &mut parity[f.fix().index()];
                if slot.is_none() {
                    *slot = Some(inside);
                    queue.push_back(f.fix());
                }
            }
        }
    }
    while let Some(fh) = queue.pop_front() {
        let f = cdt.face(fh);
        let here = parity[fh.index()].unwrap_or(false);
        for e in f.adjacent_edges() {
            let Some(g) = e.rev().face().as_inner() else {
                continue;
            };
            let slot = &mut parity[g.fix().index()];
            if slot.is_none() {
                let crosses = cdt.is_constraint_edge(e.as_undirected().fix());
                *slot = Some(here ^ crosses);
                queue.push_back(g.fix());
            }
        }
    }
    parity
}
