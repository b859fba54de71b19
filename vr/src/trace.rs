//! Recorded head and controller poses (JSON): the input of the interaction tests and of
//! the test runtime (`xr-test-runtime`, which reads the same format).
//!
//! ```json
//! { "frames": [ { "t_s": 0.0,
//!     "head": {"p": [0, 0, 0], "q": [0, 0, 0, 1]},
//!     "left":  {"active": true, "grip": {..}, "aim": {..}, "trigger": 0.0, "squeeze": 0.0,
//!               "thumbstick": [0.0, 0.0], "menu": false},
//!     "right": {..} } ] }
//! ```
//! Positions in metres (y up, −z forward), quaternions `x, y, z, w`.

use glam::{DQuat, DVec2, DVec3};
use serde::{Deserialize, Serialize};

/// A pose: position (m) and orientation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position, metres.
    #[serde(rename = "p")]
    pub position: [f64; 3],
    /// Orientation as a unit quaternion `x, y, z, w`.
    #[serde(rename = "q")]
    pub orientation: [f64; 4],
}

impl Default for Pose {
    fn default() -> Self {
        Pose::IDENTITY
    }
}

impl Pose {
    /// At the origin, looking along −z.
    pub const IDENTITY: Pose = Pose {
        position: [0.0; 3],
        orientation: [0.0, 0.0, 0.0, 1.0],
    };
    /// A pose at `p` (m) turned by `q`.
    pub fn new(p: DVec3, q: DQuat) -> Pose {
        Pose {
            position: p.to_array(),
            orientation: q.to_array(),
        }
    }
    /// The position, m.
    pub fn p(&self) -> DVec3 {
        DVec3::from_array(self.position)
    }
    /// The orientation (normalised; a zero quaternion reads as no turn).
    pub fn q(&self) -> DQuat {
        let q = DQuat::from_array(self.orientation);
        if q.length_squared() > 1e-12 && q.is_finite() {
            q.normalize()
        } else {
            DQuat::IDENTITY
        }
    }
    /// The direction the pose looks along (its −z axis).
    pub fn forward(&self) -> DVec3 {
        self.q() * -DVec3::Z
    }
    /// `local` (m, in this pose's frame) in the tracking space.
    pub fn apply(&self, local: DVec3) -> DVec3 {
        self.p() + self.q() * local
    }
}

/// One hand's controller.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Hand {
    /// Tracked this frame.
    pub active: bool,
    /// Where the hand holds the controller.
    pub grip: Pose,
    /// The pointing ray's origin and direction (−z).
    pub aim: Pose,
    /// Trigger, 0 to 1.
    pub trigger: f64,
    /// Squeeze (grip button), 0 to 1.
    pub squeeze: f64,
    /// Thumbstick, each axis −1 to 1 (y forward).
    pub thumbstick: [f64; 2],
    /// The menu button.
    pub menu: bool,
}

impl Default for Hand {
    fn default() -> Self {
        Hand {
            active: true,
            grip: Pose::IDENTITY,
            aim: Pose::IDENTITY,
            trigger: 0.0,
            squeeze: 0.0,
            thumbstick: [0.0; 2],
            menu: false,
        }
    }
}

impl Hand {
    /// The thumbstick as a vector.
    pub fn stick(&self) -> DVec2 {
        DVec2::from_array(self.thumbstick)
    }
}

/// What the headset and the hands report at one frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Frame {
    /// Time, seconds from the start.
    pub t_s: f64,
    /// The head (between the eyes).
    pub head: Pose,
    /// The left hand.
    pub left: Hand,
    /// The right hand.
    pub right: Hand,
}

/// A recorded session: one frame per display frame.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Trace {
    /// The frames, in order.
    pub frames: Vec<Frame>,
}

impl Trace {
    /// Parses a trace; the error says what is wrong.
    pub fn from_json(text: &str) -> Result<Trace, String> {
        serde_json::from_str(text).map_err(|e| format!("not a pose trace ({e})"))
    }
}
