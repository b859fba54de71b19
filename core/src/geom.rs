//! Small geometric helpers shared by the stages: plane frames, boxes, 2D polygons.

use glam::{DVec2, DVec3};
use serde::{Deserialize, Serialize};

/// An axis-aligned box in mm. An empty box has `min > max`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Aabb {
    /// Lower corner, mm.
    pub min: DVec3,
    /// Upper corner, mm.
    pub max: DVec3,
}

impl Aabb {
    /// The empty box (the identity of [`Aabb::union`]).
    pub const EMPTY: Aabb = Aabb {
        min: DVec3::splat(f64::INFINITY),
        max: DVec3::splat(f64::NEG_INFINITY),
    };
    /// The smallest box holding all `points`.
    pub fn from_points<'a>(points: impl IntoIterator<Item = &'a DVec3>) -> Aabb {
        let mut b = Aabb::EMPTY;
        for p in points {
            b.grow(*p);
        }
        b
    }
    /// Grows the box to hold `p`.
    pub fn grow(&mut self, p: DVec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }
    /// The box holding both.
    pub fn union(&self, o: &Aabb) -> Aabb {
        Aabb {
            min: self.min.min(o.min),
            max: self.max.max(o.max),
        }
    }
    /// True when the box holds nothing.
    pub fn is_empty(&self) -> bool {
        self.min.x > self.max.x
    }
    /// Edge lengths, mm (zero for an empty box).
    pub fn size(&self) -> DVec3 {
        if self.is_empty() {
            DVec3::ZERO
        } else {
            self.max - self.min
        }
    }
    /// The centre.
    pub fn center(&self) -> DVec3 {
        (self.min + self.max) * 0.5
    }
    /// Length of the diagonal, mm.
    pub fn diagonal(&self) -> f64 {
        self.size().length()
    }
    /// True when the boxes overlap (touching counts).
    ///
    /// All six comparisons are made, joined without branches: in the self-intersection
    /// scan's inner loop (two boxes of nearby triangles) the outcome is a coin toss, and a
    /// mispredicted branch costs more than the comparisons.
    pub fn overlaps(&self, o: &Aabb) -> bool {
        (self.min.x <= o.max.x)
            & (o.min.x <= self.max.x)
            & (self.min.y <= o.max.y)
            & (o.min.y <= self.max.y)
            & (self.min.z <= o.max.z)
            & (o.min.z <= self.max.z)
    }
}

/// A right-handed orthonormal frame on a plane: `u × v = n`.
///
/// `to_2d` maps a point to plane coordinates (mm) and `to_3d` maps back onto the plane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlaneFrame {
    /// A point of the plane (the frame's origin), mm.
    pub origin: DVec3,
    /// First in-plane axis (unit).
    pub u: DVec3,
    /// Second in-plane axis (unit).
    pub v: DVec3,
    /// Plane normal (unit).
    pub n: DVec3,
}

impl PlaneFrame {
    /// A frame at `origin` with normal `n` (need not be unit, must be non-zero and finite).
    /// The in-plane axes are chosen deterministically from `n`.
    pub fn new(origin: DVec3, n: DVec3) -> PlaneFrame {
        let n = n.normalize();
        let helper = if n.x.abs() < 0.9 { DVec3::X } else { DVec3::Y };
        let u = helper.cross(n).normalize();
        let v = n.cross(u);
        PlaneFrame { origin, u, v, n }
    }
    /// Plane coordinates of `p` (its projection onto the plane), mm.
    pub fn to_2d(&self, p: DVec3) -> DVec2 {
        let d = p - self.origin;
        DVec2::new(d.dot(self.u), d.dot(self.v))
    }
    /// The point of the plane at plane coordinates `q`.
    pub fn to_3d(&self, q: DVec2) -> DVec3 {
        self.origin + self.u * q.x + self.v * q.y
    }
    /// Signed distance of `p` from the plane along `n`, mm.
    pub fn height(&self, p: DVec3) -> f64 {
        (p - self.origin).dot(self.n)
    }
}

/// Signed area of a closed 2D polygon (positive when counter-clockwise), mm².
pub fn signed_area(poly: &[DVec2]) -> f64 {
    let mut a = 0.0;
    for i in 0..poly.len() {
        let p = poly[i];
        let q = poly[(i + 1) % poly.len()];
        a += p.perp_dot(q);
    }
    0.5 * a
}

/// Winding number of closed polygon `poly` around `p` (0 outside; ±1 inside a simple one).
pub fn winding_number(poly: &[DVec2], p: DVec2) -> i32 {
    let mut w = 0;
    for i in 0..poly.len() {
        let a = poly[i];
        let b = poly[(i + 1) % poly.len()];
        if a.y <= p.y {
            if b.y > p.y && (b - a).perp_dot(p - a) > 0.0 {
                w += 1;
            }
        } else if b.y <= p.y && (b - a).perp_dot(p - a) < 0.0 {
            w -= 1;
        }
    }
    w
}

