//! The exact wall proof (SPEC §2.7): no triangle of a part enters a solid cylinder around
//! the connector's axis, so the hole (or the bolt) plus its wall lies inside (or outside)
//! the part — decided per triangle, not by sampled rays, so no thin feature slips between
//! the samples.
//!
//! The cylinder is `{ p : 0 ≤ (p − o)·d ≤ z1, |(p − o) − ((p − o)·d) d| ≤ r }`. A triangle
//! enters it when the triangle, clipped to the slab `0 ≤ z ≤ z1`, comes within `r` of the
//! axis: its projection onto the plane ⟂ d (a convex polygon) contains the axis or has an
//! edge within `r` of it. Touching counts as entering. Triangles lying in the cut plane
//! (every corner within `plane_tol_mm` of z = 0: the cut face the connector stands on)
//! are not obstacles.

use glam::{DVec2, DVec3};

use crate::geom::{Aabb, PlaneFrame};
use crate::mesh::Mesh;

/// A solid cylinder on a cut face: axis from `origin` along unit `dir`, heights
/// `0..=height_mm`, radius `radius_mm`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cylinder {
    /// The axis starts here, on the cut face, mm.
    pub origin: DVec3,
    /// Unit axis direction.
    pub dir: DVec3,
    /// Radius, mm.
    pub radius_mm: f64,
    /// Height, mm (≥ 0).
    pub height_mm: f64,
}

impl Cylinder {
    /// The box around the cylinder, mm.
    pub fn bounds(&self) -> Aabb {
        let a = self.origin;
        let b = self.origin + self.dir * self.height_mm;
        let r = DVec3::splat(self.radius_mm);
        Aabb {
            min: a.min(b) - r,
            max: a.max(b) + r,
        }
    }
}

/// The triangles of `mesh` whose boxes meet the box around `cyl`: the only ones that can
/// enter it, or any smaller cylinder on the same axis. One pass over the triangles (no
/// hierarchy to build: the connector asks a few dozen questions of one small region).
pub fn candidates(mesh: &Mesh, cyl: &Cylinder) -> Vec<usize> {
    use rayon::prelude::*;
    let b = cyl.bounds();
    // A byte per vertex, then three bytes per triangle: the triangles' corners are read
    // from a table a twenty-fourth the size of the positions.
    let codes = outcodes(&mesh.positions, &b, |_| 0);
    (0..mesh.triangles.len())
        .into_par_iter()
        .with_min_len(1 << 14)
        .filter(|&t| codes_meet_box(&codes, mesh.triangles[t]))
        .collect()
}

/// Bits of an [`outcodes`] byte saying where a vertex lies outside the box: bit 2k below
/// it along axis k, bit 2k + 1 above it. The last two bits are the caller's.
pub const OUTSIDE_BITS: u8 = 0b0011_1111;

/// Per vertex (on both cores), where it lies outside `b` ([`OUTSIDE_BITS`]), or-ed with
/// `extra(p)` (which must keep to the two high bits).
pub fn outcodes(positions: &[DVec3], b: &Aabb, extra: impl Fn(DVec3) -> u8 + Sync) -> Vec<u8> {
    use rayon::prelude::*;
    positions
        .par_iter()
        .with_min_len(1 << 14)
        .map(|&p| {
            let below = p.cmplt(b.min).bitmask() as u8;
            let above = p.cmpgt(b.max).bitmask() as u8;
            let mut code = 0;
            for k in 0..3 {
                code |= ((below >> k) & 1) << (2 * k) | ((above >> k) & 1) << (2 * k + 1);
            }
            code | extra(p)
        })
        .collect()
}

/// Does the box of the triangle with these corners meet the box `codes` were made for
/// ([`outcodes`]; touching counts)? Exactly when no axis has all three corners below the
/// box, or all three above it — the same answer as [`corners_meet_box`].
pub fn codes_meet_box(codes: &[u8], tri: [u32; 3]) -> bool {
    let code = |v: u32| codes.get(v as usize).copied().unwrap_or(OUTSIDE_BITS);
    code(tri[0]) & code(tri[1]) & code(tri[2]) & OUTSIDE_BITS == 0
}

