//! A bounding-volume hierarchy over a mesh's triangles: ray casts, inside tests and the
//! self-intersection scan.

use std::ops::ControlFlow;

use glam::DVec3;

use super::{tritri, Mesh};
use crate::geom::Aabb;

#[derive(Clone, Copy, Debug)]
struct Node {
    bbox: Aabb,
    /// Leaf (`count > 0`): triangles `order[start..start + count]`; inner (`count == 0`):
    /// children at `left` and `right`.
    left: u32,
    right: u32,
    start: u32,
    count: u32,
}

impl Node {
    /// The node moved `by` places later in its node list (an inner node's children with
    /// it): how a subtree built on its own is placed in the whole tree.
    fn shifted(mut self, by: usize) -> Node {
        if self.count == 0 {
            self.left += by as u32;
            self.right += by as u32;
        }
        self
    }
}

/// A ray hit: distance along the (unit) ray in mm and the triangle index.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Distance from the ray origin, mm.
    pub t_mm: f64,
    /// Index of the triangle hit.
    pub triangle: usize,
    /// The hit point, mm.
    pub point: DVec3,
}

/// A static BVH built once over a mesh. It borrows nothing: queries take the mesh again,
/// which must be the mesh it was built from.
#[derive(Clone, Debug)]
pub struct Bvh {
    nodes: Vec<Node>,
    order: Vec<u32>,
    tri_boxes: Vec<Aabb>,
}

const LEAF: usize = 4;
/// Leaf size of the self-intersection scan's tree. Leaves of 12 instead of 4 cut the node
/// pairs the descent expands by about half, for more triangle pairs inside leaf pairs
/// (each triangle is first tested against the other leaf's box): the scan of the 793k
/// bull 0.68–0.82 → 0.63–0.72 s, and no slower on the prism capped by two 100 000-gon
/// fans, whose apex triangles share no corner with their leaf-mates.
const SCAN_LEAF: usize = 12;

/// Where on a triangle its closest point lies: the face, an edge, or a corner. Edge `i`
/// joins corners `i` and `(i + 1) % 3`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Feature {
    /// Inside the face.
    Face,
    /// On edge `i` (corners `i`, `i + 1`).
    Edge(u8),
    /// At corner `i`.
    Vertex(u8),
}

/// A closest-point answer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Closest {
    /// Distance from the query point, mm.
    pub distance_mm: f64,
    /// The triangle.
    pub triangle: usize,
    /// The closest point, mm.
    pub point: DVec3,
    /// Which feature of the triangle holds it.
    pub feature: Feature,
}

fn box_distance2(b: &Aabb, p: DVec3) -> f64 {
    let d = (b.min - p).max(p - b.max).max(DVec3::ZERO);
    d.length_squared()
}

/// Closest point of triangle `abc` to `p` and its feature (Ericson, *Real-Time Collision
/// Detection*, §5.1.5).
pub fn closest_on_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> (DVec3, Feature) {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return (a, Feature::Vertex(0));
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return (b, Feature::Vertex(1));
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (a + ab * v, Feature::Edge(0));
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return (c, Feature::Vertex(2));
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (a + ac * w, Feature::Edge(2));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (b + (c - b) * w, Feature::Edge(1));
    }
    let denom = va + vb + vc;
    if denom.abs() < 1e-300 {
        // Degenerate triangle: fall back to its nearest corner.
        let (q, i) = [(a, 0u8), (b, 1), (c, 2)]
            .into_iter()
            .min_by(|x, y| {
                (x.0 - p)
                    .length_squared()
                    .total_cmp(&(y.0 - p).length_squared())
            })
            .unwrap_or((a, 0));
        return (q, Feature::Vertex(i));
    }
    let v = vb / denom;
    let w = vc / denom;
    (a + ab * v + ac * w, Feature::Face)
}

impl Bvh {
    /// Builds the hierarchy (median split on the longest axis; deterministic).
    pub fn build(mesh: &Mesh) -> Bvh {
        use rayon::prelude::*;
        let tri_boxes: Vec<Aabb> = (0..mesh.triangles.len())
            .into_par_iter()
            .with_min_len(1 << 14)
            .map(|t| Aabb::from_points(mesh.corners(t).iter()))
            .collect();
        let order: Vec<u32> = (0..mesh.triangles.len() as u32).collect();
        Bvh::from_boxes(tri_boxes, order)
    }

    /// The hierarchy over the triangles `order` with boxes `tri_boxes` (one per triangle).
    fn from_boxes(tri_boxes: Vec<Aabb>, mut order: Vec<u32>) -> Bvh {
        use rayon::prelude::*;
        let centers: Vec<DVec3> = tri_boxes
            .par_iter()
            .with_min_len(1 << 14)
            .map(|b| b.center())
            .collect();
        let mut nodes = Vec::with_capacity(2 * order.len() / LEAF + 1);
        if !order.is_empty() {
            nodes = build_tree(&mut order, 0, &tri_boxes, &centers);
        }
        Bvh {
            nodes,
            order,
            tri_boxes,
        }
    }