/// Distance from `p` to segment `ab`, mm.
pub fn point_segment_distance(p: DVec2, a: DVec2, b: DVec2) -> f64 {
    let ab = b - a;
    let len2 = ab.length_squared();
    let t = if len2 > 0.0 {
        ((p - a).dot(ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a + ab * t - p).length()
}

/// Distance from `p` to the boundary of closed polygon `poly`, mm.
pub fn distance_to_polygon(poly: &[DVec2], p: DVec2) -> f64 {
    let mut d = f64::INFINITY;
    for i in 0..poly.len() {
        d = d.min(point_segment_distance(
            p,
            poly[i],
            poly[(i + 1) % poly.len()],
        ));
    }
    d
}

/// Rotation (as a 3×3 matrix) taking unit vector `from` onto unit vector `to`.
pub fn rotation_between(from: DVec3, to: DVec3) -> glam::DMat3 {
    glam::DMat3::from_quat(glam::DQuat::from_rotation_arc(
        from.normalize(),
        to.normalize(),
    ))
}

/// A rigid motion `x ↦ rot · x + shift` (mm): where a front end draws a part (the exploded
/// view, the screwing animation). `rot` is a rotation (orthonormal, determinant 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidMotion {
    /// The rotation.
    pub rot: glam::DMat3,
    /// The translation applied after it, mm.
    pub shift: DVec3,
}

impl RigidMotion {
    /// No motion.
    pub const IDENTITY: RigidMotion = RigidMotion {
        rot: glam::DMat3::IDENTITY,
        shift: DVec3::ZERO,
    };
    /// A translation by `shift` mm.
    pub fn translation(shift: DVec3) -> RigidMotion {
        RigidMotion {
            rot: glam::DMat3::IDENTITY,
            shift,
        }
    }
    /// Where point `p` goes.
    pub fn apply(&self, p: DVec3) -> DVec3 {
        self.rot * p + self.shift
    }
    /// Where direction `d` goes.
    pub fn apply_dir(&self, d: DVec3) -> DVec3 {
        self.rot * d
    }
    /// The point that goes to `q`.
    pub fn invert(&self, q: DVec3) -> DVec3 {
        self.rot.transpose() * (q - self.shift)
    }
    /// The direction that goes to `d`.
    pub fn invert_dir(&self, d: DVec3) -> DVec3 {
        self.rot.transpose() * d
    }
    /// `self` after `first`: `x ↦ self(first(x))`.
    pub fn after(&self, first: &RigidMotion) -> RigidMotion {
        RigidMotion {
            rot: self.rot * first.rot,
            shift: self.rot * first.shift + self.shift,
        }
    }
    /// The 4×4 matrix (column vectors).
    pub fn matrix(&self) -> glam::DMat4 {
        glam::DMat4::from_cols(
            self.rot.x_axis.extend(0.0),
            self.rot.y_axis.extend(0.0),
            self.rot.z_axis.extend(0.0),
            self.shift.extend(1.0),
        )
    }
}

/// `n` (of length `len > 0`) as a unit vector, idempotently: a vector already of unit
/// length to within [`crate::tolerance::UNIT_LENGTH_SLACK`] comes back bit-identical, so a
/// normal checked again (a project reopened, a command re-applied) never moves by an ulp.
pub fn unit_once(n: DVec3, len: f64) -> DVec3 {
    if (len - 1.0).abs() <= crate::tolerance::UNIT_LENGTH_SLACK {
        n
    } else {
        n / len
    }
}

/// The largest error of [`fast_atan2`], rad (checked by a unit test in `collision`).
pub const FAST_ATAN2_ERR: f64 = 2e-5;

/// `y.atan2(x)` to within [`FAST_ATAN2_ERR`] rad, without the library call: a degree-11
/// odd minimax polynomial for atan on [−1, 1] and the octant symmetries. 0 at the origin.
pub fn fast_atan2(y: f64, x: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, PI};
    let (ax, ay) = (x.abs(), y.abs());
    let (num, den, swap) = if ay > ax {
        (ax, ay, true)
    } else {
        (ay, ax, false)
    };
    if den == 0.0 {
        return 0.0;
    }
    let z = num / den;
    let z2 = z * z;
    let mut a = z
        * (0.999_977_26
            + z2 * (-0.332_623_47
                + z2 * (0.193_543_46
                    + z2 * (-0.116_432_87 + z2 * (0.052_653_32 + z2 * -0.011_721_20)))));
    if swap {
        a = FRAC_PI_2 - a;
    }
    if x < 0.0 {
        a = PI - a;
    }
    if y < 0.0 {
        -a
    } else {
        a
    }
}
