//! Exact triangle–triangle contact predicates for the self-intersection scan.
//!
//! Every decision is a sign of Shewchuk's adaptive `orient3d` / `orient2d` (the `robust`
//! crate, which `spade` already brings into the build), so the answers are exact for the
//! f64 input: no tolerance, no "almost touching". Triangles are closed sets; a degenerate
//! (collinear) triangle is the segment it spans.
//!
//! - [`triangles_meet`]: do two closed triangles share any point (crossing, coplanar
//!   overlap, or any touching)?
//! - [`meet_beyond_vertex`]: two triangles with one common corner `v`: do they share a
//!   point other than `v`?
//! - [`fold_over_edge`]: two triangles on a common edge: do they overlap beyond it
//!   (coplanar and on the same side)?

use glam::DVec3;
use robust::{Coord, Coord3D};

fn c3(p: DVec3) -> Coord3D<f64> {
    Coord3D {
        x: p.x,
        y: p.y,
        z: p.z,
    }
}

/// Half an ulp of 1: the unit roundoff of Shewchuk's error analysis.
const U: f64 = f64::EPSILON / 2.0;
/// Shewchuk's bounds on the error of the plain floating-point orient2d / orient3d, per unit
/// of the permanent (the sum of absolute products): beyond it the sign is certain.
const CCW_ERR: f64 = (3.0 + 16.0 * U) * U;
const O3D_ERR: f64 = (7.0 + 56.0 * U) * U;
/// Inside this range of permanents no product under- or overflows, so the bounds hold.
const SAFE_MIN: f64 = 1e-200;
const SAFE_MAX: f64 = 1e200;

/// The sign of `orient3d(a, b, c, d)` when the plain floating-point evaluation certifies
/// it, else `None` (then only the exact evaluation decides). Same convention as
/// `robust::orient3d`: positive when `d` lies below the plane of `abc` (seen from above,
/// `abc` counter-clockwise).
pub(crate) fn orient3d_fast(a: DVec3, b: DVec3, c: DVec3, d: DVec3) -> Option<i8> {
    let (ad, bd, cd) = (a - d, b - d, c - d);
    let bdxcdy = bd.x * cd.y;
    let cdxbdy = cd.x * bd.y;
    let cdxady = cd.x * ad.y;
    let adxcdy = ad.x * cd.y;
    let adxbdy = ad.x * bd.y;
    let bdxady = bd.x * ad.y;
    let det = ad.z * (bdxcdy - cdxbdy) + bd.z * (cdxady - adxcdy) + cd.z * (adxbdy - bdxady);
    let permanent = (bdxcdy.abs() + cdxbdy.abs()) * ad.z.abs()
        + (cdxady.abs() + adxcdy.abs()) * bd.z.abs()
        + (adxbdy.abs() + bdxady.abs()) * cd.z.abs();
    certain(det, permanent, O3D_ERR)
}

fn certain(det: f64, permanent: f64, err: f64) -> Option<i8> {
    if !(SAFE_MIN..=SAFE_MAX).contains(&permanent) {
        return None;
    }
    let bound = err * permanent;
    if det > bound {
        Some(1)
    } else if det < -bound {
        Some(-1)
    } else {
        None
    }
}

/// Sign of `orient3d(a, b, c, d)`, exact: +1, −1 or 0 (coplanar). NaN input reads as 0.
pub(crate) fn orient3d(a: DVec3, b: DVec3, c: DVec3, d: DVec3) -> i8 {
    orient3d_fast(a, b, c, d).unwrap_or_else(|| sign(robust::orient3d(c3(a), c3(b), c3(c), c3(d))))
}

fn sign(x: f64) -> i8 {
    if x > 0.0 {
        1
    } else if x < 0.0 {
        -1
    } else {
        0
    }
}

/// Projection onto a coordinate plane: axis `k` is dropped, the other two kept in cyclic
/// order (drop x → (y, z), drop y → (z, x), drop z → (x, y)).
fn proj(p: DVec3, k: usize) -> Coord<f64> {
    match k {
        0 => Coord { x: p.y, y: p.z },
        1 => Coord { x: p.z, y: p.x },
        _ => Coord { x: p.x, y: p.y },
    }
}

