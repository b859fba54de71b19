//! screwsplit-vr: the VR mode (SPEC §5). It reaches the document through the same host as
//! the desktop (a `HostHandle`: commands in, snapshots out), asks the same preview worker
//! where a ray puts a section, and draws with the same renderer.
//!
//! [`interaction`] is the two-handed placement as a pure state machine (poses and buttons
//! in, view changes and requests out), tested with recorded [`trace`]s; [`panel`] is the
//! floating panel's layout.
//!
//! Architecture invariant: `vr` depends on `core` (and the renderer), never on `app`.

pub mod interaction;
pub mod panel;
pub mod panel_paint;
pub mod session;
pub mod trace;
pub mod xlib;
