//! The runtime's objects, behind one process-wide lock, and its clock.
//!
//! Handles are `kind << 48 | serial` so a handle of the wrong kind is never found. Nothing
//! blocks while holding the lock (`xrWaitFrame` sleeps outside it).

use std::collections::{BTreeMap, VecDeque};
use std::sync::{Arc, Mutex, MutexGuard};

use openxr_sys as xr;
use openxr_sys::Handle;

use crate::capture::SessionCapture;
use crate::config::Settings;
use crate::ffi::XrRes;
use crate::gl::Binding;
use crate::math::Rigid;
use crate::trace::Trace;

/// The kinds of handles, the top bits of every handle value.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Kind {
    Instance = 1,
    Session = 2,
    Space = 3,
    ActionSet = 4,
    Action = 5,
    Swapchain = 6,
}

/// The one system id (a head-mounted display).
pub(crate) const SYSTEM_ID: u64 = 1;

/// The runtime's clock: `CLOCK_MONOTONIC` in nanoseconds (so `XrTime` values are comparable
/// across instances and with the app's own monotonic clock).
pub(crate) fn now_ns() -> i64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    let (secs, nanos): (i64, i64) = (ts.tv_sec, ts.tv_nsec);
    secs * 1_000_000_000 + nanos
}

/// Wall-clock nanoseconds since the Unix epoch (for the frames log).
pub(crate) fn unix_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as i64)
        .unwrap_or(0)
}

/// A queued event.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Event {
    State {
        session: u64,
        state: xr::SessionState,
        time: i64,
    },
    ProfileChanged {
        session: u64,
    },
}

impl Event {
    pub fn session(&self) -> u64 {
        match *self {
            Event::State { session, .. } | Event::ProfileChanged { session } => session,
        }
    }
}

/// The path table of an instance: path `i + 1` is `strings[i]`.
#[derive(Default)]
pub(crate) struct Paths {
    strings: Vec<String>,
    index: BTreeMap<String, u64>,
}

impl Paths {
    pub fn intern(&mut self, s: &str) -> u64 {
        if let Some(&p) = self.index.get(s) {
            return p;
        }
        self.strings.push(s.to_owned());
        let p = self.strings.len() as u64;
        self.index.insert(s.to_owned(), p);
        p
    }

    pub fn get(&self, path: u64) -> Option<&str> {
        let i = usize::try_from(path.checked_sub(1)?).ok()?;
        self.strings.get(i).map(String::as_str)
    }

    pub fn lookup(&self, s: &str) -> Option<u64> {
        self.index.get(s).copied()
    }
}

pub(crate) struct Instance {
    pub settings: Arc<Settings>,
    pub trace: Arc<Trace>,
    pub opengl_enabled: bool,
    pub paths: Paths,
    pub events: VecDeque<Event>,
    pub gl_requirements_queried: bool,
    /// Suggested bindings by interaction profile path: (action, binding path).
    pub suggested: BTreeMap<u64, Vec<(u64, u64)>>,
    /// Whether any session attached action sets (suggestions are then refused).
    pub any_attached: bool,
}

pub(crate) struct ActionSet {
    pub instance: u64,
    pub name: String,
    pub localized: String,
    pub attached: bool,
}

pub(crate) struct Action {
    pub set: u64,
    pub instance: u64,
    pub name: String,
    pub localized: String,
    pub ty: xr::ActionType,
    pub subactions: Vec<u64>,
}

/// One action's state for one subaction path (or all, `XR_NULL_PATH`), from the last sync.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct ActionState {
    pub active: bool,
    pub b: bool,
    pub f: f32,
    pub v: [f32; 2],
    pub changed: bool,
    pub last_change: i64,
    /// For pose actions: the hand (0 left, 1 right) and whether the aim (not grip) pose.
    pub pose: Option<(usize, bool)>,
}

#[derive(Clone, Copy, Debug)]
pub(crate) enum SpaceKind {
    Reference(xr::ReferenceSpaceType),
    Action { action: u64, subaction: u64 },
}

pub(crate) struct Space {
    pub session: u64,
    pub kind: SpaceKind,
    pub offset: Rigid,
}

/// The frame loop's timing and call order.
#[derive(Debug, Default)]
pub(crate) struct FrameClock {
    pub period_ns: i64,
    pub origin_ns: i64,
    /// The last display-period boundary `xrWaitFrame` returned at (index from origin).
    pub last_index: Option<i64>,
    /// Predicted display times of waited frames not yet begun.
    pub waited: VecDeque<i64>,
    /// The begun frame's predicted display time.
    pub begun: Option<i64>,
}

pub(crate) struct Swapchain {
    pub session: u64,
    pub format: i64,
    pub width: u32,
    pub height: u32,
    pub array_size: u32,
    pub is_static: bool,
    pub textures: Vec<u32>,
    pub target: u32,
    pub next_acquire: usize,
    pub acquired: VecDeque<usize>,
    pub waited: Option<usize>,
    pub last_released: Option<usize>,
    pub static_acquired: bool,
}