/// [`orient3d_fast`] for `orient2d` of the projections dropping axis `k`, with the plain
/// value (for choosing among projections).
fn orient2d_fast(a: DVec3, b: DVec3, c: DVec3, k: usize) -> (Option<i8>, f64) {
    let (a, b, c) = (proj(a, k), proj(b, k), proj(c, k));
    let l = (a.x - c.x) * (b.y - c.y);
    let r = (a.y - c.y) * (b.x - c.x);
    let det = l - r;
    (certain(det, l.abs() + r.abs(), CCW_ERR), det)
}

/// Exact sign of `orient2d` of the projections dropping axis `k`.
fn orient2d(a: DVec3, b: DVec3, c: DVec3, k: usize) -> i8 {
    orient2d_fast(a, b, c, k)
        .0
        .unwrap_or_else(|| sign(robust::orient2d(proj(a, k), proj(b, k), proj(c, k))))
}

/// The axis whose dropping keeps triangle `abc` non-degenerate (exactly non-zero
/// projected area; the largest when the floating-point values certify one), or `None`
/// when `abc` is collinear. On the plane of a non-degenerate triangle that projection is
/// a bijection, so 2D signs of points of that plane are its in-plane orientations (up
/// to one common flip).
pub(crate) fn plane_axis(a: DVec3, b: DVec3, c: DVec3) -> Option<usize> {
    let f = [0, 1, 2].map(|k| orient2d_fast(a, b, c, k));
    let k = (0..3)
        .max_by(|&i, &j| f[i].1.abs().total_cmp(&f[j].1.abs()))
        .unwrap_or(2);
    if f[k].0.is_some() {
        return Some(k);
    }
    (0..3).find(|&k| orient2d(a, b, c, k) != 0)
}

/// True when `abc` is exactly collinear (zero area), including repeated points.
pub fn is_collinear(a: DVec3, b: DVec3, c: DVec3) -> bool {
    plane_axis(a, b, c).is_none()
}

/// `q` on the closed segment `ab`, given that the three are collinear (in projection `k`).
fn on_segment_2d(a: DVec3, b: DVec3, q: DVec3, k: usize) -> bool {
    let (a, b, q) = (proj(a, k), proj(b, k), proj(q, k));
    a.x.min(b.x) <= q.x && q.x <= a.x.max(b.x) && a.y.min(b.y) <= q.y && q.y <= a.y.max(b.y)
}

/// Closed segments `pq` and `ab` meet in projection `k` (any degeneracy allowed).
fn segments_meet_2d(p: DVec3, q: DVec3, a: DVec3, b: DVec3, k: usize) -> bool {
    let d1 = orient2d(a, b, p, k);
    let d2 = orient2d(a, b, q, k);
    let d3 = orient2d(p, q, a, k);
    let d4 = orient2d(p, q, b, k);
    if d1 * d2 < 0 && d3 * d4 < 0 {
        return true;
    }
    (d1 == 0 && on_segment_2d(a, b, p, k))
        || (d2 == 0 && on_segment_2d(a, b, q, k))
        || (d3 == 0 && on_segment_2d(p, q, a, k))
        || (d4 == 0 && on_segment_2d(p, q, b, k))
}

/// Closed segments `pq` and `ab` in space meet. Coplanar segments meet exactly when their
/// projections meet on all three coordinate planes (at least one projection is injective
/// on their common plane or line, and meeting in space implies meeting in every one).
fn segments_meet_3d(p: DVec3, q: DVec3, a: DVec3, b: DVec3) -> bool {
    orient3d(p, q, a, b) == 0 && (0..3).all(|k| segments_meet_2d(p, q, a, b, k))
}

/// Point `p` of the plane of non-degenerate `abc` (projection `k` injective) lies in the
/// closed triangle.
fn in_triangle_2d(p: DVec3, a: DVec3, b: DVec3, c: DVec3, k: usize) -> bool {
    let s = orient2d(a, b, c, k);
    let s1 = orient2d(a, b, p, k);
    let s2 = orient2d(b, c, p, k);
    let s3 = orient2d(c, a, p, k);
    s1 != -s && s2 != -s && s3 != -s
}

