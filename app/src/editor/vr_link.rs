//! The desktop's side of the VR mode: starting a session off the UI thread (the start
//! handshake can take seconds), showing why it cannot start, following it while it runs
//! (the headset and the hands drawn in the desktop's view), and leaving it. The session
//! itself is `screwsplit_vr::session`, on its own thread with its own GL context; it edits
//! the same document through its own host handle, so undo works across the switch.

use std::sync::mpsc;

use glam::DVec3;

use screwsplit_core::host::HostHandle;
use screwsplit_render::{Polyline, Scene};
use screwsplit_vr::interaction::{Handedness, Settings};
use screwsplit_vr::session::{Options, Status, Vr, VrError};

/// The VR session of the editor, if any.
#[derive(Default)]
pub struct VrLink {
    vr: Option<Vr>,
    starting: Option<mpsc::Receiver<Result<Vr, VrError>>>,
    /// The last status read (for drawing and the status bar).
    pub status: Option<Status>,
}

/// What changed since the last poll, for the editor's messages.
pub enum VrEvent {
    /// The session runs.
    Started,
    /// It could not start: why, in words.
    Failed(String),
    /// It ended (left, or the runtime ended it): why.
    Ended(String),
}

impl VrLink {
    /// True while a session starts or runs.
    pub fn active(&self) -> bool {
        self.vr.is_some() || self.starting.is_some()
    }

    /// True while a session is starting.
    pub fn starting(&self) -> bool {
        self.starting.is_some()
    }

    /// Starts a session on `host`'s document, off the UI thread.
    pub fn enter(&mut self, host: HostHandle, model_up: DVec3, dominant: Handedness) {
        if self.active() {
            return;
        }
        // The last session's status is not this one's (a script waiting for this
        // session's frames must not count the last one's).
        self.status = None;
        let (tx, rx) = mpsc::channel();
        let options = Options {
            settings: Settings {
                model_up,
                dominant,
                ..Settings::default()
            },
            // A loader of the user's choice (or the tests' missing one) instead of the
            // system's.
            loader: std::env::var_os("SCREWSPLIT_OPENXR_LOADER").map(Into::into),
            ..Options::default()
        };
        let started = std::thread::Builder::new()
            .name("screwsplit-vr-start".into())
            .spawn(move || {
                let _ = tx.send(Vr::start(host, options));
            });
        if started.is_ok() {
            self.starting = Some(rx);
        }
    }

    /// Asks the session to end.
    pub fn leave(&mut self) {
        if let Some(v) = &self.vr {
            v.leave();
        }
    }

    /// Takes what happened; call once per frame. Never blocks.
    pub fn poll(&mut self) -> Option<VrEvent> {
        if let Some(rx) = &self.starting {
            match rx.try_recv() {
                Ok(Ok(vr)) => {
                    self.starting = None;
                    self.vr = Some(vr);
                    return Some(VrEvent::Started);
                }
                Ok(Err(e)) => {
                    self.starting = None;
                    return Some(VrEvent::Failed(e.to_string()));
                }
                Err(mpsc::TryRecvError::Empty) => {}
                Err(mpsc::TryRecvError::Disconnected) => {
                    self.starting = None;
                    return Some(VrEvent::Failed(
                        "the VR start-up stopped without an answer".into(),
                    ));
                }
            }
        }
        let vr = self.vr.as_ref()?;
        let st = vr.status();
        let ended = st.ended.clone();
        self.status = Some(st);
        if let Some(why) = ended {
            self.vr = None;
            return Some(VrEvent::Ended(why));
        }
        None
    }

    /// Draws the headset (a small viewing pyramid) and the hands' rays into the desktop's
    /// scene, in model coordinates; `size_mm` sets their size.
    pub fn draw(&self, scene: &mut Scene, size_mm: f64) {
        let Some(st) = self.status.as_ref().filter(|_| self.vr.is_some()) else {
            return;
        };
        if let Some((eye, fwd)) = st.head_mm {
            let f = fwd.normalize_or(-DVec3::Z);
            let side = f.cross(DVec3::Y).normalize_or(DVec3::X);
            let up = side.cross(f).normalize_or(DVec3::Y);
            let d = size_mm * 0.12;
            let tip = eye;
            let base = eye + f * d;
            let corners: Vec<DVec3> = [(-1.0, -0.7), (1.0, -0.7), (1.0, 0.7), (-1.0, 0.7)]
                .iter()
                .map(|(x, y)| base + side * (x * d * 0.6) + up * (y * d * 0.6))
                .collect();
            let color = [255, 220, 90, 255];
            scene.lines.push(Polyline {
                points: corners.clone(),
                closed: true,
                color,
                width_px: 2.0,
            });
            for c in corners {
                scene.lines.push(Polyline {
                    points: vec![tip, c],
                    closed: false,
                    color,
                    width_px: 1.5,
                });
            }
        }
        for (o, d) in &st.rays_mm {
            scene.lines.push(Polyline {
                points: vec![*o, *o + d.normalize_or(-DVec3::Z) * size_mm * 0.8],
                closed: false,
                color: [120, 220, 255, 255],
                width_px: 2.0,
            });
        }
    }
}
