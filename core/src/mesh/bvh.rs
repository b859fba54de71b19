//! A bounding-volume hierarchy over a mesh's triangles: ray casts, inside tests and the
//! self-intersection scan.

use glam::DVec3;

use super::Mesh;
use crate::geom::Aabb;

#[derive(Clone, Debug)]
struct Node {
    bbox: Aabb,
    /// Leaf: `start..start+count` into `order`; inner: children at `left`, `left + 1`… no:
    /// inner nodes store `left` and `right` explicitly.
    left: u32,
    right: u32,
    start: u32,
    count: u32,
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
        let tri_boxes: Vec<Aabb> = (0..mesh.triangles.len())
            .map(|t| Aabb::from_points(mesh.corners(t).iter()))
            .collect();
        let centers: Vec<DVec3> = tri_boxes.iter().map(|b| b.center()).collect();
        let mut order: Vec<u32> = (0..mesh.triangles.len() as u32).collect();
        let mut nodes = Vec::with_capacity(2 * mesh.triangles.len() / LEAF + 1);
        if !order.is_empty() {
            build_rec(
                &mut nodes,
                &mut order,
                &tri_boxes,
                &centers,
                0,
                mesh.triangles.len(),
            );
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

    /// Pairs of triangles `(i, j)`, `i < j`, sharing no vertex, whose interiors cross.
    /// Stops after `limit` pairs.
    pub fn self_intersections(&self, mesh: &Mesh, limit: usize) -> Vec<(usize, usize)> {
        let mut out = Vec::new();
        if self.nodes.is_empty() {
            return out;
        }
        let mut stack = Vec::new();
        for i in 0..mesh.triangles.len() {
            let bi = self.tri_boxes[i];
            let ti = mesh.triangles[i];
            let ci = mesh.corners(i);
            stack.clear();
            stack.push(0usize);
            while let Some(ni) = stack.pop() {
                let n = &self.nodes[ni];
                if !n.bbox.overlaps(&bi) {
                    continue;
                }
                if n.count > 0 {
                    for &j in &self.order[n.start as usize..(n.start + n.count) as usize] {
                        let j = j as usize;
                        if j <= i || !self.tri_boxes[j].overlaps(&bi) {
                            continue;
                        }
                        let tj = mesh.triangles[j];
                        if ti.iter().any(|v| tj.contains(v)) {
                            continue;
                        }
                        if triangles_cross(ci, mesh.corners(j)) {
                            out.push((i, j));
                            if out.len() >= limit {
                                return out;
                            }
                        }
                    }
                } else {
                    stack.push(n.left as usize);
                    stack.push(n.right as usize);
                }
            }
        }
        out
    }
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

/// True when segment `pq` passes through the interior of triangle `abc` (proper crossing).
fn segment_crosses_triangle(p: DVec3, q: DVec3, a: DVec3, b: DVec3, c: DVec3) -> bool {
    let n = (b - a).cross(c - a);
    let dp = n.dot(p - a);
    let dq = n.dot(q - a);
    if dp == 0.0 || dq == 0.0 || (dp > 0.0) == (dq > 0.0) {
        return false;
    }
    let x = p + (q - p) * (dp / (dp - dq));
    let s1 = (b - a).cross(x - a).dot(n);
    let s2 = (c - b).cross(x - b).dot(n);
    let s3 = (a - c).cross(x - c).dot(n);
    (s1 > 0.0 && s2 > 0.0 && s3 > 0.0) || (s1 < 0.0 && s2 < 0.0 && s3 < 0.0)
}

/// True when two triangles (sharing no vertex) properly intersect: an edge of one passes
/// through the interior of the other.
pub fn triangles_cross(t: [DVec3; 3], u: [DVec3; 3]) -> bool {
    for k in 0..3 {
        if segment_crosses_triangle(t[k], t[(k + 1) % 3], u[0], u[1], u[2])
            || segment_crosses_triangle(u[k], u[(k + 1) % 3], t[0], t[1], t[2])
        {
            return true;
        }
    }
    false
}