    /// Nearest hit of the ray `origin + t·dir` (`dir` unit) with `t > t_min_mm`.
    pub fn ray_cast(&self, mesh: &Mesh, origin: DVec3, dir: DVec3, t_min_mm: f64) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        let inv = DVec3::ONE / dir;
        let mut stack = vec![0usize];
        if self.nodes.is_empty() {
            return None;
        }
        while let Some(ni) = stack.pop() {
            let n = &self.nodes[ni];
            let tmax = best.map_or(f64::INFINITY, |h| h.t_mm);
            if !ray_box(origin, inv, &n.bbox, tmax) {
                continue;
            }
            if n.count > 0 {
                for &t in &self.order[n.start as usize..(n.start + n.count) as usize] {
                    let [a, b, c] = mesh.corners(t as usize);
                    if let Some(tt) = ray_triangle(origin, dir, a, b, c) {
                        if tt > t_min_mm && tt < best.map_or(f64::INFINITY, |h| h.t_mm) {
                            best = Some(Hit {
                                t_mm: tt,
                                triangle: t as usize,
                                point: origin + dir * tt,
                            });
                        }
                    }
                }
            } else {
                stack.push(n.left as usize);
                stack.push(n.right as usize);
            }
        }
        best
    }

    /// The point of the surface nearest to `p` within `max_dist_mm` (pass `f64::INFINITY`
    /// for no bound), or `None` when no triangle is that close (or the mesh is empty).
    pub fn closest_point(&self, mesh: &Mesh, p: DVec3, max_dist_mm: f64) -> Option<Closest> {
        if self.nodes.is_empty() {
            return None;
        }
        let mut best: Option<Closest> = None;
        let mut best_d2 = max_dist_mm * max_dist_mm;
        let mut stack: Vec<(usize, f64)> = Vec::with_capacity(64);
        stack.push((0, box_distance2(&self.nodes[0].bbox, p)));
        while let Some((ni, d2)) = stack.pop() {
            if d2 > best_d2 {
                continue;
            }
            let n = &self.nodes[ni];
            if n.count > 0 {
                for &t in &self.order[n.start as usize..(n.start + n.count) as usize] {
                    if box_distance2(&self.tri_boxes[t as usize], p) > best_d2 {
                        continue;
                    }
                    let [a, b, c] = mesh.corners(t as usize);
                    let (q, feature) = closest_on_triangle(p, a, b, c);
                    let dq = (q - p).length_squared();
                    if dq <= best_d2 {
                        best_d2 = dq;
                        best = Some(Closest {
                            distance_mm: dq.sqrt(),
                            triangle: t as usize,
                            point: q,
                            feature,
                        });
                    }
                }
            } else {
                let l = n.left as usize;
                let r = n.right as usize;
                let dl = box_distance2(&self.nodes[l].bbox, p);
                let dr = box_distance2(&self.nodes[r].bbox, p);
                // Nearer child last, so it is popped first.
                if dl < dr {
                    stack.push((r, dr));
                    stack.push((l, dl));
                } else {
                    stack.push((l, dl));
                    stack.push((r, dr));
                }
            }
        }
        best
    }

    /// Appends to `out` every triangle whose box is not entirely more than `margin_mm`
    /// above or below the plane through `origin` with unit normal `n` — and, with `ball =
    /// Some((c, r))`, whose box meets the ball of radius `r` mm around `c`: a superset of
    /// the triangles the plane crosses (within the ball). Pass at least the contour's
    /// snapping distance as the margin. Order: the hierarchy's, deterministic.
    pub fn triangles_near_plane(
        &self,
        origin: DVec3,
        n: DVec3,
        margin_mm: f64,
        ball: Option<(DVec3, f64)>,
        out: &mut Vec<u32>,
    ) {
        if self.nodes.is_empty() {
            return;
        }
        let d0 = n.dot(origin);
        let an = n.abs();
        let outside = |b: &Aabb| {
            let c = (b.min + b.max) * 0.5;
            let e = (b.max - b.min) * 0.5;
            let h = n.dot(c) - d0;
            let r = an.dot(e);
            h - r > margin_mm
                || h + r < -margin_mm
                || ball.is_some_and(|(bc, br)| box_distance2(b, bc) > br * br)
        };
        let mut stack = vec![0usize];
        while let Some(ni) = stack.pop() {
            let nd = &self.nodes[ni];
            if outside(&nd.bbox) {
                continue;
            }
            if nd.count > 0 {
                for &t in &self.order[nd.start as usize..(nd.start + nd.count) as usize] {
                    if !outside(&self.tri_boxes[t as usize]) {
                        out.push(t);
                    }
                }
            } else {
                stack.push(nd.right as usize);
                stack.push(nd.left as usize);
            }
        }
    }

    /// Appends to `out` every triangle whose box overlaps `b` (in the hierarchy's order,
    /// deterministic).
    pub fn triangles_in_box(&self, b: &Aabb, out: &mut Vec<u32>) {
        if self.nodes.is_empty() {
            return;
        }
        let mut stack = vec![0usize];
        while let Some(ni) = stack.pop() {
            let nd = &self.nodes[ni];
            if !nd.bbox.overlaps(b) {
                continue;
            }
            if nd.count > 0 {
                for &t in &self.order[nd.start as usize..(nd.start + nd.count) as usize] {
                    if self.tri_boxes[t as usize].overlaps(b) {
                        out.push(t);
                    }
                }
            } else {
                stack.push(nd.right as usize);
                stack.push(nd.left as usize);
            }
        }
    }

    /// Whether the box of some triangle overlaps `b`.
    fn any_box_overlaps(&self, b: &Aabb) -> bool {
        // The tree is balanced (median splits), so its depth is at most 33 and the stack
        // holds at most two nodes a level.
        let mut stack = [0u32; 72];
        let mut top = usize::from(!self.nodes.is_empty());
        while top > 0 {
            top -= 1;
            let nd = &self.nodes[stack[top] as usize];
            if !nd.bbox.overlaps(b) {
                continue;
            }
            if nd.count > 0 {
                let tris = &self.order[nd.start as usize..(nd.start + nd.count) as usize];
                if tris.iter().any(|&t| self.tri_boxes[t as usize].overlaps(b)) {
                    return true;
                }
            } else if top + 2 <= stack.len() {
                stack[top] = nd.right;
                stack[top + 1] = nd.left;
                top += 2;
            } else {
                // Deeper than a balanced tree gets: answer conservatively.
                return true;
            }
        }
        false
    }

    /// Number of crossings of the ray with the surface (for parity tests).
    fn crossings(&self, mesh: &Mesh, origin: DVec3, dir: DVec3) -> usize {
        let inv = DVec3::ONE / dir;
        let mut n_hits = 0;
        let mut stack = vec![0usize];
        if self.nodes.is_empty() {
            return 0;
        }
        while let Some(ni) = stack.pop() {
            let n = &self.nodes[ni];
            if !ray_box(origin, inv, &n.bbox, f64::INFINITY) {
                continue;
            }
            if n.count > 0 {
                for &t in &self.order[n.start as usize..(n.start + n.count) as usize] {
                    let [a, b, c] = mesh.corners(t as usize);
                    if ray_triangle(origin, dir, a, b, c).is_some_and(|t| t > 0.0) {
                        n_hits += 1;
                    }
                }
            } else {
                stack.push(n.left as usize);
                stack.push(n.right as usize);
            }
        }
        n_hits
    }

    /// True when `p` is inside the closed surface (majority of three ray-parity votes
    /// along fixed, generic directions, so a ray grazing an edge cannot decide alone).
    pub fn contains(&self, mesh: &Mesh, p: DVec3) -> bool {
        const DIRS: [DVec3; 3] = [
            DVec3::new(0.577_215_664_9, 0.301_3, 0.758_157_236_1),
            DVec3::new(-0.414_213_562_3, 0.866_025_403_8, -0.279_328_521_1),
            DVec3::new(0.160_358_861_7, -0.699_140_584_2, -0.696_831_127_4),
        ];
        let votes = DIRS
            .iter()
            .filter(|d| self.crossings(mesh, p, d.normalize()) % 2 == 1)
            .count();
        votes >= 2
    }

    /// Pairs of triangles `(i, j)`, `i < j`, that meet where their adjacency does not
    /// allow it, sorted; stops after `limit` pairs. The scan builds its own hierarchy over
    /// `mesh` (split on triangle centres, which keeps leaves of long triangles thin), so
    /// it reads only `mesh`.
    ///
    /// A pair counts when the closed triangles share a point that is not a shared corner
    /// or a shared edge: interiors crossing, a coplanar overlap of positive area, or a
    /// corner or edge of one touching the other (two solids touching face to face are
    /// reported: a slicer would merge them). All decisions are exact ([`tritri`]).
    ///
    /// - No common corner: a simultaneous descent of the hierarchy against itself, pruning
    ///   node pairs whose boxes (axis-aligned, then oriented) are apart or whose triangles
    ///   all share one corner, then the exact closed test.
    /// - One common corner `v`: their intersection is convex and holds `v`, so they meet
    ///   elsewhere exactly when they meet arbitrarily close to `v`: decided per vertex
    ///   between the wedges of its star, candidates from sorting the wedges by angle
    ///   around `v` (overlapping angular intervals), then the exact wedge test.
    /// - A common edge: coplanar and folded onto each other (same side of the edge).
    /// - Three common corners (a duplicated face): always.
    ///
    /// Corners are compared by position: distinct vertices at exactly the same point (the
    /// pinch a Boolean rebuild leaves where two sheets of the solid touch at one point)
    /// count as one common corner, so sheets that meet only there are not reported.
    ///
    /// Zero-area (collinear) triangles are only tested against triangles they share no
    /// corner with (the report counts them as degenerate faces); their neighbours, which
    /// then touch along them, are reported.
    ///
    /// Cost: O(n log n) for meshes whose vertex stars are not folded and whose triangles
    /// are not crowded by many long ones they share no corner with — closed surfaces,
    /// triangulated n-gon fans (one 100 000-gon: 0.0x s), fan-capped prisms. Still slow,
    /// O(k²): a star whose k wedges overlap in angle (a folded or pleated vertex, or one
    /// whose edges all point along its normal); k faces on one edge; k long triangles
    /// sharing no corner that pass close to each other (every such pair is a candidate,
    /// e.g. two coincident n-gons with different fans, where `limit` ends it early).
    pub fn self_intersections(mesh: &Mesh, limit: usize) -> Vec<(usize, usize)> {
        let n = mesh.triangles.len();
        if limit == 0 || n == 0 {
            return Vec::new();
        }
        // Corners by position: the same mesh with every vertex named after the first at
        // its position (triangle order, and so every index the scan reports, unchanged);
        // the mesh itself when no two vertices coincide (a mesh as loaded).
        let renamed = same_corners_by_position(mesh);
        let mesh = renamed.as_ref().unwrap_or(mesh);
        let np = mesh.positions.len();
        let valid: Vec<bool> = mesh
            .triangles
            .iter()
            .map(|t| t.iter().all(|&v| (v as usize) < np))
            .collect();
        // Triangles that take part in the adjacency tests: three distinct, non-collinear
        // corners.
        use rayon::prelude::*;
        let good: Vec<bool> = (0..n)
            .into_par_iter()
            .with_min_len(1 << 14)
            .map(|t| {
                let [a, b, c] = mesh.triangles[t];
                valid[t] && a != b && b != c && a != c && {
                    let [p, q, r] = mesh.corners(t);
                    !tritri::is_collinear(p, q, r)
                }
            })
            .collect();
        let mut found = Found {
            pairs: Vec::new(),
            limit,
        };
        if adjacent_contacts(mesh, &good, &mut found).is_continue() {
            // Its own hierarchy, split on the triangles' centres, over the valid ones.
            let boxes = (0..n)
                .into_par_iter()
                .with_min_len(1 << 14)
                .map(|t| triangle_box(mesh, t))
                .collect();
            let order = (0..n as u32).filter(|&t| valid[t as usize]).collect();
            let scan = morton_tree(boxes, order);
            let _ = scan.apart_contacts(mesh, &valid, &mut found);
        }
        found.pairs.sort_unstable();
        found.pairs
    }

    /// The pairs [`Bvh::self_intersections`] finds in `after`, given `before_pairs`, its
    /// complete answer for `before` (fewer than `limit` pairs): for a mesh that a local
    /// change (a repair of a few slabs) made from `before`, scanning only near what
    /// changed.
    ///
    /// The scan's verdict on a pair depends only on the two triangles' corner positions
    /// (it welds by position), so a triangle of `after` whose corners are those of exactly
    /// one triangle of `before`, and no other triangle of either mesh has them, is old: two
    /// old triangles meet in `after` exactly when their `before` ones are in
    /// `before_pairs`. Every other triangle is new; a pair with a new triangle has boxes
    /// that overlap, so scanning the new triangles with the old ones whose boxes overlap
    /// a new one's finds all of them. Where the change reaches more than a quarter of the
    /// mesh, the whole of `after` is scanned instead. Below `limit` pairs the answer is the
    /// whole scan's list (a property test compares them); at `limit` it is `limit` of them
    /// (the smallest here, the first found there): the same count.
    ///
    /// With `origin`, the change says what it kept: `origin[a]` is the triangle of
    /// `before` that triangle `a` of `after` was made from (`u32::MAX` for one made anew),
    /// naming each triangle of `before` at most once (as
    /// [`crate::repair::clean::clean_traced`] does). A triangle is then old when its
    /// corner positions are its origin's, checked triangle by triangle: no hashing and
    /// sorting of both meshes. The answer is the same (a triangle whose corners another one
    /// shares may be old here, and its pairs, a function of the corner positions alone, are
    /// its origin's all the same). An `origin` of another length than `after`'s triangles
    /// means the whole of `after` is scanned; one naming a triangle twice, matching by the
    /// corners.
    pub fn self_intersections_after_change(
        before: &Mesh,
        before_pairs: &[(usize, usize)],
        after: &Mesh,
        origin: Option<&[u32]>,
        limit: usize,
    ) -> Vec<(usize, usize)> {
        use rayon::prelude::*;
        let nb = before.triangles.len();
        let na = after.triangles.len();
        if limit == 0 || na == 0 {
            return Vec::new();
        }
        if before_pairs.len() >= limit
            || before_pairs.iter().any(|&(i, j)| i >= nb || j >= nb)
            || origin.is_some_and(|o| o.len() != na)
        {
            return Bvh::self_intersections(after, limit);
        }
        let before_of = match origin {
            Some(origin) => (0..na)
                .into_par_iter()
                .with_min_len(1 << 14)
                .map(|a| match origin[a] {
                    b if (b as usize) < nb && same_corners(before, b as usize, after, a) => b,
                    _ => NONE,
                })
                .collect(),
            None => matched_by_corners(before, after),
        };
        let fresh: Vec<u32> = (0..na as u32)
            .filter(|&t| before_of[t as usize] == NONE)
            .collect();
        if fresh.len() > na / 4 {
            return Bvh::self_intersections(after, limit);
        }
        let mut after_of = vec![NONE; nb];
        for (a, &b) in before_of.iter().enumerate() {
            if b != NONE {
                if after_of[b as usize] != NONE {
                    // An origin named twice: match by the corners instead.
                    return Bvh::self_intersections_after_change(
                        before,
                        before_pairs,
                        after,
                        None,
                        limit,
                    );
                }
                after_of[b as usize] = a as u32;
            }
        }
        let mut pairs: Vec<(usize, usize)> = before_pairs
            .iter()
            .filter_map(|&(i, j)| {
                let (a, b) = (after_of[i], after_of[j]);
                (a != NONE && b != NONE).then(|| (a.min(b) as usize, a.max(b) as usize))
            })
            .collect();
        if !fresh.is_empty() {
            let np = after.positions.len();
            let tri_box = |t: usize| triangle_box(after, t);
            let boxes: Vec<Aabb> = fresh.iter().map(|&t| tri_box(t as usize)).collect();
            let near = Bvh::from_boxes(boxes, (0..fresh.len() as u32).collect());
            let reach = near.nodes.first().map_or(Aabb::EMPTY, |n| n.bbox);
            // The old triangles whose boxes overlap a new one's, with the new ones.
            let mut scanned: Vec<u32> = (0..na as u32)
                .into_par_iter()
                .with_min_len(1 << 14)
                .filter(|&t| {
                    let t = t as usize;
                    if before_of[t] == NONE {
                        return true;
                    }
                    let b = tri_box(t);
                    b.overlaps(&reach) && near.any_box_overlaps(&b)
                })
                .collect();
            scanned.sort_unstable();
            if scanned.len() > na / 4 {
                return Bvh::self_intersections(after, limit);
            }
            // The scanned triangles as a mesh of their own (corners renumbered).
            let mut vertex = vec![NONE; np];
            let mut sub = Mesh::default();
            for &t in &scanned {
                let tri = after.triangles[t as usize];
                sub.triangles
                    .push(tri.map(|v| match vertex.get_mut(v as usize) {
                        Some(slot) => {
                            if *slot == NONE {
                                *slot = sub.positions.len() as u32;
                                sub.positions.push(after.positions[v as usize]);
                            }
                            *slot
                        }
                        // Out of range here, out of range in the sub-mesh.
                        None => u32::MAX,
                    }));
            }
            for (x, y) in Bvh::self_intersections(&sub, limit) {
                let (a, b) = (scanned[x] as usize, scanned[y] as usize);
                if before_of[a] == NONE || before_of[b] == NONE {
                    pairs.push((a.min(b), a.max(b)));
                }
            }
        }
        pairs.sort_unstable();
        pairs.dedup();
        pairs.truncate(limit);
        pairs
    }

    /// The pairs sharing no corner: the hierarchy against itself. The top of the descent
    /// is expanded breadth first into a fixed list of node pairs (the same for every run),
    /// which are then descended in parallel, each with its own `limit`; the union is
    /// sorted and cut to `limit`, so the answer does not depend on the threads' timing.
    fn apart_contacts(&self, mesh: &Mesh, valid: &[bool], out: &mut Found) -> ControlFlow<()> {
        use rayon::prelude::*;
        let info = node_info(self, mesh, valid);
        let mut frontier: std::collections::VecDeque<Work> =
            std::collections::VecDeque::from([Work::Pair(0, 0)]);
        let mut ready: Vec<Work> = Vec::new();
        while let Some(w) = frontier.pop_front() {
            if frontier.len() + ready.len() >= PARALLEL_TASKS {
                frontier.push_front(w);
                break;
            }
            match w {
                Work::Pair(a, b) => self.expand(&info, a, b, &mut |w| frontier.push_back(w)),
                leaves => ready.push(leaves),
            }
        }
        ready.extend(frontier);
        let limit = out.limit;
        let found: Vec<Vec<(usize, usize)>> = ready
            .par_iter()
            .map(|&w| {
                let mut f = Found {
                    pairs: Vec::new(),
                    limit,
                };
                let _ = self.descend(mesh, valid, &info, w, &mut f);
                f.pairs
            })
            .collect();
        for pairs in found {
            out.pairs.extend(pairs);
        }
        out.pairs.sort_unstable();
        out.pairs.dedup();
        out.pairs.truncate(limit);
        if out.pairs.len() >= limit {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    }

    /// The descent from one node pair, depth first.
    fn descend(
        &self,
        mesh: &Mesh,
        valid: &[bool],
        info: &ScanInfo,
        start: Work,
        out: &mut Found,
    ) -> ControlFlow<()> {
        let mut stack = vec![start];
        while let Some(w) = stack.pop() {
            match w {
                Work::Pair(a, b) => self.expand(info, a, b, &mut |w| stack.push(w)),
                Work::Leaves(a, b) => self.leaf_pair(mesh, valid, info, a, b, out)?,
            }
        }
        ControlFlow::Continue(())
    }

    /// One step of the descent: the node pair `(a, b)` pruned, or split into the pairs
    /// (or the leaf pair) to look at next.
    fn expand(&self, info: &ScanInfo, a: u32, b: u32, push: &mut impl FnMut(Work)) {
        let (ia, ib) = (&info.nodes[a as usize], &info.nodes[b as usize]);
        if !ia.live || !ib.live || shares_corner(&ia.common, &ib.common) {
            return;
        }
        let (na, nb) = (&self.nodes[a as usize], &self.nodes[b as usize]);
        if a == b {
            if na.count > 0 {
                push(Work::Leaves(a, a));
            } else {
                push(Work::Pair(na.right, na.right));
                push(Work::Pair(na.left, na.right));
                push(Work::Pair(na.left, na.left));
            }
            return;
        }
        if !na.bbox.overlaps(&nb.bbox)
            || ((ia.obb.is_some() || ib.obb.is_some())
                && !obb_overlap(&info.obb(a, na), &info.obb(b, nb)))
        {
            return;
        }
        match (na.count > 0, nb.count > 0) {
            // The one with fewer triangles first against the other's boxes.
            (true, true) if ia.n <= ib.n => push(Work::Leaves(a, b)),
            (true, true) => push(Work::Leaves(b, a)),
            // Split the one with more triangles: nodes meet ones of their size, which
            // keeps a long contact (a fan's rim on its side band) linear.
            (false, leaf_b) if leaf_b || ia.n >= ib.n => {
                push(Work::Pair(na.right, b));
                push(Work::Pair(na.left, b));
            }
            _ => {
                push(Work::Pair(a, nb.right));
                push(Work::Pair(a, nb.left));
            }
        }
    }

    /// Leaf `a` against leaf `b` (or itself): triangles first against `b`'s boxes and
    /// common corners, then pairwise.
    fn leaf_pair(
        &self,
        mesh: &Mesh,
        valid: &[bool],
        info: &ScanInfo,
        a: u32,
        b: u32,
        out: &mut Found,
    ) -> ControlFlow<()> {
        let tris = |n: &Node| &self.order[n.start as usize..(n.start + n.count) as usize];
        let (na, nb) = (&self.nodes[a as usize], &self.nodes[b as usize]);
        let ib = &info.nodes[b as usize];
        let (ta, tb) = (tris(na), tris(nb));
        for (k, &i) in ta.iter().enumerate() {
            let iu = i as usize;
            if !valid[iu] {
                continue;
            }
            let ti = mesh.triangles[iu];
            let bi = &self.tri_boxes[iu];
            // Within one leaf each pair once; across two leaves all of them.
            let others = if a == b {
                &ta[k + 1..]
            } else {
                // (`common` is `NONE`-padded, and a valid triangle names no `NONE`.)
                if !bi.overlaps(&nb.bbox)
                    || shares_any(ti, ib.common)
                    || ib.obb.as_ref().is_some_and(|o| {
                        triangle_outside(mesh.corners(iu).map(|q| q - info.origin), o)
                    })
                {
                    continue;
                }
                tb
            };
            for &j in others {
                let ju = j as usize;
                if !valid[ju] {
                    continue;
                }
                // One branch on both tests, each made without branches (the outcomes
                // of nearby pairs are hard to predict).
                let tj = mesh.triangles[ju];
                if shares_any(ti, tj) | !bi.overlaps(&self.tri_boxes[ju]) {
                    continue;
                }
                if tritri::triangles_meet(mesh.corners(iu), mesh.corners(ju)) {
                    out.add(iu, ju)?;
                }
            }
        }
        ControlFlow::Continue(())
    }
}