/// Closed segment `pq` meets closed triangle `t` (possibly degenerate).
pub(crate) fn segment_meets_triangle(p: DVec3, q: DVec3, t: [DVec3; 3]) -> bool {
    let [a, b, c] = t;
    let Some(k) = plane_axis(a, b, c) else {
        return segments_meet_3d(p, q, a, b)
            || segments_meet_3d(p, q, b, c)
            || segments_meet_3d(p, q, c, a);
    };
    let op = orient3d(a, b, c, p);
    let oq = orient3d(a, b, c, q);
    segment_meets_triangle_signed(p, q, t, op, oq, k)
}

/// [`segment_meets_triangle`] for non-degenerate `t` with the plane sides of `p` and `q`
/// (`orient3d(t, ·)`) and `t`'s [`plane_axis`] already known.
fn segment_meets_triangle_signed(
    p: DVec3,
    q: DVec3,
    t: [DVec3; 3],
    op: i8,
    oq: i8,
    k: usize,
) -> bool {
    let [a, b, c] = t;
    if op * oq > 0 {
        return false;
    }
    if op == 0 && oq == 0 {
        // In the plane: an end inside, or the segment meets an edge.
        return in_triangle_2d(p, a, b, c, k)
            || in_triangle_2d(q, a, b, c, k)
            || segments_meet_2d(p, q, a, b, k)
            || segments_meet_2d(p, q, b, c, k)
            || segments_meet_2d(p, q, c, a, k);
    }
    // The line pq meets the plane in one point of the closed segment; it lies in the
    // closed triangle exactly when no two of these signs are opposite (not all three can
    // be zero for a non-degenerate triangle).
    let s1 = orient3d(p, q, a, b);
    let s2 = orient3d(p, q, b, c);
    let s3 = orient3d(p, q, c, a);
    !(s1 * s2 < 0 || s2 * s3 < 0 || s3 * s1 < 0)
}

/// A certified floating-point filter: true only when `t` and `u` are surely disjoint —
/// the plane of one has the other strictly on one side, or, seen along the axis the
/// first faces most, an edge line of one has the other strictly beyond it (disjoint
/// projections mean disjoint triangles). False means "ask the exact test".
fn apart_fast(t: [DVec3; 3], u: [DVec3; 3]) -> bool {
    let beyond_plane = |t: [DVec3; 3], u: [DVec3; 3]| {
        let s = u.map(|p| orient3d_fast(t[0], t[1], t[2], p));
        s.iter().all(|&x| x == Some(1)) || s.iter().all(|&x| x == Some(-1))
    };
    if beyond_plane(t, u) || beyond_plane(u, t) {
        return true;
    }
    let n = (t[1] - t[0]).cross(t[2] - t[0]).abs();
    let k = if n.x >= n.y && n.x >= n.z {
        0
    } else if n.y >= n.z {
        1
    } else {
        2
    };
    let beyond_edge = |t: [DVec3; 3], u: [DVec3; 3]| {
        (0..3).any(|i| {
            let (p, q, r) = (t[i], t[(i + 1) % 3], t[(i + 2) % 3]);
            match orient2d_fast(p, q, r, k).0 {
                Some(side) => u
                    .iter()
                    .all(|&x| orient2d_fast(p, q, x, k).0 == Some(-side)),
                None => false,
            }
        })
    };
    beyond_edge(t, u) || beyond_edge(u, t)
}

/// True when the closed triangles `t` and `u` share at least one point: their interiors
/// cross, they overlap in a coplanar region, or a corner or edge of one touches the other
/// anywhere (touching counts). Exact. Degenerate triangles count as the segments (or
/// points) they span.
pub fn triangles_meet(t: [DVec3; 3], u: [DVec3; 3]) -> bool {
    if apart_fast(t, u) {
        return false;
    }

    // Separated by the plane of either one.
    let kt = plane_axis(t[0], t[1], t[2]);
    let ou = [0, 1, 2].map(|i| kt.map_or(0, |_| orient3d(t[0], t[1], t[2], u[i])));
    if (ou[0] > 0 && ou[1] > 0 && ou[2] > 0) || (ou[0] < 0 && ou[1] < 0 && ou[2] < 0) {
        return false;
    }
    let ku = plane_axis(u[0], u[1], u[2]);
    let ot = [0, 1, 2].map(|i| ku.map_or(0, |_| orient3d(u[0], u[1], u[2], t[i])));
    if (ot[0] > 0 && ot[1] > 0 && ot[2] > 0) || (ot[0] < 0 && ot[1] < 0 && ot[2] < 0) {
        return false;
    }
    // Two closed convex polygons that meet have a point of their intersection on an
    // edge of one of them (an extreme point of the intersection), so six edge tests
    // decide.
    for i in 0..3 {
        let j = (i + 1) % 3;
        let hit_u = match ku {
            Some(k) => segment_meets_triangle_signed(t[i], t[j], u, ot[i], ot[j], k),
            None => segment_meets_triangle(t[i], t[j], u),
        };
        let hit_t = match kt {
            Some(k) => segment_meets_triangle_signed(u[i], u[j], t, ou[i], ou[j], k),
            None => segment_meets_triangle(u[i], u[j], t),
        };
        if hit_u || hit_t {
            return true;
        }
    }
    false
}