pub(crate) struct Session {
    pub instance: u64,
    pub serial: u64,
    pub state: xr::SessionState,
    pub running: bool,
    /// The runtime or the app asked to end: the lifecycle goes on to STOPPING / EXITING.
    pub exit_requested: bool,
    pub view_config: xr::ViewConfigurationType,
    pub binding: Binding,
    pub clock: FrameClock,
    /// `xrEndFrame` calls so far (the trace index of the frame being made).
    pub frames_ended: u64,
    pub attached: Option<Vec<u64>>,
    /// The current interaction profile of both hands (`XR_NULL_PATH`: none).
    pub profile: u64,
    pub action_states: BTreeMap<(u64, u64), ActionState>,
    pub capture: SessionCapture,
}

/// Every object of the runtime.
pub(crate) struct Runtime {
    next_serial: u64,
    pub instances: BTreeMap<u64, Instance>,
    pub sessions: BTreeMap<u64, Session>,
    pub spaces: BTreeMap<u64, Space>,
    pub action_sets: BTreeMap<u64, ActionSet>,
    pub actions: BTreeMap<u64, Action>,
    pub swapchains: BTreeMap<u64, Swapchain>,
}

static RUNTIME: Mutex<Runtime> = Mutex::new(Runtime {
    next_serial: 1,
    instances: BTreeMap::new(),
    sessions: BTreeMap::new(),
    spaces: BTreeMap::new(),
    action_sets: BTreeMap::new(),
    actions: BTreeMap::new(),
    swapchains: BTreeMap::new(),
});

/// Locks the runtime (a panic elsewhere does not poison it for the app).
pub(crate) fn lock() -> MutexGuard<'static, Runtime> {
    RUNTIME.lock().unwrap_or_else(|e| e.into_inner())
}

impl Runtime {
    pub fn new_handle(&mut self, kind: Kind) -> u64 {
        let serial = self.next_serial;
        self.next_serial += 1;
        ((kind as u64) << 48) | serial
    }

    pub fn instance(&self, h: xr::Instance) -> XrRes<&Instance> {
        self.instances
            .get(&h.into_raw())
            .ok_or(xr::Result::ERROR_HANDLE_INVALID)
    }

    pub fn instance_mut(&mut self, h: xr::Instance) -> XrRes<&mut Instance> {
        self.instances
            .get_mut(&h.into_raw())
            .ok_or(xr::Result::ERROR_HANDLE_INVALID)
    }

    pub fn session(&self, h: xr::Session) -> XrRes<&Session> {
        self.sessions
            .get(&h.into_raw())
            .ok_or(xr::Result::ERROR_HANDLE_INVALID)
    }

    pub fn session_mut(&mut self, h: xr::Session) -> XrRes<&mut Session> {
        self.sessions
            .get_mut(&h.into_raw())
            .ok_or(xr::Result::ERROR_HANDLE_INVALID)
    }

    /// Queues a session-state change and records it as the session's state.
    pub fn set_state(&mut self, session: u64, state: xr::SessionState) {
        let time = now_ns();
        let Some(s) = self.sessions.get_mut(&session) else {
            return;
        };
        s.state = state;
        s.capture.log_state(s.serial, state, time);
        let instance = s.instance;
        if let Some(i) = self.instances.get_mut(&instance) {
            i.events.push_back(Event::State {
                session,
                state,
                time,
            });
        }
    }

    /// The runtime (or the app, through `xrRequestExitSession`) ends a running session:
    /// FOCUSED → VISIBLE → SYNCHRONIZED → STOPPING, as the lifecycle requires.
    pub fn begin_stopping(&mut self, session: u64) {
        let Some(s) = self.sessions.get_mut(&session) else {
            return;
        };
        s.exit_requested = true;
        if !s.running || s.state == xr::SessionState::STOPPING {
            return;
        }
        let state = s.state;
        if state == xr::SessionState::FOCUSED {
            self.set_state(session, xr::SessionState::VISIBLE);
        }
        if state == xr::SessionState::FOCUSED || state == xr::SessionState::VISIBLE {
            self.set_state(session, xr::SessionState::SYNCHRONIZED);
        }
        if state == xr::SessionState::READY {
            // Begun but no frame waited yet: the loop counts as synchronized first.
            self.set_state(session, xr::SessionState::SYNCHRONIZED);
        }
        self.set_state(session, xr::SessionState::STOPPING);
    }

    /// Destroys a session and everything made from it.
    pub fn destroy_session(&mut self, session: u64) -> Option<Session> {
        let s = self.sessions.remove(&session)?;
        self.spaces.retain(|_, sp| sp.session != session);
        let chains: Vec<u64> = self
            .swapchains
            .iter()
            .filter(|(_, c)| c.session == session)
            .map(|(h, _)| *h)
            .collect();
        for h in chains {
            if let Some(c) = self.swapchains.remove(&h) {
                crate::swapchain::delete_textures(&s.binding, &c);
            }
        }
        if let Some(i) = self.instances.get_mut(&s.instance) {
            i.events.retain(|e| e.session() != session);
        }
        Some(s)
    }
}