/// Does the box of triangle `t` meet `b` (touching counts)?
pub fn triangle_meets_box(mesh: &Mesh, t: usize, b: &Aabb) -> bool {
    corners_meet_box(mesh.corners(t), b)
}

/// Does the box of the triangle with corners `c` meet `b` (touching counts)?
pub fn corners_meet_box([p, q, r]: [DVec3; 3], b: &Aabb) -> bool {
    let lo = p.min(q).min(r);
    let hi = p.max(q).max(r);
    lo.cmple(b.max).all() && hi.cmpge(b.min).all()
}

/// The triangles among `cands` (see [`candidates`]) that enter `cyl` (sorted), ignoring
/// those in the cut plane.
pub fn obstacles(mesh: &Mesh, cands: &[usize], cyl: &Cylinder, plane_tol_mm: f64) -> Vec<usize> {
    let frame = PlaneFrame::new(cyl.origin, cyl.dir);
    let mut out: Vec<usize> = cands
        .iter()
        .copied()
        .filter(|&t| {
            let c = mesh.corners(t);
            let local = c.map(|p| {
                let d = p - frame.origin;
                DVec3::new(d.dot(frame.u), d.dot(frame.v), d.dot(frame.n))
            });
            !local.iter().all(|q| q.z.abs() <= plane_tol_mm)
                && enters(local, cyl.radius_mm, cyl.height_mm)
        })
        .collect();
    out.sort_unstable();
    out
}

/// True when no triangle among `cands` (outside the cut plane) enters `cyl`.
pub fn is_clear(mesh: &Mesh, cands: &[usize], cyl: &Cylinder, plane_tol_mm: f64) -> bool {
    obstacles(mesh, cands, cyl, plane_tol_mm).is_empty()
}

