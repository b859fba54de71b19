//! The scripted head and controller trace (JSON), shared with the VR state-machine tests.
//!
//! ```json
//! { "frames": [ { "t_s": 0.0,
//!                 "head": {"p": [0, 0, 0], "q": [0, 0, 0, 1]},
//!                 "left":  {"active": true, "grip": {"p": [..], "q": [..]},
//!                           "aim": {"p": [..], "q": [..]}, "trigger": 0.0, "squeeze": 0.0,
//!                           "thumbstick": [0.0, 0.0], "menu": false},
//!                 "right": { ... } } ] }
//! ```
//!
//! Positions are metres in the runtime's LOCAL space (origin at the head's start, y up,
//! -z forward); quaternions are `[x, y, z, w]`. The runtime uses entry `min(i, len - 1)`
//! for frame `i` (the number of `xrEndFrame` calls so far); `t_s` is for the reader.
//! A missing `head`, `left` or `right` takes the default below; inside a hand, missing
//! fields are: active, identity poses at the origin, nothing pressed.

use std::path::Path;

use serde::{Deserialize, Serialize};

/// A rigid pose: position in metres, orientation as a unit quaternion `[x, y, z, w]`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pose {
    /// Position.
    pub p: [f32; 3],
    /// Orientation, `[x, y, z, w]` (normalised by the runtime).
    pub q: [f32; 4],
}

impl Default for Pose {
    fn default() -> Self {
        Pose::at([0.0; 3])
    }
}

impl Pose {
    /// The identity orientation at `p`.
    pub fn at(p: [f32; 3]) -> Pose {
        Pose {
            p,
            q: [0.0, 0.0, 0.0, 1.0],
        }
    }
}

/// One controller in one frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Hand {
    /// Tracked and connected. An inactive hand's actions report `isActive = false`.
    pub active: bool,
    /// The grip pose (`.../input/grip/pose`).
    pub grip: Pose,
    /// The aim pose (`.../input/aim/pose`; the ray is its -z axis).
    pub aim: Pose,
    /// `trigger/value` (and `select/click`, `trigger/click` = value > 0.5).
    pub trigger: f32,
    /// `squeeze/value`, `squeeze/force` (and `squeeze/click` = value > 0.5).
    pub squeeze: f32,
    /// `thumbstick` (and `trackpad`), x right, y up, each in [-1, 1].
    pub thumbstick: [f32; 2],
    /// `menu/click`.
    pub menu: bool,
}

impl Default for Hand {
    fn default() -> Self {
        Hand {
            active: true,
            grip: Pose::default(),
            aim: Pose::default(),
            trigger: 0.0,
            squeeze: 0.0,
            thumbstick: [0.0, 0.0],
            menu: false,
        }
    }
}

impl Hand {
    /// The default hand with no trace: active, 0.3 m in front of the head and 0.2 m to
    /// the side (`x = side * 0.2`, side -1 left, +1 right), aiming along -z, nothing
    /// pressed.
    pub fn resting(side: f32) -> Hand {
        let p = [0.2 * side, 0.0, -0.3];
        Hand {
            grip: Pose::at(p),
            aim: Pose::at(p),
            ..Hand::default()
        }
    }
}

fn default_left() -> Hand {
    Hand::resting(-1.0)
}

fn default_right() -> Hand {
    Hand::resting(1.0)
}

/// One entry of the trace.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Frame {
    /// Seconds from the start (informational; the runtime steps by frame index).
    #[serde(default)]
    pub t_s: f64,
    /// The head (the VIEW space's pose; the eyes are ±ipd/2 along its x axis).
    #[serde(default)]
    pub head: Pose,
    /// The left controller (`/user/hand/left`).
    #[serde(default = "default_left")]
    pub left: Hand,
    /// The right controller (`/user/hand/right`).
    #[serde(default = "default_right")]
    pub right: Hand,
}

impl Default for Frame {
    fn default() -> Self {
        Frame {
            t_s: 0.0,
            head: Pose::default(),
            left: default_left(),
            right: default_right(),
        }
    }
}

/// A whole trace.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Trace {
    /// The entries, one per frame.
    pub frames: Vec<Frame>,
}

impl Trace {
    /// Reads a trace file.
    pub fn load(path: &Path) -> Result<Trace, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read the trace {}: {e}", path.display()))?;
        serde_json::from_str(&text).map_err(|e| format!("bad trace {}: {e}", path.display()))
    }

    /// The entry for frame `index`: `frames[min(index, len - 1)]`, or the default frame
    /// when the trace is empty.
    pub fn frame(&self, index: u64) -> Frame {
        let n = self.frames.len();
        if n == 0 {
            return Frame::default();
        }
        let i = usize::try_from(index).unwrap_or(usize::MAX).min(n - 1);
        self.frames[i]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_documented_format_parses_and_steps_by_frame() {
        let t: Trace = serde_json::from_str(
            r#"{ "frames": [
                { "t_s": 0.0, "head": {"p": [0, 0, 0], "q": [0, 0, 0, 1]},
                  "left": {"active": true, "grip": {"p": [-0.2, 0, -0.3], "q": [0, 0, 0, 1]},
                           "aim": {"p": [-0.2, 0, -0.3], "q": [0, 0, 0, 1]}, "trigger": 0.0,
                           "squeeze": 0.0, "thumbstick": [0.0, 0.0], "menu": false},
                  "right": {"active": false} },
                { "t_s": 0.011, "right": {"trigger": 1.0} } ] }"#,
        )
        .unwrap();
        assert_eq!(t.frames.len(), 2);
        assert!(!t.frame(0).right.active);
        assert_eq!(t.frame(1).right.trigger, 1.0);
        assert_eq!(t.frame(1).left, Hand::resting(-1.0), "a missing hand rests");
        assert_eq!(t.frame(99), t.frame(1), "the last entry holds");
        assert_eq!(Trace::default().frame(5), Frame::default());
    }
}