/// The direction `x − v` lies in the closed wedge at `v` spanned by `c − v` and `d − v`
/// (`vcd` non-degenerate, `k` its [`plane_axis`], `o = orient3d(v, c, d, x)`).
fn in_wedge(v: DVec3, c: DVec3, d: DVec3, x: DVec3, o: i8, k: usize) -> bool {
    if o != 0 || x == v {
        return false;
    }
    let s = orient2d(v, c, d, k);
    // On d's side of line vc (or on it) and on c's side of line vd (or on it); the wedge
    // is narrower than a half-plane, so that is the closed wedge, apex excluded by x ≠ v.
    orient2d(v, c, x, k) != -s && orient2d(v, d, x, k) != s
}

/// Triangles `(v, a, b)` and `(v, c, d)`, both non-degenerate, share the corner `v`:
/// true when they share another point too.
///
/// Their intersection is convex and holds `v`, so it holds another point exactly when
/// an extreme point of it other than `v` lies on an edge of one triangle and in the
/// other: an edge at `v` pointing into the other's wedge, or the far edge meeting the
/// other triangle. Exact; returns false when either triangle is degenerate.
pub fn meet_beyond_vertex(v: DVec3, a: DVec3, b: DVec3, c: DVec3, d: DVec3) -> bool {
    // One wedge on one side of the other's plane (the common case) first; a degenerate
    // triangle's "plane" gives zeros here and is refused below.
    let oc = orient3d(v, a, b, c);
    let od = orient3d(v, a, b, d);
    if oc * od > 0 {
        return false;
    }
    let oa = orient3d(v, c, d, a);
    let ob = orient3d(v, c, d, b);
    if oa * ob > 0 {
        return false;
    }
    let (Some(kt), Some(ku)) = (plane_axis(v, a, b), plane_axis(v, c, d)) else {
        return false;
    };
    in_wedge(v, c, d, a, oa, ku)
        || in_wedge(v, c, d, b, ob, ku)
        || in_wedge(v, a, b, c, oc, kt)
        || in_wedge(v, a, b, d, od, kt)
        || segment_meets_triangle_signed(a, b, [v, c, d], oa, ob, ku)
        || segment_meets_triangle_signed(c, d, [v, a, b], oc, od, kt)
}

/// Triangles `(u, w, a)` and `(u, w, b)`, both non-degenerate, share the edge `uw`: true
/// when they overlap beyond it, that is, when they are coplanar with `a` and `b` on the
/// same side of the edge (folded flat onto each other). Exact.
pub fn fold_over_edge(u: DVec3, w: DVec3, a: DVec3, b: DVec3) -> bool {
    // Certainly not coplanar, or (in a projection that is injective on the plane when
    // they are coplanar) certainly on opposite sides: no fold. Flat and smooth surfaces
    // end here without exact arithmetic.
    if orient3d_fast(u, w, a, b).is_some_and(|s| s != 0) {
        return false;
    }
    let n = (w - u).cross(a - u).abs();
    let k = if n.x >= n.y && n.x >= n.z {
        0
    } else if n.y >= n.z {
        1
    } else {
        2
    };
    if let (Some(sa), Some(sb)) = (orient2d_fast(u, w, a, k).0, orient2d_fast(u, w, b, k).0) {
        if sa != sb {
            return false;
        }
    }
    if orient3d(u, w, a, b) != 0 || is_collinear(u, w, b) {
        return false;
    }
    let Some(k) = plane_axis(u, w, a) else {
        return false;
    };
    orient2d(u, w, a, k) == orient2d(u, w, b, k)
}