/// For each triangle of `after`, the triangle of `before` with its corner positions where
/// exactly one triangle of each mesh has them, else `NONE`.
fn matched_by_corners(before: &Mesh, after: &Mesh) -> Vec<u32> {
    use rayon::prelude::*;
    let na = after.triangles.len();
    // (hash of the sorted corner positions, from `after`?, triangle) for both meshes,
    // sorted: a group of one `before` and one `after` triangle is a match (checked on
    // the positions themselves, so a hash collision only makes triangles new).
    let keyed = |m: &Mesh, side: bool| {
        (0..m.triangles.len())
            .into_par_iter()
            .with_min_len(1 << 14)
            .map(move |t| (corner_hash(m, t), side, t as u32))
            .collect::<Vec<_>>()
    };
    let mut all = keyed(before, false);
    all.extend(keyed(after, true));
    all.par_sort_unstable();
    let key_at = |i: usize| all.get(i).map(|e| e.0);
    let matches: Vec<(u32, u32)> = (0..all.len())
        .into_par_iter()
        .with_min_len(1 << 14)
        .filter_map(|i| {
            let k = all[i].0;
            let alone = (i == 0 || key_at(i - 1) != Some(k))
                && key_at(i + 1) == Some(k)
                && key_at(i + 2) != Some(k);
            if !(alone && !all[i].1 && all[i + 1].1) {
                return None;
            }
            let (b, a) = (all[i].2, all[i + 1].2);
            same_corners(before, b as usize, after, a as usize).then_some((b, a))
        })
        .collect();
    let mut before_of = vec![NONE; na];
    for &(b, a) in &matches {
        before_of[a as usize] = b;
    }
    before_of
}

/// `mesh` with each vertex index replaced by the least index of a vertex at the same
/// position (bit-equal after `+0.0`), so that corners at one position are one corner;
/// `None` when no two vertices coincide. A parallel sort, not a hash table.
fn same_corners_by_position(mesh: &Mesh) -> Option<Mesh> {
    use rayon::prelude::*;
    let mut by_position: Vec<([u64; 3], u32)> = mesh
        .positions
        .par_iter()
        .enumerate()
        .map(|(i, &p)| (super::position_key(p), i as u32))
        .collect();
    by_position.par_sort_unstable();
    let mut first: Option<Vec<u32>> = None;
    for group in by_position.chunk_by(|a, b| a.0 == b.0) {
        if let [(_, least), rest @ ..] = group {
            for &(_, i) in rest {
                let names = first.get_or_insert_with(|| (0..mesh.positions.len() as u32).collect());
                names[i as usize] = *least;
            }
        }
    }
    let names = first?;
    let triangles = mesh
        .triangles
        .par_iter()
        .with_min_len(1 << 14)
        .map(|t| t.map(|v| names.get(v as usize).copied().unwrap_or(v)))
        .collect();
    Some(Mesh {
        positions: mesh.positions.clone(),
        triangles,
    })
}

/// A step of the scan's descent: a node pair to look at, or a leaf pair to test.
#[derive(Clone, Copy, Debug)]
enum Work {
    Pair(u32, u32),
    Leaves(u32, u32),
}

/// Node pairs the scan's descent is split into before it runs in parallel: enough to keep
/// both cores busy through uneven branches, few enough that the breadth-first top stays
/// cheap.
const PARALLEL_TASKS: usize = 256;

/// Below this many triangles a subtree is built on one thread.
const PARALLEL_BUILD: usize = 1 << 16;

/// The tree over `order` (the slice of the whole order starting at `base`), laid out as
/// [`build_rec`] lays it out (preorder), with the two halves of large nodes built in
/// parallel: the same tree, faster.
fn build_tree(order: &mut [u32], base: usize, boxes: &[Aabb], centers: &[DVec3]) -> Vec<Node> {
    let n = order.len();
    if n < PARALLEL_BUILD {
        let mut nodes = Vec::with_capacity(2 * n / LEAF + 1);
        build_rec(&mut nodes, order, boxes, centers, 0, n);
        for nd in &mut nodes {
            nd.start += base as u32;
        }
        return nodes;
    }
    let mut bbox = Aabb::EMPTY;
    for &t in order.iter() {
        bbox = bbox.union(&boxes[t as usize]);
    }
    let size = bbox.size();
    let axis = if size.x >= size.y && size.x >= size.z {
        0
    } else if size.y >= size.z {
        1
    } else {
        2
    };
    let mid = n / 2;
    order.select_nth_unstable_by(mid, |&a, &b| {
        centers[a as usize][axis].total_cmp(&centers[b as usize][axis])
    });
    let (lo, hi) = order.split_at_mut(mid);
    let (left, right) = rayon::join(
        || build_tree(lo, base, boxes, centers),
        || build_tree(hi, base + mid, boxes, centers),
    );
    let mut nodes = Vec::with_capacity(1 + left.len() + right.len());
    nodes.push(Node {
        bbox,
        left: 1,
        right: (1 + left.len()) as u32,
        start: base as u32,
        count: 0,
    });
    nodes.extend(left.iter().map(|nd| nd.shifted(1)));
    let off = 1 + left.len();
    nodes.extend(right.iter().map(|nd| nd.shifted(off)));
    nodes
}

/// The self-intersection scan's hierarchy over the triangles `order` (boxes `tri_boxes`):
/// the triangles sorted by the Morton code of their box centres (21 bits per axis over
/// the centres' box), each node split where its codes' highest differing bit turns on
/// (a run of equal codes at its middle), so every node is a run of the sorted order and a
/// cell of the Morton grid; boxes from the leaves up. Laid out in preorder. A sort and
/// one pass, where the median split reads every triangle's centre again at every level;
/// any tree gives the scan the same pairs (only the descent's cost depends on it). By
/// centres, not boxes: long triangles whose centres are close but which reach far do not
/// keep every box big, so they end up in different leaves.
fn morton_tree(tri_boxes: Vec<Aabb>, order: Vec<u32>) -> Bvh {
    use rayon::prelude::*;
    let cb = order
        .par_iter()
        .with_min_len(1 << 14)
        .fold(
            || Aabb::EMPTY,
            |mut b, &t| {
                b.grow(tri_boxes[t as usize].center());
                b
            },
        )
        .reduce(|| Aabb::EMPTY, |a, b| a.union(&b));
    const CELLS: f64 = (1u64 << 21) as f64;
    let size = cb.size();
    let scale = |s: f64| {
        if s > 0.0 && s.is_finite() {
            CELLS / s
        } else {
            0.0
        }
    };
    let (lo, k) = (
        cb.min,
        DVec3::new(scale(size.x), scale(size.y), scale(size.z)),
    );
    let mut keys: Vec<(u64, u32)> = order
        .par_iter()
        .with_min_len(1 << 14)
        .map(|&t| {
            let q = (tri_boxes[t as usize].center() - lo) * k;
            // `as` saturates (NaN to 0): every code is in range.
            let cell = |x: f64| (x as u64).min((1 << 21) - 1);
            (morton3(cell(q.x), cell(q.y), cell(q.z)), t)
        })
        .collect();
    keys.par_sort_unstable();
    let codes: Vec<u64> = keys.iter().map(|k| k.0).collect();
    let order: Vec<u32> = keys.iter().map(|k| k.1).collect();
    drop(keys);
    let nodes = if order.is_empty() {
        Vec::new()
    } else {
        morton_nodes(&Sorted {
            codes: &codes,
            order: &order,
            boxes: &tri_boxes,
        })
    };
    Bvh {
        nodes,
        order,
        tri_boxes,
    }
}

/// The 63-bit Morton code of the cell `(x, y, z)` (21 bits each).
fn morton3(x: u64, y: u64, z: u64) -> u64 {
    fn spread(mut v: u64) -> u64 {
        v &= 0x1f_ffff;
        v = (v | v << 32) & 0x1f_0000_0000_ffff;
        v = (v | v << 16) & 0x1f_0000_ff00_00ff;
        v = (v | v << 8) & 0x100f_00f0_0f00_f00f;
        v = (v | v << 4) & 0x10c3_0c30_c30c_30c3;
        v = (v | v << 2) & 0x1249_2492_4924_9249;
        v
    }
    spread(x) | spread(y) << 1 | spread(z) << 2
}

/// Where the run of sorted `codes` (at least two) splits: at the first code with the
/// highest bit in which the first and last differ, or in the middle when all are equal.
fn morton_split(codes: &[u64]) -> usize {
    let (a, b) = (codes[0], codes[codes.len() - 1]);
    if a == b {
        return codes.len() / 2;
    }
    let bit = 1u64 << (63 - (a ^ b).leading_zeros());
    codes.partition_point(|&c| c & bit == 0)
}

/// The triangles in Morton order: their codes, indices and (by index) boxes.
struct Sorted<'a> {
    codes: &'a [u64],
    order: &'a [u32],
    boxes: &'a [Aabb],
}

/// The preorder nodes of the tree over the `sorted` triangles: the nodes of at least
/// [`PARALLEL_BUILD`] triangles are split here, the subtrees below them are built on all
/// cores, and the whole is laid out in one pass (no copy per level).
fn morton_nodes(sorted: &Sorted) -> Vec<Node> {
    use rayon::prelude::*;
    /// A node of the tree's top: split here, or the next subtree built on its own.
    enum Top {
        Split(Box<Top>, Box<Top>),
        Subtree,
    }
    fn top(codes: &[u64], start: usize, end: usize, subtrees: &mut Vec<(usize, usize)>) -> Top {
        if end - start < PARALLEL_BUILD {
            subtrees.push((start, end));
            return Top::Subtree;
        }
        let mid = start + morton_split(&codes[start..end]);
        let l = top(codes, start, mid, subtrees);
        let r = top(codes, mid, end, subtrees);
        Top::Split(Box::new(l), Box::new(r))
    }
    let mut ranges = Vec::new();
    let shape = top(sorted.codes, 0, sorted.codes.len(), &mut ranges);
    let built: Vec<Vec<Node>> = ranges
        .par_iter()
        .map(|&(s, e)| {
            // Leaves hold half of SCAN_LEAF or more on average: no reallocation.
            let mut nodes = Vec::with_capacity(4 * (e - s) / SCAN_LEAF + 1);
            morton_rec(&mut nodes, sorted, s, e);
            nodes
        })
        .collect();
    let total = built.iter().map(Vec::len).sum::<usize>() + 2 * built.len();
    let mut out = Vec::with_capacity(total);
    let mut next = 0;
    fn emit(t: &Top, built: &[Vec<Node>], next: &mut usize, out: &mut Vec<Node>) -> usize {
        let idx = out.len();
        match t {
            Top::Subtree => {
                out.extend(built[*next].iter().map(|nd| nd.shifted(idx)));
                *next += 1;
            }
            Top::Split(l, r) => {
                out.push(Node {
                    bbox: Aabb::EMPTY,
                    left: 0,
                    right: 0,
                    start: 0,
                    count: 0,
                });
                let li = emit(l, built, next, out);
                let ri = emit(r, built, next, out);
                let bbox = out[li].bbox.union(&out[ri].bbox);
                let start = out[li].start;
                out[idx] = Node {
                    bbox,
                    left: li as u32,
                    right: ri as u32,
                    start,
                    count: 0,
                };
            }
        }
        idx
    }
    emit(&shape, &built, &mut next, &mut out);
    out
}

/// [`morton_nodes`] on this thread for `sorted.order[start..end]`; returns the node's
/// index in `nodes`.
fn morton_rec(nodes: &mut Vec<Node>, sorted: &Sorted, start: usize, end: usize) -> usize {
    let idx = nodes.len();
    nodes.push(Node {
        bbox: Aabb::EMPTY,
        left: 0,
        right: 0,
        start: start as u32,
        count: (end - start) as u32,
    });
    if end - start <= SCAN_LEAF {
        let mut bbox = Aabb::EMPTY;
        for &t in &sorted.order[start..end] {
            bbox = bbox.union(&sorted.boxes[t as usize]);
        }
        nodes[idx].bbox = bbox;
        return idx;
    }
    let mid = start + morton_split(&sorted.codes[start..end]);
    let l = morton_rec(nodes, sorted, start, mid);
    let r = morton_rec(nodes, sorted, mid, end);
    let bbox = nodes[l].bbox.union(&nodes[r].bbox);
    let nd = &mut nodes[idx];
    nd.bbox = bbox;
    nd.left = l as u32;
    nd.right = r as u32;
    nd.count = 0;
    idx
}

fn build_rec(
    nodes: &mut Vec<Node>,
    order: &mut [u32],
    boxes: &[Aabb],
    centers: &[DVec3],
    start: usize,
    end: usize,
) -> usize {
    let mut bbox = Aabb::EMPTY;
    for &t in &order[start..end] {
        bbox = bbox.union(&boxes[t as usize]);
    }
    let idx = nodes.len();
    nodes.push(Node {
        bbox,
        left: 0,
        right: 0,
        start: start as u32,
        count: (end - start) as u32,
    });
    if end - start <= LEAF {
        return idx;
    }
    let size = bbox.size();
    let axis = if size.x >= size.y && size.x >= size.z {
        0
    } else if size.y >= size.z {
        1
    } else {
        2
    };
    let mid = (start + end) / 2;
    order[start..end].select_nth_unstable_by(mid - start, |&a, &b| {
        centers[a as usize][axis].total_cmp(&centers[b as usize][axis])
    });
    let l = build_rec(nodes, order, boxes, centers, start, mid);
    let r = build_rec(nodes, order, boxes, centers, mid, end);
    nodes[idx].left = l as u32;
    nodes[idx].right = r as u32;
    nodes[idx].count = 0;
    idx
}

