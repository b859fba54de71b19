//! The floating panel in the headset: where it is, which button lies under the aim ray,
//! and its layout (the same rectangles the panel's drawing uses, so a click hits what is
//! drawn there).

use glam::{DVec2, DVec3};

use crate::interaction::Settings;
use crate::trace::Pose;

/// The panel's buttons.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Button {
    /// Cut at the hovered section.
    Cut,
    /// Undo the last step (whichever front end made it).
    Undo,
    /// Redo.
    Redo,
    /// Optimize the newest cut.
    Optimize,
    /// Back to the desktop.
    Leave,
}

/// Every button with its rectangle in panel coordinates ([0, 1]², x right, y down):
/// a row along the bottom, under the facts.
pub const BUTTONS: [(Button, &str, [f64; 4]); 5] = [
    (Button::Cut, "Cut", [0.03, 0.74, 0.19, 0.95]),
    (Button::Undo, "Undo", [0.22, 0.74, 0.38, 0.95]),
    (Button::Redo, "Redo", [0.41, 0.74, 0.57, 0.95]),
    (Button::Optimize, "Optimize", [0.60, 0.74, 0.79, 0.95]),
    (Button::Leave, "Leave VR", [0.82, 0.74, 0.97, 0.95]),
];

/// Panel size, m.
pub const SIZE_M: [f64; 2] = [0.36, 0.24];

/// The button at panel point `uv`, if any.
pub fn button_at(uv: DVec2) -> Option<Button> {
    BUTTONS
        .iter()
        .find(|(_, _, r)| uv.x >= r[0] && uv.x <= r[2] && uv.y >= r[1] && uv.y <= r[3])
        .map(|(b, _, _)| *b)
}

/// Where the panel floats: a rectangle facing the user.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placement {
    /// Its centre, m.
    pub center: DVec3,
    /// Unit vector to its right.
    pub right: DVec3,
    /// Unit vector up along it.
    pub up: DVec3,
}

impl Placement {
    /// Beside the model, on the non-dominant side, a little lower than the head and
    /// facing it.
    pub fn beside(head: &Pose, s: &Settings) -> Placement {
        let f = head.forward();
        let level = DVec3::new(f.x, 0.0, f.z);
        let ahead = if level.length() > 1e-6 {
            level.normalize()
        } else {
            -DVec3::Z
        };
        let right = ahead.cross(DVec3::Y).normalize();
        let side = match s.dominant {
            crate::interaction::Handedness::Right => -1.0,
            crate::interaction::Handedness::Left => 1.0,
        };
        let center =
            head.p() + ahead * (s.distance_m * 0.75) + right * (side * 0.42) - DVec3::Y * 0.15;
        // Turned toward the head about the vertical.
        let to_head =
            DVec3::new(head.p().x - center.x, 0.0, head.p().z - center.z).normalize_or(-ahead);
        let r = DVec3::Y.cross(to_head).normalize();
        Placement {
            center,
            right: r,
            up: DVec3::Y,
        }
    }

    /// Its normal (toward the viewer).
    pub fn normal(&self) -> DVec3 {
        self.right.cross(self.up)
    }

    /// Where the ray from `o` along `d` meets the panel's front, in panel coordinates.
    pub fn hit(&self, o: DVec3, d: DVec3) -> Option<DVec2> {
        let n = self.normal();
        let dn = d.dot(n);
        if dn > -1e-9 {
            return None;
        }
        let t = (self.center - o).dot(n) / dn;
        if t <= 0.0 {
            return None;
        }
        let q = o + d * t - self.center;
        let uv = DVec2::new(
            q.dot(self.right) / SIZE_M[0] + 0.5,
            0.5 - q.dot(self.up) / SIZE_M[1],
        );
        (uv.x >= 0.0 && uv.x <= 1.0 && uv.y >= 0.0 && uv.y <= 1.0).then_some(uv)
    }

    /// The tracking-space point of panel point `uv`.
    pub fn point(&self, uv: DVec2) -> DVec3 {
        self.center + self.right * ((uv.x - 0.5) * SIZE_M[0]) + self.up * ((0.5 - uv.y) * SIZE_M[1])
    }
}
