//! The editor's door to the document: a [`HostHandle`], the latest [`Snapshot`], and what
//! each request still in flight was sent for. The desktop owns the [`Host`]; a second
//! front end (VR) gets its own handle from [`Doc::handle`].

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use screwsplit_core::document::{Command, MergeKey, Session};
use screwsplit_core::host::{
    Host, HostConfig, HostHandle, OpenSource, Origin, Reply, Request, Snapshot, Ticket,
};

use super::edit::EditTarget;

/// What a request was sent for, so its reply can be acted on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Purpose {
    /// A command, undo or redo: the snapshot says what changed.
    Edit,
    /// Opening a document: the editor resets its selection and view.
    Open,
    /// Writing the parts folder.
    Export,
    /// Optimizing the section of this edit, as it was when asked.
    Optimize(EditTarget, screwsplit_core::pipeline::CutParams),
    /// Planning "Split to fit".
    Plan,
    /// Removing or (re)starting the recovery file.
    ClearRecovery,
}

/// The host handle, the latest snapshot and the requests in flight.
pub struct Doc {
    /// The host, when this editor owns it (dropped last, after the handle).
    host: Option<Host>,
    handle: HostHandle,
    snap: Arc<Snapshot>,
    pending: HashMap<Ticket, Purpose>,
}

impl Doc {
    /// A document on `session` in a host of this editor's.
    pub fn new(session: Session, origin: Origin, recovery_file: Option<PathBuf>) -> Doc {
        Doc::with_config(
            session,
            origin,
            HostConfig {
                recovery_file,
                fault: None,
                painter: Some(screwsplit_render::picture::painter_factory()),
            },
        )
    }

    /// [`Doc::new`] with a whole host configuration (tests inject faults with it).
    pub fn with_config(session: Session, origin: Origin, config: HostConfig) -> Doc {
        let host = Host::spawn(session, origin, config);
        let handle = host.handle();
        let snap = handle.snapshot();
        Doc {
            host: Some(host),
            handle,
            snap,
            pending: HashMap::new(),
        }
    }

    /// A document reached through someone else's host.
    pub fn from_handle(handle: HostHandle) -> Doc {
        let snap = handle.snapshot();
        Doc {
            host: None,
            handle,
            snap,
            pending: HashMap::new(),
        }
    }

    /// A new handle on the same host (for another front end).
    pub fn handle(&self) -> HostHandle {
        self.handle.clone()
    }

    /// True when this editor owns the host.
    pub fn owns_host(&self) -> bool {
        self.host.is_some()
    }

    /// The snapshot the editor shows.
    pub fn snap(&self) -> &Arc<Snapshot> {
        &self.snap
    }

    /// Asks the host to wake `wake` when something arrives.
    pub fn set_waker(&self, wake: impl Fn() + Send + Sync + 'static) {
        self.handle.set_waker(wake);
    }

    /// Sends `request` for `purpose`.
    pub fn send(&mut self, request: Request, purpose: Purpose) -> Ticket {
        let t = self.handle.send(request);
        self.pending.insert(t, purpose);
        t
    }

    /// Sends a command (one undo step, or part of the gesture `merge`).
    pub fn apply(&mut self, command: Command, merge: Option<MergeKey>) -> Ticket {
        self.send(Request::Apply { command, merge }, Purpose::Edit)
    }

    /// Opens `source` as the new document.
    pub fn open(&mut self, source: OpenSource) -> Ticket {
        self.send(Request::Open(source), Purpose::Open)
    }

    /// Takes the latest snapshot and the replies that arrived; call once per frame. The
    /// bool is true when the snapshot is a new one.
    pub fn poll(&mut self) -> (bool, Vec<(Purpose, Reply)>) {
        let mut replies: Vec<(Purpose, Reply)> = self
            .handle
            .poll()
            .into_iter()
            .map(|r| {
                let p = self.pending.remove(&r.ticket).unwrap_or(Purpose::Edit);
                (p, r)
            })
            .collect();
        // A host that stopped answers nothing more: what was in flight failed.
        if self.handle.stopped() {
            let generation = self.snap.generation;
            replies.extend(self.pending.drain().map(|(ticket, p)| {
                let reply = Reply {
                    ticket,
                    label: "the last request".into(),
                    result: Err(screwsplit_core::host::HostError::Stopped),
                    generation,
                };
                (p, reply)
            }));
        }
        let latest = self.handle.snapshot();
        let fresh = latest.generation != self.snap.generation;
        self.snap = latest;
        (fresh, replies)
    }

    /// True while one of this editor's requests is queued or running.
    pub fn waiting(&self) -> bool {
        !self.pending.is_empty()
    }

    /// True while a request of any front end is queued or running (never once the host
    /// has stopped).
    pub fn busy(&self) -> bool {
        (self.snap.busy() && !self.handle.stopped()) || self.waiting()
    }

    /// True while a request of this editor of `purpose` is in flight.
    pub fn waiting_for(&self, purpose: Purpose) -> bool {
        self.pending.values().any(|p| *p == purpose)
    }

    /// Asks the running request to stop.
    pub fn cancel(&self) {
        self.handle.cancel();
    }

    /// Blocks until the host is idle (tests, scripts, quitting).
    pub fn wait_idle(&self, timeout: Duration) -> bool {
        self.handle.wait_idle(timeout)
    }
}