fn ray_box(o: DVec3, inv: DVec3, b: &Aabb, tmax: f64) -> bool {
    let t1 = (b.min - o) * inv;
    let t2 = (b.max - o) * inv;
    let tmin_v = t1.min(t2);
    let tmax_v = t1.max(t2);
    let lo = tmin_v.x.max(tmin_v.y).max(tmin_v.z).max(0.0);
    let hi = tmax_v.x.min(tmax_v.y).min(tmax_v.z).min(tmax);
    // NaN (a zero direction component on a box face) falls through as "maybe": keep it.
    lo.partial_cmp(&hi) != Some(std::cmp::Ordering::Greater)
}

/// Möller–Trumbore; returns t for a hit strictly inside the triangle.
fn ray_triangle(o: DVec3, d: DVec3, a: DVec3, b: DVec3, c: DVec3) -> Option<f64> {
    let e1 = b - a;
    let e2 = c - a;
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-300 {
        return None;
    }
    let inv = 1.0 / det;
    let s = o - a;
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = d.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    Some(e2.dot(q) * inv)
}

/// The corner positions of triangle `t` as bits (after `+0.0`, as the scan welds them);
/// `None` when a corner is out of range.
fn corner_bits(m: &Mesh, t: usize) -> Option<[[u64; 3]; 3]> {
    let mut k = [[0u64; 3]; 3];
    for (c, &v) in m.triangles[t].iter().enumerate() {
        k[c] = super::position_key(*m.positions.get(v as usize)?);
    }
    Some(k)
}

/// The box of triangle `t` of `m`; empty when a corner is out of range (the scan skips it).
fn triangle_box(m: &Mesh, t: usize) -> Aabb {
    let np = m.positions.len();
    match m.triangles[t].iter().all(|&v| (v as usize) < np) {
        true => Aabb::from_points(m.corners(t).iter()),
        false => Aabb::EMPTY,
    }
}

/// A hash of triangle `t`'s corner positions that does not depend on their order
/// (`u64::MAX` for a corner out of range).
fn corner_hash(m: &Mesh, t: usize) -> u64 {
    use std::hash::{BuildHasher, BuildHasherDefault};
    let Some(k) = corner_bits(m, t) else {
        return u64::MAX;
    };
    let h = |c: [u64; 3]| BuildHasherDefault::<rustc_hash::FxHasher>::default().hash_one(c);
    let (a, b, c) = (h(k[0]), h(k[1]), h(k[2]));
    // Symmetric in the corners: a sum and a product of odd numbers, mixed.
    let sum = a.wrapping_add(b).wrapping_add(c);
    let prod = (a | 1).wrapping_mul(b | 1).wrapping_mul(c | 1);
    (sum ^ prod.rotate_left(29)).wrapping_mul(0x9e37_79b9_7f4a_7c15)
}

/// Triangle `t` of `m` and `u` of `n` have the same corner positions, in any order.
fn same_corners(m: &Mesh, t: usize, n: &Mesh, u: usize) -> bool {
    let (Some(a), Some(mut b)) = (corner_bits(m, t), corner_bits(n, u)) else {
        return false;
    };
    let mut a = a;
    a.sort_unstable();
    b.sort_unstable();
    a == b
}

/// Two triangles (sharing no vertex) meet: their closed sets share a point — interiors
/// crossing, a coplanar overlap, or a corner or edge of one touching the other anywhere
/// (touching counts). Exact (adaptive predicates); see [`tritri::triangles_meet`].
pub fn triangles_cross(t: [DVec3; 3], u: [DVec3; 3]) -> bool {
    tritri::triangles_meet(t, u)
}

/// The pairs found so far and where to stop.
struct Found {
    pairs: Vec<(usize, usize)>,
    limit: usize,
}

impl Found {
    /// Records the pair; `Break` once `limit` pairs are in.
    fn add(&mut self, i: usize, j: usize) -> ControlFlow<()> {
        self.pairs.push((i.min(j), i.max(j)));
        if self.pairs.len() >= self.limit {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    }
}

/// No common corner marker in [`NodeInfo::common`].
const NONE: u32 = u32::MAX;

// The angular filter of large stars only proposes candidates (the exact wedge test
// decides each); a star that is one tame ring (`WedgeSweep::one_ring`) is decided by its
// angles alone, folds included, which rests on `ANGLE_ERR` bounding the fast
// arctangent's error (a unit test in `collision` checks it). So these are margins for f64
// rounding and that error, not geometric tolerances: an edge
// whose projection on the star's plane is shorter than `WEDGE_MIN_PROJ` of its length
// (angle error above ~1e-11 rad), or a wedge within `WEDGE_NEAR_HALF_TURN` of a half
// turn (which side is ambiguous), is a candidate against the whole star; every angular
// interval is widened by `WEDGE_PAD` rad on both sides.
const WEDGE_MIN_PROJ: f64 = 1e-4;
const WEDGE_NEAR_HALF_TURN: f64 = 1e-6;
const WEDGE_PAD: f64 = 1e-9;
/// The error of the wedge angles ([`crate::geom::fast_atan2`], not the library's `atan2`,
/// which was a twentieth of an open): every interval is widened by it, and a wedge within
/// twice it of a half turn is wild, so the candidates stay a superset.
const ANGLE_ERR: f64 = crate::geom::FAST_ATAN2_ERR;

fn shared_corners(a: [u32; 3], b: [u32; 3]) -> usize {
    a.iter().filter(|v| b.contains(v)).count()
}

/// The two corners of `t` after `v`, in winding order.
fn others(t: [u32; 3], v: u32) -> (u32, u32) {
    if t[0] == v {
        (t[1], t[2])
    } else if t[1] == v {
        (t[2], t[0])
    } else {
        (t[0], t[1])
    }
}

/// The pairs sharing one, two or three corners, star by star (only `good` triangles:
/// valid, distinct, non-collinear corners).
fn adjacent_contacts(mesh: &Mesh, good: &[bool], out: &mut Found) -> ControlFlow<()> {
    let nv = mesh.positions.len();
    let stars = super::FaceRows::new(&mesh.triangles, nv, |t| good[t]);
    // Fixed chunks of vertices in parallel, each with its own `limit`; the union is
    // sorted and cut to `limit` (independent of the threads' timing).
    use rayon::prelude::*;
    const CHUNK: usize = 4096;
    let limit = out.limit;
    let found: Vec<Vec<(usize, usize)>> = (0..nv.div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| {
            let mut f = Found {
                pairs: Vec::new(),
                limit,
            };
            let range = c * CHUNK..((c + 1) * CHUNK).min(nv);
            let _ = star_contacts(mesh, &stars, range, &mut f);
            f.pairs
        })
        .collect();
    for pairs in found {
        out.pairs.extend(pairs);
    }
    out.pairs.sort_unstable();
    out.pairs.dedup();
    out.pairs.truncate(limit);
    if out.pairs.len() >= limit {
        ControlFlow::Break(())
    } else {
        ControlFlow::Continue(())
    }
}

/// [`adjacent_contacts`] for the vertices in `range` (`stars`: the vertex → triangles
/// rows).
fn star_contacts(
    mesh: &Mesh,
    stars: &super::FaceRows,
    range: std::ops::Range<usize>,
    out: &mut Found,
) -> ControlFlow<()> {
    let p = |v: u32| mesh.positions[v as usize];
    let mut edges: Vec<(u32, u32)> = Vec::new();
    let mut wedges = WedgeSweep::default();
    for v in range {
        let s = stars.at(v as u32);
        if s.len() < 2 {
            continue;
        }
        let vu = v as u32;
        let frame = star_frame(mesh, vu, s);
        if frame.is_some_and(|(u1, u2)| wedges.one_ring(mesh, vu, s, u1, u2)) {
            // One ring: no two of its triangles meet beyond v, nor fold over an edge
            // (v, b) ([`WedgeSweep::one_ring`]), and none is repeated. Nothing to test.
            continue;
        }
        // Edges (v, w), w > v: pairs on a common edge, and duplicated faces once (at the
        // edge of their two smallest corners).
        edges.clear();
        for &t in s {
            for &w in &mesh.triangles[t as usize] {
                if w > vu {
                    edges.push((w, t));
                }
            }
        }
        edges.sort_unstable();
        let mut i = 0;
        while i < edges.len() {
            let w = edges[i].0;
            let mut j = i + 1;
            while j < edges.len() && edges[j].0 == w {
                j += 1;
            }
            for x in i..j {
                for y in x + 1..j {
                    let (t, u) = (edges[x].1, edges[y].1);
                    let (tt, tu) = (mesh.triangles[t as usize], mesh.triangles[u as usize]);
                    let hit = match shared_corners(tt, tu) {
                        3 => {
                            let mut sorted = tt;
                            sorted.sort_unstable();
                            sorted[0] == vu && sorted[1] == w
                        }
                        2 => {
                            let third = |tri: [u32; 3]| {
                                tri.into_iter().find(|&c| c != vu && c != w).unwrap_or(vu)
                            };
                            tritri::fold_over_edge(p(vu), p(w), p(third(tt)), p(third(tu)))
                        }
                        _ => false,
                    };
                    if hit {
                        out.add(t as usize, u as usize)?;
                    }
                }
            }
            i = j;
        }
        // Pairs sharing only v.
        let test = |t: u32, u: u32| -> bool {
            let (tt, tu) = (mesh.triangles[t as usize], mesh.triangles[u as usize]);
            if shared_corners(tt, tu) != 1 {
                return false;
            }
            let (a, b) = others(tt, vu);
            let (c, d) = others(tu, vu);
            tritri::meet_beyond_vertex(p(vu), p(a), p(b), p(c), p(d))
        };
        wedges.sweep(mesh, vu, s, frame);
        for &(x, y) in &wedges.pairs {
            let (t, u) = (s[x as usize], s[y as usize]);
            if test(t, u) {
                out.add(t as usize, u as usize)?;
            }
        }
    }
    ControlFlow::Continue(())
}

/// Reused buffers of the angular sweep over one star.
#[derive(Default)]
struct WedgeSweep {
    /// `(start, end, wedge)` angular intervals, rad (with copies shifted by a turn).
    intervals: Vec<(f64, f64, u32)>,
    /// Wedges whose interval is unreliable: candidates against all.
    wild: Vec<u32>,
    /// Candidate pairs of positions in the star, `x < y`, sorted, unique.
    pairs: Vec<(u32, u32)>,
    /// Per wedge of a small star, its edges' far corners and the first edge's angle.
    ring: Vec<(u32, u32, f64)>,
}

/// The star's plane at `v`: two unit vectors across the sum of its wedges' normals.
fn star_frame(mesh: &Mesh, v: u32, star: &[u32]) -> Option<(DVec3, DVec3)> {
    let pv = mesh.positions[v as usize];
    let n: DVec3 = star
        .iter()
        .map(|&t| {
            let (a, b) = others(mesh.triangles[t as usize], v);
            (mesh.positions[a as usize] - pv).cross(mesh.positions[b as usize] - pv)
        })
        .sum();
    n.try_normalize().map(|n| n.any_orthonormal_pair())
}

/// Stars of up to this many wedges are first tried as one ring ([`WedgeSweep::one_ring`]).
const RING_MAX: usize = 24;

impl WedgeSweep {
    /// Candidate pairs among the wedges at `v` of the triangles `star` (positions in
    /// `star`, into `pairs`): a superset of the pairs whose wedges meet beyond `v`, by
    /// sorting the wedges' angular intervals in `frame`, the plane of [`star_frame`] (all
    /// wild without one). [`star_contacts`] first asks [`WedgeSweep::one_ring`], which
    /// skips this where it would propose only pairs sharing an edge.
    ///
    /// A linear map `L` onto the star's plane maps a wedge (the cone at `v` spanned by its
    /// two edges) onto the cone spanned by the images of the edges: an angular interval
    /// narrower than a half turn. A direction in two wedges maps into both intervals, or
    /// to zero, and a wedge holding a direction that maps to zero has an edge mapping to
    /// zero or two opposite edge images: those wedges are "wild".
    fn sweep(&mut self, mesh: &Mesh, v: u32, star: &[u32], frame: Option<(DVec3, DVec3)>) {
        use std::f64::consts::PI;
        self.intervals.clear();
        self.wild.clear();
        self.pairs.clear();
        let pv = mesh.positions[v as usize];
        let edges = |t: u32| {
            let (a, b) = others(mesh.triangles[t as usize], v);
            (
                mesh.positions[a as usize] - pv,
                mesh.positions[b as usize] - pv,
            )
        };
        for (w, &t) in star.iter().enumerate() {
            let w = w as u32;
            let Some((u1, u2)) = frame else {
                self.wild.push(w);
                continue;
            };
            let (ea, eb) = edges(t);
            let angle = |e: DVec3| {
                let (x, y) = (e.dot(u1), e.dot(u2));
                (x * x + y * y > WEDGE_MIN_PROJ * WEDGE_MIN_PROJ * e.length_squared())
                    .then(|| crate::geom::fast_atan2(y, x))
            };
            let (Some(ta), Some(tb)) = (angle(ea), angle(eb)) else {
                self.wild.push(w);
                continue;
            };
            let mut width = tb - ta;
            if width > PI {
                width -= 2.0 * PI;
            } else if width <= -PI {
                width += 2.0 * PI;
            }
            // NaN fails this test too, and goes wild.
            if width
                .abs()
                .partial_cmp(&(PI - WEDGE_NEAR_HALF_TURN - 2.0 * ANGLE_ERR))
                != Some(std::cmp::Ordering::Less)
            {
                self.wild.push(w);
                continue;
            }
            let lo = ta.min(ta + width) - WEDGE_PAD - ANGLE_ERR;
            let hi = ta.max(ta + width) + WEDGE_PAD + ANGLE_ERR;
            self.intervals.push((lo, hi, w));
            if hi >= PI {
                self.intervals.push((lo - 2.0 * PI, hi - 2.0 * PI, w));
            }
            if lo <= -PI {
                self.intervals.push((lo + 2.0 * PI, hi + 2.0 * PI, w));
            }
        }
        self.intervals
            .sort_unstable_by(|x, y| x.0.total_cmp(&y.0).then(x.2.cmp(&y.2)));
        // Closed intervals overlap when the later one starts before the earlier ends.
        for i in 0..self.intervals.len() {
            let (_, hi, wi) = self.intervals[i];
            for &(lo, _, wj) in &self.intervals[i + 1..] {
                if lo > hi {
                    break;
                }
                if wi != wj {
                    self.pairs.push((wi.min(wj), wi.max(wj)));
                }
            }
        }
        for &w in &self.wild {
            for x in 0..star.len() as u32 {
                if x != w {
                    self.pairs.push((w.min(x), w.max(x)));
                }
            }
        }
        self.pairs.sort_unstable();
        self.pairs.dedup();
    }