/// The greatest height in `0..=max_mm` (to `precision_mm`) up to which the cylinder of
/// `radius_mm` on the axis stays clear of `mesh`; 0 when even the face's own rim is in
/// the way. A bisection on [`is_clear`], which is monotone in the height. `cands` must
/// cover the cylinder of `max_mm` ([`candidates`]).
#[allow(clippy::too_many_arguments)]
pub fn free_height(
    mesh: &Mesh,
    cands: &[usize],
    origin: DVec3,
    dir: DVec3,
    radius_mm: f64,
    max_mm: f64,
    plane_tol_mm: f64,
    precision_mm: f64,
) -> f64 {
    // Only the triangles that could stop this cylinder, once.
    let cyl = |h: f64| Cylinder {
        origin,
        dir,
        radius_mm,
        height_mm: h,
    };
    let near = obstacles(mesh, cands, &cyl(max_mm), plane_tol_mm);
    if near.is_empty() {
        return max_mm;
    }
    let clear = |h: f64| is_clear(mesh, &near, &cyl(h), plane_tol_mm);
    let (mut lo, mut hi) = (0.0, max_mm);
    if !clear(lo) {
        return 0.0;
    }
    while hi - lo > precision_mm {
        let mid = 0.5 * (lo + hi);
        if clear(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// Does the triangle `t` (in the cylinder's frame: axis = z) meet the solid cylinder of
/// radius `r` over `0 ≤ z ≤ h`?
fn enters(t: [DVec3; 3], r: f64, h: f64) -> bool {
    // The clipped polygon lies in the triangle's box: a box above or below the slab, or
    // farther than r from the axis, answers at once (most candidates).
    let lo = t[0].min(t[1]).min(t[2]);
    let hi = t[0].max(t[1]).max(t[2]);
    if hi.z < 0.0 || lo.z > h {
        return false;
    }
    let nearest = DVec2::ZERO.clamp(lo.truncate(), hi.truncate());
    if nearest.length_squared() > r * r {
        return false;
    }
    enters_clipped(t, r, h)
}

/// [`enters`] without its early answers: the slab clip and the polygon's distance.
fn enters_clipped(t: [DVec3; 3], r: f64, h: f64) -> bool {
    let poly = clip_slab(&t, 0.0, h);
    let q = poly.corners();
    if q.is_empty() {
        return false;
    }
    if q.iter().any(|p| p.truncate().length_squared() <= r * r) {
        return true;
    }
    // The axis inside the projected polygon (either orientation; a degenerate projection
    // has no inside and is decided by its edges).
    let n = q.len();
    let edge = |i: usize| (q[i].truncate(), q[(i + 1) % n].truncate());
    let cross = |(a, b): (DVec2, DVec2)| a.x * b.y - a.y * b.x;
    if n >= 3 && ((0..n).all(|i| cross(edge(i)) > 0.0) || (0..n).all(|i| cross(edge(i)) < 0.0)) {
        return true;
    }
    (0..n).any(|i| {
        let (a, b) = edge(i);
        crate::geom::point_segment_distance(DVec2::ZERO, a, b) <= r
    })
}

/// A convex polygon of at most five corners: a triangle clipped by two parallel planes
/// (each clip adds at most one corner). On the stack: the wall proof clips thousands of
/// triangles per connector.
#[derive(Clone, Copy)]
struct SlabPolygon {
    p: [DVec3; 5],
    n: usize,
}

impl SlabPolygon {
    fn corners(&self) -> &[DVec3] {
        &self.p[..self.n]
    }
}

/// The convex polygon `t ∩ { z0 ≤ z ≤ z1 }` (Sutherland–Hodgman), empty when they miss.
fn clip_slab(t: &[DVec3; 3], z0: f64, z1: f64) -> SlabPolygon {
    let mut poly = SlabPolygon {
        p: [t[0], t[1], t[2], DVec3::ZERO, DVec3::ZERO],
        n: 3,
    };
    for (keep_above, level) in [(true, z0), (false, z1)] {
        let inside = |p: &DVec3| {
            if keep_above {
                p.z >= level
            } else {
                p.z <= level
            }
        };
        let mut out = SlabPolygon {
            p: [DVec3::ZERO; 5],
            n: 0,
        };
        let mut push = |p: DVec3| {
            // A convex polygon of n corners clipped by a plane has at most n + 1: never
            // more than five here.
            if let Some(slot) = out.p.get_mut(out.n) {
                *slot = p;
                out.n += 1;
            }
        };
        let c = poly.corners();
        for i in 0..c.len() {
            let a = c[i];
            let b = c[(i + 1) % c.len()];
            let (ia, ib) = (inside(&a), inside(&b));
            if ia {
                push(a);
            }
            if ia != ib {
                let s = (level - a.z) / (b.z - a.z);
                let mut p = a + (b - a) * s;
                p.z = level;
                push(p);
            }
        }
        poly = out;
        if poly.n == 0 {
            break;
        }
    }
    poly
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Points anywhere, or on a half-millimetre grid (where corners touch the cylinder,
    /// the slab's planes and the boxes exactly).
    fn point() -> impl Strategy<Value = DVec3> {
        prop_oneof![
            (-6.0..6.0f64, -6.0..6.0f64, -3.0..13.0f64).prop_map(|(x, y, z)| DVec3::new(x, y, z)),
            (-12..12i32, -12..12i32, -6..26i32)
                .prop_map(|(x, y, z)| DVec3::new(x as f64, y as f64, z as f64) * 0.5),
        ]
    }
    /// A point whose z is a fraction of the slab's height: 0 or 1 (on its planes), just
    /// outside, or anywhere from below to above it.
    fn slab_point() -> impl Strategy<Value = DVec3> {
        let xy = prop_oneof![-6.0..6.0f64, (-12..12i32).prop_map(|k| k as f64 * 0.5)];
        let frac = prop_oneof![
            -0.3..1.3f64,
            Just(0.0),
            Just(1.0),
            Just(-1e-3),
            Just(1.0 + 1e-3)
        ];
        (xy.clone(), xy, frac).prop_map(|(x, y, z)| DVec3::new(x, y, z))
    }
    fn length() -> impl Strategy<Value = f64> {
        prop_oneof![0.1..4.0f64, (1..8i32).prop_map(|k| k as f64 * 0.5)]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]
        /// The early answers of `enters` (the triangle's box above, below or beside the
        /// cylinder) never change its verdict.
        #[test]
        fn the_early_answers_agree_with_the_clip(
            a in slab_point(), b in slab_point(), c in slab_point(), r in length(), h in length(),
        ) {
            // Heights as fractions of h: on the slab's planes, just outside, or anywhere.
            let t = [a, b, c].map(|p| DVec3::new(p.x, p.y, p.z * h));
            prop_assert_eq!(enters(t, r, h), enters_clipped(t, r, h));
        }

        /// A triangle's outcodes decide whether its box meets a box exactly as its corners
        /// do.
        #[test]
        fn outcodes_decide_the_box_test_as_the_corners_do(
            a in point(), b in point(), c in point(), lo in point(), size in point(),
        ) {
            let bx = Aabb { min: lo, max: lo + size.abs() };
            let codes = outcodes(&[a, b, c], &bx, |_| 0);
            prop_assert_eq!(codes_meet_box(&codes, [0, 1, 2]), corners_meet_box([a, b, c], &bx));
        }
    }

    fn tri(a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> [DVec3; 3] {
        [a.into(), b.into(), c.into()]
    }

    #[test]
    fn triangles_entering_or_missing_the_cylinder() {
        // Radius 1, height 10 about z.
        let enters = |t| enters(t, 1.0, 10.0);
        // Pierced by the axis.
        assert!(enters(tri([-5., -5., 5.], [5., -5., 5.], [0., 5., 5.])));
        // A wall at x = 1.5, beside it.
        assert!(!enters(tri([1.5, -5., 0.], [1.5, 5., 0.], [1.5, 0., 9.])));
        // The same wall at x = 0.9 enters; at exactly 1 it touches (counts).
        assert!(enters(tri([0.9, -5., 1.], [0.9, 5., 1.], [0.9, 0., 9.])));
        assert!(enters(tri([1.0, -5., 1.], [1.0, 5., 1.], [1.0, 0., 9.])));
        // A thin fin reaching toward the axis between samples: its tip at radius 0.95.
        assert!(enters(tri(
            [0.95, 0.0, 4.0],
            [3.0, 0.05, 3.0],
            [3.0, -0.05, 5.0]
        )));
        // Above or below the slab.
        assert!(!enters(tri([-5., -5., 11.], [5., -5., 11.], [0., 5., 12.])));
        assert!(!enters(tri([-5., -5., -1.], [5., -5., -1.], [0., 5., -2.])));
        // Crossing the slab's top with its low corner only, far from the axis.
        assert!(!enters(tri([4., 4., 9.], [6., 4., 12.], [4., 6., 12.])));
        // Standing on the top face, above the axis: touches at z = 10.
        assert!(enters(tri([-5., 0., 10.], [5., 0., 10.], [0., 5., 14.])));
        assert!(!enters(tri([-5., -5., 10.], [5., -5., 10.], [0., 5., 14.])));
    }

    #[test]
    fn free_height_of_a_box_with_a_lid() {
        // A closed box 20 × 20 × 12 around the axis: the cylinder r = 3 from z = 0 (its
        // floor, in the cut plane) is free up to the lid at 12.
        let mut m = crate::thread::cylinder(1.0, 0.0, 1.0, 0.0, 8);
        m.positions.clear();
        m.triangles.clear();
        let c = [
            [-10., -10., 0.],
            [10., -10., 0.],
            [10., 10., 0.],
            [-10., 10., 0.],
            [-10., -10., 12.],
            [10., -10., 12.],
            [10., 10., 12.],
            [-10., 10., 12.],
        ];
        m.positions = c.iter().map(|&p| DVec3::from(p)).collect();
        m.triangles = vec![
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
        let all: Vec<usize> = (0..m.triangles.len()).collect();
        let h = free_height(&m, &all, DVec3::ZERO, DVec3::Z, 3.0, 40.0, 1e-9, 1e-3);
        assert!((h - 12.0).abs() < 2e-3, "{h}");
        // Wider than the box: its walls touch the floor inside the radius.
        let h = free_height(&m, &all, DVec3::ZERO, DVec3::Z, 10.5, 40.0, 1e-9, 1e-3);
        assert_eq!(h, 0.0);
    }
}
