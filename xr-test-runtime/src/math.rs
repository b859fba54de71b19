//! Rigid poses (glam) and their conversion to and from OpenXR's `XrPosef`.

use glam::{Quat, Vec3};
use openxr_sys as xr;

use crate::trace;

/// A rigid transform: `x ↦ q·x + p`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Rigid {
    pub q: Quat,
    pub p: Vec3,
}

impl Rigid {
    pub const IDENTITY: Rigid = Rigid {
        q: Quat::IDENTITY,
        p: Vec3::ZERO,
    };

    pub fn translation(p: Vec3) -> Rigid {
        Rigid {
            q: Quat::IDENTITY,
            p,
        }
    }

    /// `self ∘ b`: first `b`, then `self`.
    pub fn mul(self, b: Rigid) -> Rigid {
        Rigid {
            q: (self.q * b.q).normalize(),
            p: self.p + self.q * b.p,
        }
    }

    pub fn inverse(self) -> Rigid {
        let qi = self.q.inverse();
        Rigid {
            q: qi,
            p: -(qi * self.p),
        }
    }

    pub fn from_trace(t: &trace::Pose) -> Rigid {
        let [x, y, z, w] = t.q;
        let q = Quat::from_xyzw(x, y, z, w);
        let len = q.length();
        let q = if len.is_finite() && len > 1e-6 {
            q / len
        } else {
            Quat::IDENTITY
        };
        Rigid {
            q,
            p: Vec3::from_array(t.p),
        }
    }

    /// From an app's pose; `None` when its orientation is not a unit quaternion (the spec's
    /// `XR_ERROR_POSE_INVALID`: within 1% of unit length).
    pub fn from_xr(p: &xr::Posef) -> Option<Rigid> {
        let o = p.orientation;
        let q = Quat::from_xyzw(o.x, o.y, o.z, o.w);
        let len = q.length();
        let pos = Vec3::new(p.position.x, p.position.y, p.position.z);
        if !(len.is_finite() && (len - 1.0).abs() <= 0.01 && pos.is_finite()) {
            return None;
        }
        Some(Rigid { q: q / len, p: pos })
    }

    pub fn to_xr(self) -> xr::Posef {
        xr::Posef {
            orientation: xr::Quaternionf {
                x: self.q.x,
                y: self.q.y,
                z: self.q.z,
                w: self.q.w,
            },
            position: xr::Vector3f {
                x: self.p.x,
                y: self.p.y,
                z: self.p.z,
            },
        }
    }
}

pub(crate) fn identity_pose() -> xr::Posef {
    Rigid::IDENTITY.to_xr()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compose_and_invert() {
        let a = Rigid {
            q: Quat::from_rotation_y(0.7),
            p: Vec3::new(1.0, 2.0, 3.0),
        };
        let b = Rigid {
            q: Quat::from_rotation_x(-0.3),
            p: Vec3::new(-0.5, 0.1, 0.0),
        };
        let c = a.mul(b).mul(b.inverse()).mul(a.inverse());
        assert!(c.p.length() < 1e-5 && c.q.angle_between(Quat::IDENTITY) < 1e-3);
        let x = Vec3::new(0.3, -0.2, 0.9);
        let ab = a.mul(b);
        assert!((ab.q * x + ab.p - (a.q * (b.q * x + b.p) + a.p)).length() < 1e-5);
    }

    #[test]
    fn app_poses_must_be_unit() {
        let mut p = identity_pose();
        assert!(Rigid::from_xr(&p).is_some());
        p.orientation.w = 0.5;
        assert!(Rigid::from_xr(&p).is_none());
    }
}