    /// True when no two triangles of `star` meet beyond `v` or fold over an edge at `v`,
    /// so [`star_contacts`] has nothing to test there: the wedges of `star` form one ring
    /// (each edge's far corner ends one wedge and starts one other) and wind once around
    /// the plane (`u1`, `u2`), every wedge turning the same way by more than four
    /// paddings and less than a half turn.
    ///
    /// - **Beyond `v`.** The padded intervals tile the circle, and two wedges with another
    ///   between them are more than two paddings apart, so the sweep below would propose
    ///   only pairs of wedges that share an edge (which share more than `v`). The angles
    ///   are the sweep's own (the same function of the same edge), one per edge instead
    ///   of two.
    /// - **Folds.** Wedges `(a, b)` and `(b, c)` on the edge `vb` fold when `v, a, b, c`
    ///   are coplanar with `a` and `c` on one side of `vb`. The true widths of both in the
    ///   projection are in (0, π) (the computed ones are more than four paddings, each
    ///   more than an angle's error), so the projection is one-to-one on their plane and
    ///   keeps sides: `a` and `c` would project on one side of `vb`, but the two wedges
    ///   turn the same way from `vb`, so they project on opposite sides.
    /// - **Repeats.** A ring of three or more wedges has no two on the same corners (two
    ///   wedges `(a, b)`, `(b, a)` would close a ring of two, whose widths cannot add up
    ///   to a turn), and a ring of two never winds once.
    ///
    /// False for stars of more than [`RING_MAX`] wedges and wherever the sweep would call
    /// a wedge wild.
    fn one_ring(&mut self, mesh: &Mesh, v: u32, star: &[u32], u1: DVec3, u2: DVec3) -> bool {
        use std::f64::consts::{PI, TAU};
        if star.len() > RING_MAX {
            return false;
        }
        let pv = mesh.positions[v as usize];
        self.ring.clear();
        for &t in star {
            let (a, b) = others(mesh.triangles[t as usize], v);
            let e = mesh.positions[a as usize] - pv;
            let (x, y) = (e.dot(u1), e.dot(u2));
            // NaN fails too.
            let projects = x * x + y * y > WEDGE_MIN_PROJ * WEDGE_MIN_PROJ * e.length_squared();
            if !projects {
                return false;
            }
            self.ring.push((a, b, crate::geom::fast_atan2(y, x)));
        }
        let pad = WEDGE_PAD + ANGLE_ERR;
        let mut total = 0.0;
        for &(_, b, ta) in &self.ring {
            // The one wedge that starts where this one ends, and no other ending there.
            let mut starts = self.ring.iter().filter(|w| w.0 == b);
            let (Some(next), None) = (starts.next(), starts.next()) else {
                return false;
            };
            if self.ring.iter().filter(|w| w.1 == b).count() != 1 {
                return false;
            }
            let mut width = next.2 - ta;
            if width > PI {
                width -= TAU;
            } else if width <= -PI {
                width += TAU;
            }
            // NaN fails too.
            let tame = width > 4.0 * pad && width < PI - WEDGE_NEAR_HALF_TURN - 2.0 * ANGLE_ERR;
            if !tame {
                return false;
            }
            total += width;
        }
        // The widths of closed rings add up to whole turns, each ring's at least one.
        (total - TAU).abs() < 1.0
    }
}

/// An oriented box: centre, orthonormal axes, half extents (mm).
#[derive(Clone, Copy, Debug)]
struct Obb {
    center: DVec3,
    axes: [DVec3; 3],
    half: DVec3,
}

/// Per node of the hierarchy, for the self-intersection descent: 32 bytes, so that the
/// descent's node reads stay in cache (the sums its boxes are made from are passed up
/// while they are built, [`NodeStats`], not kept).
#[derive(Clone, Debug)]
struct NodeInfo {
    /// Holds at least one valid triangle.
    live: bool,
    /// Corners common to all its triangles, sorted, [`NONE`]-padded.
    common: [u32; 3],
    /// Corner count of its valid triangles.
    n: f64,
    /// Oriented bounding box of its triangles (where its axis-aligned one is loose),
    /// padded; coordinates relative to the mesh centre.
    obb: Option<Box<Obb>>,
}

/// What a node's parent needs of it to make its own box: the area of its triangles, mm²,
/// and the mean and covariance (xx, yy, zz, xy, xz, yz) of their corners.
#[derive(Clone, Copy, Debug)]
struct NodeStats {
    area: f64,
    mean: DVec3,
    cov: [f64; 6],
}

impl NodeStats {
    const ZERO: NodeStats = NodeStats {
        area: 0.0,
        mean: DVec3::ZERO,
        cov: [0.0; 6],
    };
}

/// Triangles `a` and `b` have a corner index in common: the nine comparisons, joined
/// without branches.
fn shares_any(a: [u32; 3], b: [u32; 3]) -> bool {
    let row = |v: u32| (v == b[0]) | (v == b[1]) | (v == b[2]);
    row(a[0]) | row(a[1]) | row(a[2])
}

fn shares_corner(a: &[u32; 3], b: &[u32; 3]) -> bool {
    a.iter().any(|&v| v != NONE && b.contains(&v))
}

fn intersect_common(a: &[u32; 3], b: &[u32; 3]) -> [u32; 3] {
    let mut out = [NONE; 3];
    let mut k = 0;
    for &v in a {
        if v != NONE && b.contains(&v) {
            out[k] = v;
            k += 1;
        }
    }
    out
}

/// A node gets an oriented box only where its axis-aligned one is loose: a face of the
/// latter over this many times the area of its triangles (long slanted slivers, fans).
/// Elsewhere the axis-aligned box is about as tight and cheaper. Performance only.
const LOOSE_BOX: f64 = 4.0;

/// The scan's per-node data, the mesh centre its boxes are relative to, and their pad.
struct ScanInfo {
    nodes: Vec<NodeInfo>,
    origin: DVec3,
    pad: f64,
}

impl ScanInfo {
    /// The node's oriented box, or its axis-aligned box as one.
    fn obb(&self, ni: u32, node: &Node) -> Obb {
        obb_or_box(&self.nodes[ni as usize], node, self.origin, self.pad)
    }
}

impl NodeInfo {
    const EMPTY: NodeInfo = NodeInfo {
        live: false,
        common: [NONE; 3],
        n: 0.0,
        obb: None,
    };
}

/// A node's oriented box, or its axis-aligned box (relative to `origin`, padded) as one.
fn obb_or_box(info: &NodeInfo, node: &Node, origin: DVec3, pad: f64) -> Obb {
    match &info.obb {
        Some(b) => **b,
        None => Obb {
            center: node.bbox.center() - origin,
            axes: [DVec3::X, DVec3::Y, DVec3::Z],
            half: node.bbox.size() * 0.5 + DVec3::splat(pad),
        },
    }
}

/// Common corners and, where worth it, covariance-aligned boxes, children before
/// parents. Where the nodes are in preorder (a node, its left subtree, its right subtree:
/// as `build_tree` lays them out; checked), the two subtrees of a large node are built on
/// both cores, each into its own part of the vector.
fn node_info(bvh: &Bvh, mesh: &Mesh, valid: &[bool]) -> ScanInfo {
    let bbox = mesh.bbox();
    let origin = bbox.center();
    // Lengths below SAMPLE_REL × size count as contact: the boxes are widened by that
    // much, far more than the rounding of their computation, so no touching pair is
    // pruned.
    let pad = crate::tolerance::SAMPLE_REL * bbox.diagonal();
    let mut out = ScanInfo {
        nodes: vec![NodeInfo::EMPTY; bvh.nodes.len()],
        origin,
        pad,
    };
    if !bvh.nodes.is_empty() {
        let ctx = InfoContext {
            bvh,
            mesh,
            valid,
            origin,
            pad,
            preorder: is_preorder(&bvh.nodes),
        };
        let mut pts = Vec::new();
        ctx.subtree(0, &mut out.nodes, 0, &mut pts);
    }
    out
}

/// What building the scan's node info reads.
struct InfoContext<'a> {
    bvh: &'a Bvh,
    mesh: &'a Mesh,
    valid: &'a [bool],
    origin: DVec3,
    pad: f64,
    /// The nodes are in preorder ([`is_preorder`]): a subtree is a run of them.
    preorder: bool,
}

/// Is every subtree a run of nodes: a node, then its left subtree, then its right one?
fn is_preorder(nodes: &[Node]) -> bool {
    // One past the last node of each node's subtree, children (later) before parents.
    let mut end = vec![0usize; nodes.len()];
    for i in (0..nodes.len()).rev() {
        let n = &nodes[i];
        if n.count > 0 {
            end[i] = i + 1;
            continue;
        }
        let (l, r) = (n.left as usize, n.right as usize);
        if l != i + 1 || r <= l || r >= nodes.len() || end[l] != r {
            return false;
        }
        end[i] = end[r];
    }
    end.first() == Some(&nodes.len())
}

/// Subtrees of more nodes than this are built beside their sibling.
const PARALLEL_INFO_NODES: usize = 1 << 12;

impl InfoContext<'_> {
    /// Fills node `ni`'s subtree in `out`, where `out[k]` is node `offset + k`, and returns
    /// `ni`'s sums. `pts` is scratch space.
    fn subtree(
        &self,
        ni: usize,
        out: &mut [NodeInfo],
        offset: usize,
        pts: &mut Vec<DVec3>,
    ) -> NodeStats {
        let node = &self.bvh.nodes[ni];
        let (mut me, mut stats) = (NodeInfo::EMPTY, NodeStats::ZERO);
        if node.count > 0 {
            pts.clear();
            let mut common: Option<[u32; 3]> = None;
            let tris = &self.bvh.order[node.start as usize..(node.start + node.count) as usize];
            for &t in tris {
                if !self.valid[t as usize] {
                    continue;
                }
                let mut sorted = self.mesh.triangles[t as usize];
                sorted.sort_unstable();
                if sorted[1] == sorted[0] {
                    sorted[1] = NONE;
                }
                if sorted[2] == sorted[1] || sorted[2] == sorted[0] {
                    sorted[2] = NONE;
                }
                sorted.sort_unstable();
                common = Some(common.map_or(sorted, |c| intersect_common(&c, &sorted)));
                let [a, b, c] = self.mesh.corners(t as usize).map(|q| q - self.origin);
                stats.area += 0.5 * (b - a).cross(c - a).length();
                pts.extend([a, b, c]);
            }
            if let Some(common) = common {
                me.live = true;
                me.common = common;
                me.n = pts.len() as f64;
                stats.mean = pts.iter().sum::<DVec3>() / me.n;
                for q in pts.iter() {
                    add_outer(&mut stats.cov, *q - stats.mean, 1.0 / me.n);
                }
                if self.loose(node, &stats) {
                    me.obb = Some(self.fitted_box(&stats, pts));
                }
            }
            out[ni - offset] = me;
            return stats;
        }
        let (l, r) = (node.left as usize, node.right as usize);
        let (ls, rs) = if self.preorder && r - ni > PARALLEL_INFO_NODES {
            // Preorder: the left subtree is the run [l, r) after `ni`, the right one the
            // rest of this subtree's run.
            let (_, below) = out.split_at_mut(l - offset);
            let (left_out, right_out) = below.split_at_mut(r - l);
            rayon::join(
                || self.subtree(l, left_out, l, &mut Vec::new()),
                || self.subtree(r, right_out, r, &mut Vec::new()),
            )
        } else {
            let ls = self.subtree(l, out, offset, pts);
            (ls, self.subtree(r, out, offset, pts))
        };
        pts.clear();
        let (li, ri) = (&out[l - offset], &out[r - offset]);
        match (li.live, ri.live) {
            (false, false) => {}
            (true, false) => (me.live, me.common, me.n, stats) = (true, li.common, li.n, ls),
            (false, true) => (me.live, me.common, me.n, stats) = (true, ri.common, ri.n, rs),
            (true, true) => {
                me.live = true;
                me.common = intersect_common(&li.common, &ri.common);
                stats.area = ls.area + rs.area;
                me.n = li.n + ri.n;
                stats.mean = (ls.mean * li.n + rs.mean * ri.n) / me.n;
                for (c, cs) in [(li, &ls), (ri, &rs)] {
                    let w = c.n / me.n;
                    for k in 0..6 {
                        stats.cov[k] += cs.cov[k] * w;
                    }
                    add_outer(&mut stats.cov, cs.mean - stats.mean, w);
                }
            }
        }
        if me.live && self.loose(node, &stats) {
            for (c, info) in [(l, li), (r, ri)] {
                if info.live {
                    pts.extend(obb_corners(&self.obb_of(c, info)));
                }
            }
            me.obb = Some(self.fitted_box(&stats, pts));
        }
        out[ni - offset] = me;
        stats
    }

    /// Is the node's axis-aligned box loose about its triangles (its largest face more
    /// than [`LOOSE_BOX`] times their area)?
    fn loose(&self, node: &Node, stats: &NodeStats) -> bool {
        let size = node.bbox.size();
        let face = (size.x * size.y).max(size.y * size.z).max(size.z * size.x);
        face > LOOSE_BOX * stats.area
    }

    /// The box along the covariance's axes around `pts`, padded.
    fn fitted_box(&self, stats: &NodeStats, pts: &[DVec3]) -> Box<Obb> {
        let axes = eigenvectors(stats.cov);
        let mut lo = DVec3::splat(f64::INFINITY);
        let mut hi = DVec3::splat(f64::NEG_INFINITY);
        for q in pts {
            let d = DVec3::new(q.dot(axes[0]), q.dot(axes[1]), q.dot(axes[2]));
            lo = lo.min(d);
            hi = hi.max(d);
        }
        let mid = (lo + hi) * 0.5;
        Box::new(Obb {
            center: axes[0] * mid.x + axes[1] * mid.y + axes[2] * mid.z,
            axes,
            half: (hi - lo) * 0.5 + DVec3::splat(self.pad),
        })
    }

    /// Node `ni`'s oriented box, or its axis-aligned box as one ([`ScanInfo::obb`]).
    fn obb_of(&self, ni: usize, info: &NodeInfo) -> Obb {
        obb_or_box(info, &self.bvh.nodes[ni], self.origin, self.pad)
    }
}

/// True when the corners `q` of a triangle (relative to the mesh centre) all lie beyond
/// one side of `b`.
fn triangle_outside(q: [DVec3; 3], b: &Obb) -> bool {
    (0..3).any(|k| {
        let u = b.axes[k];
        let h = b.half[k];
        let d = q.map(|p| (p - b.center).dot(u));
        d.iter().all(|&x| x > h) || d.iter().all(|&x| x < -h)
    })
}

fn add_outer(cov: &mut [f64; 6], d: DVec3, w: f64) {
    cov[0] += d.x * d.x * w;
    cov[1] += d.y * d.y * w;
    cov[2] += d.z * d.z * w;
    cov[3] += d.x * d.y * w;
    cov[4] += d.x * d.z * w;
    cov[5] += d.y * d.z * w;
}

fn obb_corners(b: &Obb) -> [DVec3; 8] {
    let [u, v, w] = [
        b.axes[0] * b.half.x,
        b.axes[1] * b.half.y,
        b.axes[2] * b.half.z,
    ];
    let c = b.center;
    [
        c - u - v - w,
        c + u - v - w,
        c - u + v - w,
        c + u + v - w,
        c - u - v + w,
        c + u - v + w,
        c - u + v + w,
        c + u + v + w,
    ]
}

/// Orthonormal eigenvectors of the symmetric matrix (xx, yy, zz, xy, xz, yz), by cyclic
/// Jacobi rotations (a fixed number of sweeps: deterministic). Any orthonormal frame is a
/// valid box frame; the eigenvectors make it tight.
fn eigenvectors(c: [f64; 6]) -> [DVec3; 3] {
    let mut a = [[c[0], c[3], c[4]], [c[3], c[1], c[5]], [c[4], c[5], c[2]]];
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _ in 0..8 {
        let mut rotated = false;
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            let apq = a[p][q];
            // A rotation by less than an ulp changes nothing: converged.
            if apq
                .abs()
                .partial_cmp(&(f64::EPSILON * (a[p][p].abs() + a[q][q].abs())))
                != Some(std::cmp::Ordering::Greater)
            {
                continue;
            }
            rotated = true;
            let theta = (a[q][q] - a[p][p]) / (2.0 * apq);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let cs = 1.0 / (t * t + 1.0).sqrt();
            let sn = t * cs;
            if !(cs.is_finite() && sn.is_finite()) {
                continue;
            }
            // A ← Jᵀ A J, V ← V J for the rotation J in the (p, q) plane.
            for k in 0..3 {
                let (akp, akq) = (a[k][p], a[k][q]);
                a[k][p] = cs * akp - sn * akq;
                a[k][q] = sn * akp + cs * akq;
            }
            for k in 0..3 {
                let (apk, aqk) = (a[p][k], a[q][k]);
                a[p][k] = cs * apk - sn * aqk;
                a[q][k] = sn * apk + cs * aqk;
            }
            for row in &mut v {
                let (vkp, vkq) = (row[p], row[q]);
                row[p] = cs * vkp - sn * vkq;
                row[q] = sn * vkp + cs * vkq;
            }
        }
        if !rotated {
            break;
        }
    }
    [0, 1, 2].map(|j| DVec3::new(v[0][j], v[1][j], v[2][j]))
}

/// Separating-axis test of two oriented boxes (Ericson, *Real-Time Collision Detection*,
/// §4.4.1): false only when an axis separates them. Edge–edge axes of nearly parallel box
/// axes are skipped (badly conditioned; skipping only keeps more pairs). NaN keeps them.
fn obb_overlap(a: &Obb, b: &Obb) -> bool {
    let mut r = [[0.0; 3]; 3];
    let mut ar = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            r[i][j] = a.axes[i].dot(b.axes[j]);
            ar[i][j] = r[i][j].abs();
        }
    }
    let d = b.center - a.center;
    let t = [d.dot(a.axes[0]), d.dot(a.axes[1]), d.dot(a.axes[2])];
    let (ea, eb) = (a.half.to_array(), b.half.to_array());
    for i in 0..3 {
        let rb = eb[0] * ar[i][0] + eb[1] * ar[i][1] + eb[2] * ar[i][2];
        if t[i].abs() > ea[i] + rb {
            return false;
        }
    }
    for j in 0..3 {
        let ra = ea[0] * ar[0][j] + ea[1] * ar[1][j] + ea[2] * ar[2][j];
        let tj = t[0] * r[0][j] + t[1] * r[1][j] + t[2] * r[2][j];
        if tj.abs() > ra + eb[j] {
            return false;
        }
    }
    for i in 0..3 {
        let (i1, i2) = ((i + 1) % 3, (i + 2) % 3);
        for j in 0..3 {
            // |a_i × b_j|² = 1 − (a_i·b_j)².
            if 1.0 - ar[i][j] * ar[i][j] < 1e-6 {
                continue;
            }
            let (j1, j2) = ((j + 1) % 3, (j + 2) % 3);
            let ra = ea[i1] * ar[i2][j] + ea[i2] * ar[i1][j];
            let rb = eb[j1] * ar[i][j2] + eb[j2] * ar[i][j1];
            if (t[i2] * r[i1][j] - t[i1] * r[i2][j]).abs() > ra + rb {
                return false;
            }
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::tritri::{fold_over_edge, meet_beyond_vertex, triangles_meet};
    use proptest::prelude::*;
    use std::time::Instant;

    fn scan(m: &Mesh) -> Vec<(usize, usize)> {
        Bvh::self_intersections(m, usize::MAX)
    }

    /// An axis-aligned cube, outward counter-clockwise faces (12 triangles).
    fn cube(min: DVec3, size: f64) -> Mesh {
        let positions = (0..8)
            .map(|i| {
                min + DVec3::new((i & 1) as f64, ((i >> 1) & 1) as f64, ((i >> 2) & 1) as f64)
                    * size
            })
            .collect();
        let quads = [
            [0, 2, 3, 1], // z = 0
            [4, 5, 7, 6], // z = 1
            [0, 1, 5, 4], // y = 0
            [2, 6, 7, 3], // y = 1
            [0, 4, 6, 2], // x = 0
            [1, 3, 7, 5], // x = 1
        ];
        let triangles = quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect();
        Mesh::new(positions, triangles)
    }

    /// The hierarchies are laid out in preorder (what the scan's node facts are built on
    /// both cores by), and a layout that is not is told apart.
    #[test]
    fn hierarchies_are_in_preorder() {
        let mut m = cube(DVec3::ZERO, 10.0);
        for _ in 0..7 {
            m = m.subdivided();
        }
        // Turned off the axes, so that some nodes' axis-aligned boxes are loose and get
        // oriented ones.
        let turn = glam::DMat3::from_axis_angle(DVec3::new(1.0, 2.0, 0.5).normalize(), 0.7);
        m.transform(turn, DVec3::ZERO);
        assert!(
            m.triangles.len() > 100_000,
            "big enough for the parallel build"
        );
        let by_boxes = Bvh::build(&m);
        let boxes = (0..m.triangles.len())
            .map(|t| triangle_box(&m, t))
            .collect();
        let order = (0..m.triangles.len() as u32).collect();
        let by_centres = morton_tree(boxes, order);
        for b in [&by_boxes, &by_centres] {
            assert!(b.nodes.len() > PARALLEL_INFO_NODES);
            assert!(is_preorder(&b.nodes));
        }
        // Built on both cores or in one pass, the scan's node facts are the same.
        let valid = vec![true; m.triangles.len()];
        let serial = {
            let bbox = m.bbox();
            let ctx = InfoContext {
                bvh: &by_centres,
                mesh: &m,
                valid: &valid,
                origin: bbox.center(),
                pad: crate::tolerance::SAMPLE_REL * bbox.diagonal(),
                preorder: false,
            };
            let mut nodes = vec![NodeInfo::EMPTY; by_centres.nodes.len()];
            ctx.subtree(0, &mut nodes, 0, &mut Vec::new());
            nodes
        };
        let parallel = node_info(&by_centres, &m, &valid).nodes;
        assert!(parallel.iter().filter(|n| n.obb.is_some()).count() > 0);
        assert_eq!(format!("{serial:?}"), format!("{parallel:?}"));
        let mut swapped = by_centres.nodes.clone();
        let root = swapped[0];
        swapped[0].left = root.right;
        swapped[0].right = root.left;
        assert!(!is_preorder(&swapped));
    }

    fn two(a: Mesh, b: &Mesh) -> Mesh {
        let mut m = a;
        m.append(b);
        m
    }

    /// A regular `n`-gon in z = `z` triangulated as a reader does: (v0, vi, vi+1).
    fn ring(n: usize, r: f64, z: f64) -> Vec<DVec3> {
        (0..n)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / n as f64;
                DVec3::new(r * a.cos(), r * a.sin(), z)
            })
            .collect()
    }

    fn fan(n: usize) -> Mesh {
        let triangles = (1..n as u32 - 1).map(|i| [0, i, i + 1]).collect();
        Mesh::new(ring(n, 50.0, 0.0), triangles)
    }

    /// A closed prism over an `n`-gon: two fan caps and a band of long side triangles.
    fn cylinder(n: usize) -> Mesh {
        let mut positions = ring(n, 50.0, 0.0);
        positions.extend(ring(n, 50.0, 80.0));
        let n = n as u32;
        let mut triangles = Vec::new();
        for i in 1..n - 1 {
            triangles.push([0, i + 1, i]); // bottom, seen from below
            triangles.push([n, n + i, n + i + 1]); // top
        }
        for i in 0..n {
            let j = (i + 1) % n;
            triangles.push([i, j, n + j]);
            triangles.push([i, n + j, n + i]);
        }
        Mesh::new(positions, triangles)
    }

    fn bear() -> Mesh {
        crate::mesh::io::load_bytes(
            crate::demo::BEAR_OBJ,
            Some(crate::mesh::io::Format::Obj),
            std::path::Path::new("bear.obj"),
        )
        .expect("demo bear loads")
    }

    #[test]
    fn fan_of_a_100k_gon_is_clean_and_fast() {
        let m = fan(100_000);
        let t0 = Instant::now();
        let pairs = Bvh::self_intersections(&m, usize::MAX);
        eprintln!("fan 100k: scan {:.3} s", t0.elapsed().as_secs_f64());
        assert!(pairs.is_empty(), "{pairs:?}");
    }

    #[test]
    fn fan_capped_cylinder_is_clean_and_fast() {
        let m = cylinder(100_000);
        let rep = crate::mesh::report::MeshReport::of(&m, false, &Default::default());
        assert!(rep.is_closed_manifold() && rep.signed_volume_mm3 > 0.0);
        let t0 = Instant::now();
        let pairs = scan(&m);
        eprintln!(
            "cylinder 2×100k fans + band: build + scan {:.3} s",
            t0.elapsed().as_secs_f64()
        );
        assert!(pairs.is_empty(), "{:?}", &pairs[..pairs.len().min(5)]);
    }

    #[test]
    fn small_flat_fans_and_prisms_are_clean() {
        for n in [3, 4, 5, 17, 40, 1000] {
            assert!(scan(&fan(n)).is_empty(), "fan {n}");
            assert!(scan(&cylinder(n)).is_empty(), "cylinder {n}");
        }
    }

    #[test]
    fn cubes_overlapping_on_a_shared_grid_are_found() {
        // Every contact lies on edges and grid lines of both: the old strict test saw none.
        let a = cube(DVec3::ZERO, 10.0);
        assert!(scan(&a).is_empty());
        let m = two(a.clone(), &cube(DVec3::splat(5.0), 10.0));
        let pairs = scan(&m);
        assert!(!pairs.is_empty());
        assert!(pairs.iter().all(|&(i, j)| i < 12 && j >= 12), "{pairs:?}");
        // Offsets along one or two axes too (coplanar overlaps).
        for off in [DVec3::new(5.0, 0.0, 0.0), DVec3::new(5.0, 5.0, 0.0)] {
            assert!(!scan(&two(a.clone(), &cube(off, 10.0))).is_empty(), "{off}");
        }
        // Limit: stops after that many.
        assert_eq!(Bvh::self_intersections(&m, 1).len(), 1);
    }

    #[test]
    fn touching_cubes_are_reported_apart_ones_not() {
        let a = cube(DVec3::ZERO, 10.0);
        let face = scan(&two(a.clone(), &cube(DVec3::new(10.0, 0.0, 0.0), 10.0)));
        assert!(!face.is_empty());
        // Along part of an edge, corners of one inside the other's edge: touching.
        let edge = scan(&two(a.clone(), &cube(DVec3::new(10.0, 10.0, 5.0), 10.0)));
        assert!(!edge.is_empty());
        // Along a whole edge through coincident corners: a pinch, like one shared corner.
        let pinch = scan(&two(a.clone(), &cube(DVec3::new(10.0, 10.0, 0.0), 10.0)));
        assert!(pinch.is_empty(), "{pinch:?}");
        // A corner of one on a face of the other.
        let corner = scan(&two(a.clone(), &cube(DVec3::new(10.0, 2.0, 2.0), 10.0)));
        assert!(!corner.is_empty());
        let apart = scan(&two(a.clone(), &cube(DVec3::new(10.001, 0.0, 0.0), 10.0)));
        assert!(apart.is_empty(), "{apart:?}");
    }

    #[test]
    fn the_parallel_build_makes_the_sequential_tree() {
        let m = bear().subdivided().subdivided();
        assert!(m.triangles.len() > 4 * PARALLEL_BUILD);
        let boxes: Vec<Aabb> = (0..m.triangles.len())
            .map(|t| Aabb::from_points(m.corners(t).iter()))
            .collect();
        let centers: Vec<DVec3> = boxes.iter().map(|b| b.center()).collect();
        let mut seq_order: Vec<u32> = (0..m.triangles.len() as u32).collect();
        let mut par_order = seq_order.clone();
        let mut seq = Vec::new();
        let n = seq_order.len();
        build_rec(&mut seq, &mut seq_order, &boxes, &centers, 0, n);
        let par = build_tree(&mut par_order, 0, &boxes, &centers);
        assert_eq!(seq_order, par_order);
        assert_same_nodes(&seq, &par);
    }

    fn assert_same_nodes(seq: &[Node], par: &[Node]) {
        assert_eq!(seq.len(), par.len());
        for (a, b) in seq.iter().zip(par) {
            assert_eq!(
                (a.left, a.right, a.start, a.count),
                (b.left, b.right, b.start, b.count)
            );
            assert_eq!((a.bbox.min, a.bbox.max), (b.bbox.min, b.bbox.max));
        }
    }

    /// The scan's Morton tree: built on all cores it is the one-thread tree; every node
    /// is the run of the order its children (or its leaf triangles) make up, in preorder,
    /// with a box holding theirs; every valid triangle is in exactly one leaf of at most
    /// [`SCAN_LEAF`], in Morton order of the centres.
    #[test]
    fn the_morton_tree_is_a_tree_over_every_triangle() {
        let m = bear().subdivided().subdivided();
        assert!(m.triangles.len() > 4 * PARALLEL_BUILD);
        let boxes: Vec<Aabb> = (0..m.triangles.len())
            .map(|t| triangle_box(&m, t))
            .collect();
        // Every third triangle left out, as the scan leaves out invalid ones.
        let order: Vec<u32> = (0..m.triangles.len() as u32)
            .filter(|t| t % 3 != 1)
            .collect();
        let tree = morton_tree(boxes.clone(), order.clone());
        let mut sorted = tree.order.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, order, "a permutation of the triangles it was given");
        assert!(is_preorder(&tree.nodes));
        // The serial build of the whole.
        let cb = order.iter().fold(Aabb::EMPTY, |mut b, &t| {
            b.grow(boxes[t as usize].center());
            b
        });
        let size = cb.size();
        let code = |t: u32| {
            let q =
                (boxes[t as usize].center() - cb.min) * (DVec3::splat((1u64 << 21) as f64) / size);
            let c = |x: f64| (x as u64).min((1 << 21) - 1);
            morton3(c(q.x), c(q.y), c(q.z))
        };
        let codes: Vec<u64> = tree.order.iter().map(|&t| code(t)).collect();
        assert!(codes.windows(2).all(|w| w[0] <= w[1]), "in Morton order");
        let mut serial = Vec::new();
        let sorted = Sorted {
            codes: &codes,
            order: &tree.order,
            boxes: &boxes,
        };
        morton_rec(&mut serial, &sorted, 0, codes.len());
        assert_same_nodes(&serial, &tree.nodes);
        // Ranges and boxes.
        let within = |outer: &Aabb, inner: &Aabb| {
            outer.min.cmple(inner.min).all() && outer.max.cmpge(inner.max).all()
        };
        let mut leaf_sum = 0;
        for nd in &tree.nodes {
            if nd.count > 0 {
                assert!(nd.count as usize <= SCAN_LEAF);
                leaf_sum += nd.count as usize;
                for &t in &tree.order[nd.start as usize..(nd.start + nd.count) as usize] {
                    assert!(within(&nd.bbox, &boxes[t as usize]));
                }
            } else {
                let (l, r) = (
                    &tree.nodes[nd.left as usize],
                    &tree.nodes[nd.right as usize],
                );
                assert_eq!(l.start, nd.start);
                assert!(r.start > l.start);
                assert!(within(&nd.bbox, &l.bbox) && within(&nd.bbox, &r.bbox));
            }
        }
        assert_eq!(leaf_sum, order.len(), "every triangle in one leaf");
    }

    #[test]
    fn solids_pinched_at_one_coincident_point_are_clean() {
        // Two cubes touching corner to corner through distinct vertices at (10, 10, 10): the
        // pinch a Boolean rebuild leaves. Pushed 1 mm further into each other, they cross.
        let a = cube(DVec3::ZERO, 10.0);
        assert!(scan(&two(a.clone(), &cube(DVec3::splat(10.0), 10.0))).is_empty());
        assert!(!scan(&two(a.clone(), &cube(DVec3::splat(9.0), 10.0))).is_empty());
        // The same, with the second one's corner at the first one's but reversed (a cube
        // turned inside out is still a surface through that point): still only the point.
        let mut b = cube(DVec3::splat(10.0), 10.0);
        b.triangles.iter_mut().for_each(|t| t.swap(1, 2));
        assert!(scan(&two(a, &b)).is_empty());
    }

    #[test]
    fn the_repaired_panda_is_clean() {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../tests/data/panda_lowpoly_panda3d_1798t.stl");
        let m = crate::mesh::io::load(&p).expect("test model loads");
        assert!(!scan(&m).is_empty());
        let opts = crate::repair::RepairOptions {
            repair: true,
            solidify_voxels: None,
        };
        let (r, _) = crate::repair::repair(&m, opts, &Default::default()).expect("repair");
        let pairs = scan(&r);
        assert!(pairs.is_empty(), "{pairs:?}");
    }

    #[test]
    fn pairs_on_a_shared_edge_only_count_when_folded() {
        let edge = |c: DVec3| {
            Mesh::new(
                vec![DVec3::ZERO, DVec3::X, DVec3::new(0.3, 1.0, 0.0), c],
                vec![[0, 1, 2], [1, 0, 3]],
            )
        };
        // Flat (dihedral 180°), sharp, nearly closed: fine.
        assert!(scan(&edge(DVec3::new(0.6, -1.0, 0.0))).is_empty());
        assert!(scan(&edge(DVec3::new(0.6, 0.2, 1.0))).is_empty());
        assert!(scan(&edge(DVec3::new(0.6, 1.0, 1e-9))).is_empty());
        // Folded onto each other: found.
        assert_eq!(scan(&edge(DVec3::new(0.6, 0.5, 0.0))), vec![(0, 1)]);
        // A duplicated face (either orientation).
        let mut d = edge(DVec3::new(0.6, -1.0, 0.0));
        d.triangles.push([2, 1, 0]);
        assert_eq!(scan(&d), vec![(0, 2)]);
    }

    /// A flat star of `k` wedges around vertex 0, plus `extra` triangles on new vertices
    /// that share only vertex 0 with it.
    fn star(k: usize, lift: f64, extra: &[[DVec3; 2]]) -> Mesh {
        let mut positions = vec![DVec3::ZERO];
        positions.extend(ring(k, 10.0, 0.0).into_iter().enumerate().map(|(i, p)| {
            // Alternately up and down: a saddle, not a plane, when `lift` ≠ 0.
            p + DVec3::Z * if i % 2 == 0 { lift } else { -lift }
        }));
        let k = k as u32;
        let mut triangles: Vec<[u32; 3]> = (0..k).map(|i| [0, 1 + i, 1 + (i + 1) % k]).collect();
        for [a, b] in extra {
            let i = positions.len() as u32;
            positions.push(*a);
            positions.push(*b);
            triangles.push([0, i, i + 1]);
        }
        Mesh::new(positions, triangles)
    }

    #[test]
    fn star_with_a_folded_wedge_is_found() {
        for k in [8, 24, 200] {
            for lift in [0.0, 2.0] {
                assert!(scan(&star(k, lift, &[])).is_empty(), "k {k} lift {lift}");
            }
            let w = std::f64::consts::TAU / k as f64;
            let dir = |a: f64| DVec3::new(a.cos(), a.sin(), 0.0);
            // A wedge lying flat inside wedges 2 and 3 (coplanar overlap).
            let flat = star(k, 0.0, &[[dir(2.2 * w) * 5.0, dir(3.5 * w) * 5.0]]);
            let pairs = scan(&flat);
            assert!(pairs.contains(&(2, k)), "k {k}: {pairs:?}");
            assert!(pairs.contains(&(3, k)), "k {k}: {pairs:?}");
            // A wedge piercing the star's plane along a ray inside wedge 5.
            let ray = dir(5.5 * w);
            let across = star(
                k,
                0.0,
                &[[
                    ray * 3.0 + DVec3::Z,
                    ray * 3.0 - DVec3::Z + dir(5.5 * w + 1.5) * 0.01,
                ]],
            );
            let pairs = scan(&across);
            assert!(pairs.contains(&(5, k)), "k {k}: {pairs:?}");
            // The same wedge above the star touches it only at vertex 0.
            let above = star(
                k,
                0.0,
                &[[ray * 3.0 + DVec3::Z, ray * 3.0 + DVec3::Z * 2.0]],
            );
            assert!(scan(&above).is_empty(), "k {k}");
            // Touching along an edge ray of the star from vertex 0 is contact too.
            let along = star(
                k,
                0.0,
                &[[dir(4.0 * w) * 3.0, dir(4.0 * w) * 3.0 + DVec3::Z]],
            );
            assert!(!scan(&along).is_empty(), "k {k}");
        }
    }

    #[test]
    fn demo_bear_is_clean_and_its_subdivision_too() {
        let m = bear();
        assert_eq!(m.triangles.len(), 27648);
        let t0 = Instant::now();
        assert!(scan(&m).is_empty());
        eprintln!("bear 27k: {:.3} s", t0.elapsed().as_secs_f64());
        let s = m.subdivided();
        let t0 = Instant::now();
        assert!(scan(&s).is_empty());
        eprintln!("bear subdivided 111k: {:.3} s", t0.elapsed().as_secs_f64());
    }

    #[test]
    fn test_models_known_defects() {
        let data = |f: &str| {
            let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../tests/data")
                .join(f);
            crate::mesh::io::load(&p).expect("test model loads")
        };
        for (f, defective) in [
            ("bull_cgal_12396t.stl", true),
            ("camel_cgal_19536t.stl", true),
            ("panda_lowpoly_panda3d_1798t.stl", true),
            ("triceratops_cgal_5660t.stl", false),
            ("dino_cgal_7828t.stl", false),
        ] {
            let pairs = scan(&data(f));
            eprintln!("{f}: {} pairs", pairs.len());
            assert_eq!(!pairs.is_empty(), defective, "{f}: {}", pairs.len());
        }
    }

    #[test]
    fn odd_input_does_not_panic() {
        let mut m = cube(DVec3::ZERO, 1.0);
        // Degenerate triangles: repeated index, collinear, a point.
        m.positions.push(DVec3::new(0.5, 0.0, 0.0));
        m.positions.push(DVec3::new(0.5, 0.0, 0.0));
        m.triangles.push([0, 0, 1]);
        m.triangles.push([0, 8, 1]);
        m.triangles.push([8, 9, 8]);
        let _ = scan(&m);
        m.positions[3] = DVec3::NAN;
        let _ = scan(&m);
        let empty = Mesh::default();
        assert!(scan(&empty).is_empty());
        // Indices out of range are skipped.
        m.triangles.push([0, 1, 99]);
        let _ = Bvh::self_intersections(&m, 10);
    }

    // ---- exact integer references ----

    type P = [i64; 3];

    fn sub(a: P, b: P) -> [i128; 3] {
        [0, 1, 2].map(|k| (a[k] - b[k]) as i128)
    }
    fn cross(a: [i128; 3], b: [i128; 3]) -> [i128; 3] {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    }
    fn dot(a: [i128; 3], b: [i128; 3]) -> i128 {
        a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    }
    fn f(p: P) -> DVec3 {
        DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)
    }
    fn collinear(t: [P; 3]) -> bool {
        cross(sub(t[1], t[0]), sub(t[2], t[0])) == [0; 3]
    }

    /// Closed non-degenerate triangles meet unless a separating axis shows a gap; the
    /// candidate axes (both normals, the nine edge–edge crosses, and the in-plane edge
    /// normals for coplanar pairs) are complete for two triangles.
    fn ref_meet(t: [P; 3], u: [P; 3]) -> bool {
        let edges = |x: [P; 3]| [0, 1, 2].map(|i| sub(x[(i + 1) % 3], x[i]));
        let (et, eu) = (edges(t), edges(u));
        let (nt, nu) = (cross(et[0], et[1]), cross(eu[0], eu[1]));
        let mut axes = vec![nt, nu];
        for i in 0..3 {
            for j in 0..3 {
                axes.push(cross(et[i], eu[j]));
            }
            axes.push(cross(nt, et[i]));
            axes.push(cross(nu, eu[i]));
        }
        let span = |x: [P; 3], a: [i128; 3]| {
            let d = x.map(|p| dot(p.map(|c| c as i128), a));
            (
                d.into_iter().min().unwrap_or(0),
                d.into_iter().max().unwrap_or(0),
            )
        };
        !axes.into_iter().filter(|a| *a != [0; 3]).any(|a| {
            let ((t0, t1), (u0, u1)) = (span(t, a), span(u, a));
            t1 < u0 || u1 < t0
        })
    }

    /// `x` in the closed wedge spanned by `e1`, `e2` (not parallel), apex excluded.
    fn in_cone(x: [i128; 3], e1: [i128; 3], e2: [i128; 3]) -> bool {
        let n = cross(e1, e2);
        x != [0; 3] && dot(n, x) == 0 && dot(cross(e1, x), n) >= 0 && dot(cross(x, e2), n) >= 0
    }

    /// Triangles (v, a, b) and (v, c, d) meet beyond v: their wedges share a ray. On
    /// different planes the wedges can only share a ray of the planes' common line.
    fn ref_beyond(v: P, a: P, b: P, c: P, d: P) -> bool {
        let (e1, e2, f1, f2) = (sub(a, v), sub(b, v), sub(c, v), sub(d, v));
        let line = cross(cross(e1, e2), cross(f1, f2));
        if line == [0; 3] {
            in_cone(e1, f1, f2) || in_cone(e2, f1, f2) || in_cone(f1, e1, e2) || in_cone(f2, e1, e2)
        } else {
            let neg = line.map(|c| -c);
            (in_cone(line, e1, e2) && in_cone(line, f1, f2))
                || (in_cone(neg, e1, e2) && in_cone(neg, f1, f2))
        }
    }

    fn ref_fold(u: P, w: P, a: P, b: P) -> bool {
        let (e, ea, eb) = (sub(w, u), sub(a, u), sub(b, u));
        dot(cross(e, ea), eb) == 0 && dot(cross(e, ea), cross(e, eb)) > 0
    }

    fn pt(r: i64) -> impl Strategy<Value = P> {
        prop::array::uniform3(-r..=r)
    }
    fn tri(r: i64) -> impl Strategy<Value = [P; 3]> {
        prop::array::uniform3(pt(r)).prop_filter("non-degenerate", |t| !collinear(*t))
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(3000))]

        /// Stars of 3 to 14 wedges around vertex 0: a ring of neighbours at increasing
        /// angles (gaps down to nothing), lifted off the plane (up to steep cones) or
        /// left on it (so that wedges lie in one plane, where folds are decided), some
        /// neighbours swapped (pleats), the star listed in any order, and sometimes a
        /// stray wedge through vertex 0. Wherever `one_ring` says there is nothing to
        /// test, the sweep proposes only wedges that share an edge, and the exact tests
        /// find no pair that meets beyond vertex 0 and none folded over an edge.
        #[test]
        fn one_ring_is_right_to_skip_the_star(
            gaps in prop::collection::vec(0.0f64..1.0, 3..15),
            lifts in prop::collection::vec(prop_oneof![Just(0.0), -3.0f64..3.0], 15),
            swap in (any::<bool>(), 0usize..15),
            order in any::<prop::sample::Index>(),
            stray in prop::option::of((0usize..15, 0usize..15)),
        ) {
            let k = gaps.len();
            let total: f64 = gaps.iter().sum::<f64>().max(1e-12);
            let mut angle = 0.0f64;
            let mut positions = vec![DVec3::ZERO];
            for (i, g) in gaps.iter().enumerate() {
                positions.push(DVec3::new(angle.cos(), angle.sin(), lifts[i]));
                angle += std::f64::consts::TAU * g / total;
            }
            if swap.0 {
                let i = 1 + swap.1 % k;
                positions.swap(i, 1 + i % k);
            }
            let mut triangles: Vec<[u32; 3]> =
                (0..k as u32).map(|i| [0, 1 + i, 1 + (i + 1) % k as u32]).collect();
            if let Some((a, b)) = stray {
                let (a, b) = (1 + (a % k) as u32, 1 + (b % k) as u32);
                if a != b {
                    triangles.push([0, b, a]);
                }
            }
            let shift = order.index(triangles.len());
            triangles.rotate_left(shift);
            let mesh = Mesh::new(positions, triangles);
            let star: Vec<u32> = (0..mesh.triangles.len() as u32).collect();
            let mut w = WedgeSweep::default();
            let frame = star_frame(&mesh, 0, &star);
            let Some((u1, u2)) = frame else {
                return Ok(());
            };
            if w.one_ring(&mesh, 0, &star, u1, u2) {
                w.sweep(&mesh, 0, &star, frame);
                for &(x, y) in &w.pairs {
                    let (t, u) = (star[x as usize], star[y as usize]);
                    prop_assert!(
                        shared_corners(mesh.triangles[t as usize], mesh.triangles[u as usize]) >= 2,
                        "the sweep proposes wedges {} and {} of {:?}", t, u, mesh.triangles
                    );
                }
                if let Some((ti, tj)) = first_meeting_pair_at_0(&mesh) {
                    prop_assert!(false, "{:?} and {:?} of a ring meet", ti, tj);
                }
            }
        }
    }

    /// The first pair of triangles of a star around vertex 0 that meet beyond it or fold
    /// over an edge at it, by the exact predicates (a repeated face counts as meeting).
    fn first_meeting_pair_at_0(mesh: &Mesh) -> Option<([u32; 3], [u32; 3])> {
        let p = |v: u32| mesh.positions[v as usize];
        for (i, &ti) in mesh.triangles.iter().enumerate() {
            for &tj in &mesh.triangles[i + 1..] {
                let hit = match shared_corners(ti, tj) {
                    1 => {
                        let ((a, b), (c, d)) = (others(ti, 0), others(tj, 0));
                        tritri::meet_beyond_vertex(p(0), p(a), p(b), p(c), p(d))
                    }
                    2 => {
                        let w = ti.into_iter().find(|&x| x != 0 && tj.contains(&x));
                        let w = w.unwrap_or(0);
                        let third =
                            |t: [u32; 3]| t.into_iter().find(|&x| x != 0 && x != w).unwrap_or(0);
                        tritri::fold_over_edge(p(0), p(w), p(third(ti)), p(third(tj)))
                    }
                    _ => true,
                };
                if hit {
                    return Some((ti, tj));
                }
            }
        }
        None
    }

    /// Flat rings (every corner in one plane, so folds are decided exactly) with a wedge at
    /// either end of what `one_ring` takes: a narrow one 1e-5 rad above and below four
    /// paddings (the arctangent is near exact there), a wide one 1e-4 rad (more than its
    /// error) inside and past the half-turn margin. Where it says one ring, no pair of the
    /// star meets beyond the vertex or folds over an edge.
    #[test]
    fn rings_at_the_edges_of_tame() {
        use std::f64::consts::PI;
        let pad = WEDGE_PAD + ANGLE_ERR;
        let wide = PI - WEDGE_NEAR_HALF_TURN - 2.0 * ANGLE_ERR;
        // (the angles of the ring's corners, accepted?)
        let cases = [
            (vec![0.0, 4.0 * pad + 1e-5, 2.0, 4.0], true),
            (vec![0.0, 4.0 * pad - 1e-5, 2.0, 4.0], false),
            (vec![0.0, wide - 1e-4, 4.0], true),
            (vec![0.0, wide + 1e-4, 4.0], false),
        ];
        for (angles, want) in cases {
            let k = angles.len();
            let mut positions = vec![DVec3::ZERO];
            positions.extend(
                angles
                    .iter()
                    .map(|a: &f64| DVec3::new(a.cos(), a.sin(), 0.0)),
            );
            let triangles: Vec<[u32; 3]> = (0..k as u32)
                .map(|i| [0, 1 + i, 1 + (i + 1) % k as u32])
                .collect();
            let mesh = Mesh::new(positions, triangles);
            let star: Vec<u32> = (0..k as u32).collect();
            let Some((u1, u2)) = star_frame(&mesh, 0, &star) else {
                panic!("a flat ring has a plane");
            };
            let ring = WedgeSweep::default().one_ring(&mesh, 0, &star, u1, u2);
            assert_eq!(ring, want, "{angles:?}");
            if !ring {
                continue;
            }
            if let Some((ti, tj)) = first_meeting_pair_at_0(&mesh) {
                panic!("{ti:?} and {tj:?} of {angles:?} meet");
            }
        }
    }

    #[test]
    fn an_even_flat_ring_needs_no_sweep() {
        for k in [3usize, 6, 24] {
            let mut positions = vec![DVec3::ZERO];
            for i in 0..k {
                let a = std::f64::consts::TAU * i as f64 / k as f64;
                positions.push(DVec3::new(a.cos(), a.sin(), 0.1));
            }
            let triangles = (0..k as u32)
                .map(|i| [0, 1 + i, 1 + (i + 1) % k as u32])
                .collect();
            let mesh = Mesh::new(positions, triangles);
            let star: Vec<u32> = (0..k as u32).collect();
            let Some((u1, u2)) = star_frame(&mesh, 0, &star) else {
                panic!("a ring has a plane");
            };
            assert!(
                WedgeSweep::default().one_ring(&mesh, 0, &star, u1, u2),
                "k {k}"
            );
            // Two rings winding once each (a vertex pinched between two cones) are not one.
            let mut twice = mesh.clone();
            let n = twice.positions.len() as u32;
            for i in 1..=k {
                let p = twice.positions[i];
                twice.positions.push(DVec3::new(p.x, p.y, -p.z));
            }
            for i in 0..k as u32 {
                twice.triangles.push([0, n + i, n + (i + 1) % k as u32]);
            }
            let star: Vec<u32> = (0..2 * k as u32).collect();
            let Some((u1, u2)) = star_frame(&twice, 0, &star) else {
                panic!("the rings have a plane");
            };
            assert!(
                !WedgeSweep::default().one_ring(&twice, 0, &star, u1, u2),
                "k {k}"
            );
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]

        #[test]
        fn closed_test_matches_separating_axes(
            t in tri(1000), u in tri(1000), small_t in tri(2), small_u in tri(2)
        ) {
            // Generic positions (wide grid) and degenerate-rich ones (tiny grid).
            for (t, u) in [(t, u), (small_t, small_u)] {
                let want = ref_meet(t, u);
                prop_assert_eq!(triangles_meet(t.map(f), u.map(f)), want);
                prop_assert_eq!(triangles_cross(u.map(f), t.map(f)), want);
            }
        }

        #[test]
        fn wedge_test_matches_cones(
            big in prop::array::uniform5(pt(1000)), small in prop::array::uniform5(pt(2))
        ) {
            for [v, a, b, c, d] in [big, small] {
                prop_assume!(!collinear([v, a, b]) && !collinear([v, c, d]));
                let want = ref_beyond(v, a, b, c, d);
                prop_assert_eq!(meet_beyond_vertex(f(v), f(a), f(b), f(c), f(d)), want);
                prop_assert_eq!(meet_beyond_vertex(f(v), f(d), f(c), f(b), f(a)), want);
            }
        }

        #[test]
        fn fold_test_matches_reference(q in prop::array::uniform4(pt(2))) {
            let [u, w, a, b] = q;
            prop_assume!(!collinear([u, w, a]) && !collinear([u, w, b]));
            prop_assert_eq!(fold_over_edge(f(u), f(w), f(a), f(b)), ref_fold(u, w, a, b));
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        /// Whole scans of random soups (a few shared points, so stars of 20+ wedges take
        /// the angular sweep) against all pairs decided by the references.
        #[test]
        fn scan_matches_brute_force(
            pool in prop::collection::vec(pt(3), 9..12),
            picks in prop::collection::vec(prop::array::uniform3(0usize..100), 60..90)
        ) {
            let n = pool.len();
            let tris: Vec<[u32; 3]> = picks
                .into_iter()
                .map(|p| p.map(|i| (i % n) as u32))
                .filter(|t| !collinear(t.map(|i| pool[i as usize])))
                .collect();
            let mesh = Mesh::new(pool.iter().map(|&p| f(p)).collect(), tris.clone());
            // The scan compares corners by position: so does the reference.
            let first = |v: u32| pool.iter().position(|&q| q == pool[v as usize]).unwrap_or(0) as u32;
            let tris: Vec<[u32; 3]> = tris.iter().map(|t| t.map(first)).collect();
            let mut want = Vec::new();
            for i in 0..tris.len() {
                for j in i + 1..tris.len() {
                    let (ti, tj) = (tris[i], tris[j]);
                    let p = |v: u32| pool[v as usize];
                    let hit = match shared_corners(ti, tj) {
                        0 => ref_meet(ti.map(p), tj.map(p)),
                        1 => {
                            let v = ti.into_iter().find(|x| tj.contains(x)).unwrap_or(0);
                            let ((a, b), (c, d)) = (others(ti, v), others(tj, v));
                            ref_beyond(p(v), p(a), p(b), p(c), p(d))
                        }
                        2 => {
                            let s: Vec<u32> = ti.into_iter().filter(|x| tj.contains(x)).collect();
                            let a = ti.into_iter().find(|x| !s.contains(x)).unwrap_or(0);
                            let b = tj.into_iter().find(|x| !s.contains(x)).unwrap_or(0);
                            ref_fold(p(s[0]), p(s[1]), p(a), p(b))
                        }
                        _ => true,
                    };
                    if hit {
                        want.push((i, j));
                    }
                }
            }
            prop_assert_eq!(scan(&mesh), want);
        }
    }
}
