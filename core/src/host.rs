//! The document host: one [`Session`] on a worker thread, reached by any number of front
//! ends (the desktop editor, the VR mode, scripts) through cloneable [`HostHandle`]s.
//!
//! Commands go in ([`HostHandle::send`]); immutable [`Snapshot`]s come out
//! ([`HostHandle::snapshot`]), and each handle gets the [`Reply`] to each of its own
//! requests ([`HostHandle::poll`]). A front end drains its handle once per frame and never
//! blocks: the worker runs one request at a time, in the order they arrive, whoever sent
//! them, so undo undoes the last command of any front end.
//!
//! The host also keeps the recovery file: after every request that changes the document it
//! writes the project there, whichever front end sent it. A request that panics is caught:
//! the session is as it was before the request (see [`Session`]'s invariant), the last good
//! snapshot stays published with the error in [`Snapshot::last_error`], and the next
//! request runs normally.
//!
//! Architecture invariant: nothing here knows about windows, GL or XR; a front end is
//! anything that holds a handle.

use std::collections::{BTreeMap, HashMap};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError, Weak};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use glam::DVec3;

use crate::document::{self, Command, MergeKey, PartsTree, Project, Session};
use crate::error::Error;
use crate::export::{self, ExportSummary};
use crate::geom::Aabb;
use crate::ids::PartId;
use crate::mesh::MeshKey;
use crate::open;
use crate::optimize::{self, OptimizeSettings, Optimized};
use crate::pipeline::CutParams;
use crate::progress::Progress;

/// What to open as the new document.
#[derive(Clone, Debug, PartialEq)]
pub enum OpenSource {
    /// A model file, or [`open::DEMO_ARG`], repaired on load as `repair` says (the
    /// lossless fixes always).
    Model {
        /// The path or `@demo`.
        model: String,
        /// The shape-changing repairs to run on load.
        repair: crate::repair::RepairOptions,
    },
    /// A `.screwsplit` project file.
    ProjectFile(PathBuf),
    /// A project recovered after a crash (relative model paths are relative to the
    /// working folder).
    Recovered(Project),
}

/// A request to the host.
#[derive(Clone, Debug, PartialEq)]
pub enum Request {
    /// Applies a command; commands with the same merge key in a row are one undo step.
    Apply {
        /// The command.
        command: Command,
        /// The gesture it belongs to (a drag, a grab), if any.
        merge: Option<MergeKey>,
    },
    /// Undoes the last step, whoever made it.
    Undo,
    /// Redoes the last undone step.
    Redo,
    /// Replaces the document (history starts anew).
    Open(OpenSource),
    /// Writes the parts folder.
    Export {
        /// The folder to write (replaced atomically).
        folder: PathBuf,
    },
    /// Runs the section optimizer on part `part` for `params` (changes nothing: the
    /// answer comes back in the reply).
    Optimize {
        /// The part the section cuts.
        part: PartId,
        /// The section and connector as edited.
        params: CutParams,
    },
    /// Plans "Split to fit" for the document as it is (changes nothing: the plan comes
    /// back in the reply; the front end applies it as ordinary cuts, one undo step).
    Plan {
        /// The printer, the part limit and the cut every planned cut copies.
        settings: crate::plan::FitSettings,
    },
    /// Writes a fit-test coupon into `folder` (changes nothing in the document).
    Coupon {
        /// What to make.
        spec: crate::coupon::CouponSpec,
        /// The printer whose bed the coupon's plate is packed for.
        printer: crate::document::PrinterSettings,
        /// The folder to write (the export's rules).
        folder: PathBuf,
    },
    /// Removes the recovery file (a clean quit).
    ClearRecovery,
    /// Starts (or stops, with `None`) writing the recovery file there, writing the current
    /// project at once. A front end that finds a recovery file from a crash starts the host
    /// without one, so the crashed session's file is not overwritten before the user has
    /// restored or discarded it.
    SetRecoveryFile(Option<PathBuf>),
}

impl Request {
    /// A short label for progress bars and messages.
    pub fn label(&self) -> String {
        match self {
            Request::Apply { command, .. } => command.label(),
            Request::Undo => "Undo".into(),
            Request::Redo => "Redo".into(),
            Request::Open(OpenSource::Model { model, .. }) => format!("Open {model}"),
            Request::Open(OpenSource::ProjectFile(p)) => format!("Open {}", p.display()),
            Request::Open(OpenSource::Recovered(_)) => "Restore the recovered session".into(),
            Request::Export { folder } => format!("Export to {}", folder.display()),
            Request::Optimize { .. } => "Optimize section".into(),
            Request::Plan { .. } => "Split to fit".into(),
            Request::Coupon { folder, .. } => format!("Fit-test coupon to {}", folder.display()),
            Request::ClearRecovery => "Clear the recovery file".into(),
            Request::SetRecoveryFile(_) => "Keep a recovery file".into(),
        }
    }
}

/// Identifies one request of one handle; its [`Reply`] carries it back.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Ticket(pub u64);

/// What a request did, when it succeeded.
#[derive(Clone, Debug)]
pub enum Outcome {
    /// The document changed (a new snapshot is published).
    Changed,
    /// Nothing to do (undo with an empty history, …).
    Unchanged,
    /// A new document was opened.
    Opened,
    /// The parts folder was written.
    Exported(ExportSummary),
    /// The optimizer's answer.
    Optimized(Box<Optimized>),
    /// The planner's answer.
    Planned(Box<crate::plan::Plan>),
    /// The coupon's folder was written.
    CouponWritten(ExportSummary),
}

/// Why a request failed. Matched by variant, never by its text.
#[derive(Clone, Debug, thiserror::Error)]
pub enum HostError {
    /// The request was cancelled; nothing changed.
    #[error("\"{label}\" cancelled; nothing changed")]
    Cancelled {
        /// The request's label.
        label: String,
    },
    /// The request failed with a core error (bad section, unreadable file, …); nothing
    /// changed.
    #[error("{label}: {error}")]
    Failed {
        /// The request's label.
        label: String,
        /// What went wrong.
        error: Arc<Error>,
    },
    /// The request panicked: a bug. The document is as it was before the request.
    #[error("{label}: internal error ({message}); the project is as it was before, and you can go on working")]
    Panicked {
        /// The request's label.
        label: String,
        /// The panic's message.
        message: String,
    },
    /// The host's worker is gone (the host was shut down).
    #[error("the document host has stopped; restart screwsplit")]
    Stopped,
}

/// The answer to one request, sent to the handle that made it.
#[derive(Clone, Debug)]
pub struct Reply {
    /// The request's ticket.
    pub ticket: Ticket,
    /// The request's label.
    pub label: String,
    /// What it did.
    pub result: Result<Outcome, HostError>,
    /// The generation of the snapshot published after it ran.
    pub generation: u64,
}

/// Facts about one leaf part, computed on the host thread (cached by mesh content).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PartFacts {
    /// Triangle count.
    pub triangles: usize,
    /// Volume, mm³.
    pub volume_mm3: f64,
    /// Bounding box as modelled, mm.
    pub bbox: Aabb,
    /// Size in print orientation, mm.
    pub print_size_mm: DVec3,
    /// Fits the printer's build volume in print orientation.
    pub fits: bool,
}

/// Where the open document came from.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Origin {
    /// The model argument (`@demo` or a path).
    pub model: String,
    /// The project file it was opened from, if any.
    pub project_file: Option<PathBuf>,
    /// True for a session restored from the recovery file (its changes are saved nowhere).
    pub recovered: bool,
}

/// The request the worker is running.
#[derive(Clone, Debug)]
pub struct JobStatus {
    /// Its label.
    pub label: String,
    /// Its progress (live: read it every frame) and its cancel flag.
    pub progress: Arc<Progress>,
    /// When it started.
    pub started: Instant,
}

/// An immutable view of the document, published after every change.
///
/// Invariant: `generation` grows by one with every snapshot published; `revision` grows
/// when the project or tree changes and `document` when a new document is opened. Two
/// snapshots with the same `revision` have the same project and tree (the same `Arc`s).
#[derive(Clone, Debug)]
pub struct Snapshot {
    /// Sequence number of this snapshot.
    pub generation: u64,
    /// Number of the document state (project and tree).
    pub revision: u64,
    /// Number of the open document: bumped on every open.
    pub document: u64,
    /// The project.
    pub project: Arc<Project>,
    /// The parts tree.
    pub tree: Arc<PartsTree>,
    /// Facts per leaf part.
    pub facts: Arc<BTreeMap<PartId, PartFacts>>,
    /// Undo labels, oldest first.
    pub undo: Arc<[String]>,
    /// Redo labels, next first.
    pub redo: Arc<[String]>,
    /// Where the document came from.
    pub origin: Arc<Origin>,
    /// The request running now, if any.
    pub job: Option<JobStatus>,
    /// Requests waiting behind it.
    pub queued: usize,
    /// The last request's failure, until a later request succeeds.
    pub last_error: Option<HostError>,
    /// Why the recovery file could not be written, if it could not.
    pub recovery_error: Option<String>,
    /// The source model's largest extent, mm.
    pub model_size_mm: f64,
    /// The source model's bounding box, mm (so a frame need not walk the mesh).
    pub model_box: Aabb,
    /// What the repair on load did to the model (empty: nothing was needed).
    pub repair: Arc<crate::repair::RepairReport>,
}

impl Snapshot {
    /// True while a request runs or waits.
    pub fn busy(&self) -> bool {
        self.job.is_some() || self.queued > 0
    }
}

/// An export's painter, made on the calling (worker) thread by `config`'s factory; one
/// that cannot be made paints nothing and says why.
fn painter(config: &HostConfig) -> Option<Box<dyn crate::picture::Painter>> {
    config
        .painter
        .as_ref()
        .map(|make| make().unwrap_or_else(|why| Box::new(crate::picture::Unavailable(why))))
}

/// What a folder written from the host must not touch: the document's model file.
fn source_guard(s: &Session) -> export::ExportGuard {
    export::ExportGuard {
        protect: s.project().source.path.iter().cloned().collect(),
        force: false,
    }
}

/// Called on the worker just before each request runs, inside the panic guard: lets tests
/// inject a failure (panic) into a chosen request.
pub type FaultHook = Arc<dyn Fn(&Request) + Send + Sync>;

/// How a host runs.
#[derive(Clone, Default)]
pub struct HostConfig {
    /// Where the recovery file goes (`None`: no recovery file).
    pub recovery_file: Option<PathBuf>,
    /// Test-only fault injection (see [`FaultHook`]).
    pub fault: Option<FaultHook>,
    /// Makes the painter of an export's pictures, on the worker thread, once per export
    /// (`None`: exports go without pictures and say so).
    pub painter: Option<crate::picture::PainterFactory>,
}

type Waker = Box<dyn Fn() + Send + Sync>;

/// One handle's mailbox: its replies and how to wake its front end.
struct Subscriber {
    replies: Sender<Reply>,
    waker: Mutex<Option<Waker>>,
}

struct State {
    latest: Arc<Snapshot>,
    next_ticket: u64,
    queued: usize,
    /// Requests not finished yet (queued or running).
    unfinished: usize,
    stopped: bool,
}

struct Shared {
    state: Mutex<State>,
    changed: Condvar,
    subscribers: Mutex<Vec<Weak<Subscriber>>>,
    /// The running request's progress (for [`HostHandle::cancel`]).
    current: Mutex<Option<Arc<Progress>>>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panic is caught around every request, never while a lock is held; a poisoned
    // lock still holds consistent data.
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

impl Shared {
    fn wake_all(&self) {
        let subs = lock(&self.subscribers);
        for s in subs.iter().filter_map(Weak::upgrade) {
            if let Some(w) = lock(&s.waker).as_ref() {
                w();
            }
        }
    }
}

struct Envelope {
    ticket: Ticket,
    request: Request,
    reply_to: Weak<Subscriber>,
}

/// A front end's door to the host: cloneable, `Send`. Each clone has its own reply
/// mailbox; all see the same snapshots.
pub struct HostHandle {
    tx: Sender<Envelope>,
    shared: Arc<Shared>,
    me: Arc<Subscriber>,
    rx: Receiver<Reply>,
    /// Replies taken out of `rx` by a wait but not yet polled.
    early: Vec<Reply>,
}

impl Clone for HostHandle {
    fn clone(&self) -> HostHandle {
        HostHandle::subscribe(self.tx.clone(), self.shared.clone())
    }
}

impl HostHandle {
    fn subscribe(tx: Sender<Envelope>, shared: Arc<Shared>) -> HostHandle {
        let (rtx, rx) = mpsc::channel();
        let me = Arc::new(Subscriber {
            replies: rtx,
            waker: Mutex::new(None),
        });
        {
            let mut subs = lock(&shared.subscribers);
            subs.retain(|w| w.strong_count() > 0);
            subs.push(Arc::downgrade(&me));
        }
        HostHandle {
            tx,
            shared,
            me,
            rx,
            early: Vec::new(),
        }
    }

    /// Calls `wake` (on the host thread) whenever a snapshot is published or a reply to
    /// this handle is sent: a UI asks for a repaint there.
    pub fn set_waker(&self, wake: impl Fn() + Send + Sync + 'static) {
        *lock(&self.me.waker) = Some(Box::new(wake));
    }

    /// Queues `request`; its reply comes to this handle's [`HostHandle::poll`]. Never
    /// blocks. After the host stopped, the reply is [`HostError::Stopped`] at once.
    pub fn send(&self, request: Request) -> Ticket {
        let ticket = {
            let mut st = lock(&self.shared.state);
            st.next_ticket += 1;
            let t = Ticket(st.next_ticket);
            if !st.stopped {
                st.queued += 1;
                st.unfinished += 1;
            }
            t
        };
        let label = request.label();
        let env = Envelope {
            ticket,
            request,
            reply_to: Arc::downgrade(&self.me),
        };
        if self.tx.send(env).is_err() {
            {
                let mut st = lock(&self.shared.state);
                st.stopped = true;
            }
            let _ = self.me.replies.send(Reply {
                ticket,
                label,
                result: Err(HostError::Stopped),
                generation: self.snapshot().generation,
            });
        }
        ticket
    }

    /// [`HostHandle::send`] of a command.
    pub fn apply(&self, command: Command, merge: Option<MergeKey>) -> Ticket {
        self.send(Request::Apply { command, merge })
    }

    /// The latest snapshot (a brief lock, never a wait for work).
    pub fn snapshot(&self) -> Arc<Snapshot> {
        lock(&self.shared.state).latest.clone()
    }

    /// The replies to this handle's requests that arrived since the last call, in order.
    pub fn poll(&mut self) -> Vec<Reply> {
        let mut out = std::mem::take(&mut self.early);
        out.extend(self.rx.try_iter());
        out
    }

    /// Asks the running request to stop; it then fails with [`HostError::Cancelled`] and
    /// changes nothing. Queued requests still run.
    pub fn cancel(&self) {
        if let Some(p) = lock(&self.shared.current).as_ref() {
            p.cancel();
        }
    }

    /// Blocks until the reply to `ticket` arrives (at most `timeout`) and returns it;
    /// other replies stay for [`HostHandle::poll`]. For tests, scripts and the CLI.
    pub fn wait(&mut self, ticket: Ticket, timeout: Duration) -> Option<Reply> {
        if let Some(i) = self.early.iter().position(|r| r.ticket == ticket) {
            return Some(self.early.remove(i));
        }
        let end = Instant::now() + timeout;
        loop {
            let left = end.saturating_duration_since(Instant::now());
            match self.rx.recv_timeout(left) {
                Ok(r) if r.ticket == ticket => return Some(r),
                Ok(r) => self.early.push(r),
                Err(RecvTimeoutError::Timeout) | Err(RecvTimeoutError::Disconnected) => {
                    return None
                }
            }
        }
    }

    /// True once the host's worker has stopped: requests in flight get no reply, new ones
    /// are answered [`HostError::Stopped`].
    pub fn stopped(&self) -> bool {
        lock(&self.shared.state).stopped
    }

    /// Blocks until no request is queued or running (at most `timeout`); true when idle.
    pub fn wait_idle(&self, timeout: Duration) -> bool {
        let end = Instant::now() + timeout;
        let mut st = lock(&self.shared.state);
        while st.unfinished > 0 && !st.stopped {
            let left = end.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return false;
            }
            st = self
                .shared
                .changed
                .wait_timeout(st, left)
                .unwrap_or_else(PoisonError::into_inner)
                .0;
        }
        true
    }
}

/// The host: owns the worker thread. Dropping it stops the worker after the request it is
/// running (queued requests are answered [`HostError::Stopped`]).
pub struct Host {
    handle: HostHandle,
    worker: Option<JoinHandle<()>>,
    stop: Sender<Envelope>,
}

impl Host {
    /// Starts a host on `session`, opened from `origin`.
    pub fn spawn(session: Session, origin: Origin, config: HostConfig) -> Host {
        let (tx, rx) = mpsc::channel::<Envelope>();
        let mut worker = Worker {
            session,
            origin: Arc::new(origin),
            config,
            revision: 1,
            document: 1,
            generation: 0,
            facts_cache: HashMap::new(),
            last_error: None,
            recovery_error: None,
            shared: Arc::new(Shared {
                state: Mutex::new(State {
                    latest: Arc::new(placeholder_snapshot()),
                    next_ticket: 0,
                    queued: 0,
                    unfinished: 0,
                    stopped: false,
                }),
                changed: Condvar::new(),
                subscribers: Mutex::new(Vec::new()),
                current: Mutex::new(None),
            }),
            cached: None,
        };
        worker.publish(None);
        let shared = worker.shared.clone();
        let handle = HostHandle::subscribe(tx.clone(), shared);
        let thread = std::thread::Builder::new()
            .name("screwsplit-host".into())
            .spawn(move || {
                // However the worker ends (a panic outside a request included), the
                // handles learn it: `stopped` is set and waiters wake.
                let _guard = StopOnExit(worker.shared.clone());
                worker.run(rx)
            });
        let worker = match thread {
            Ok(t) => Some(t),
            Err(_) => {
                let mut st = lock(&handle.shared.state);
                st.stopped = true;
                None
            }
        };
        Host {
            handle,
            worker,
            stop: tx,
        }
    }

    /// A new handle (its own reply mailbox).
    pub fn handle(&self) -> HostHandle {
        self.handle.clone()
    }
}

impl Drop for Host {
    fn drop(&mut self) {
        {
            let mut st = lock(&self.handle.shared.state);
            st.stopped = true;
        }
        if let Some(p) = lock(&self.handle.shared.current).as_ref() {
            p.cancel();
        }
        // Wake the worker if it waits for work: a request with no reply address.
        let _ = self.stop.send(Envelope {
            ticket: Ticket(0),
            request: Request::Undo,
            reply_to: Weak::new(),
        });
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
    }
}

/// Marks the host stopped when the worker thread ends, normally or by a panic.
struct StopOnExit(Arc<Shared>);

impl Drop for StopOnExit {
    fn drop(&mut self) {
        let mut st = lock(&self.0.state);
        st.stopped = true;
        st.unfinished = 0;
        drop(st);
        self.0.changed.notify_all();
        self.0.wake_all();
    }
}

fn placeholder_snapshot() -> Snapshot {
    Snapshot {
        generation: 0,
        revision: 0,
        document: 0,
        project: Arc::new(Project::new(document::SourceModel {
            path: None,
            builtin: None,
            sha256: String::new(),
            units: "mm".into(),
            scale: 1.0,
            repair: false,
            solidify_voxels: None,
        })),
        tree: Arc::new(PartsTree::default()),
        facts: Arc::new(BTreeMap::new()),
        undo: Arc::from(Vec::new()),
        redo: Arc::from(Vec::new()),
        origin: Arc::new(Origin::default()),
        job: None,
        queued: 0,
        last_error: None,
        recovery_error: None,
        model_size_mm: 0.0,
        model_box: Aabb::EMPTY,
        repair: Arc::default(),
    }
}

/// Size facts of one mesh that do not depend on the printer.
#[derive(Clone, Copy)]
struct SizeFacts {
    triangles: usize,
    volume_mm3: f64,
    bbox: Aabb,
    print_size_mm: DVec3,
}

struct Worker {
    session: Session,
    origin: Arc<Origin>,
    config: HostConfig,
    revision: u64,
    document: u64,
    generation: u64,
    /// Print sizes by (mesh, build volume): the print orientation depends on the printer.
    facts_cache: HashMap<(MeshKey, [u64; 3]), SizeFacts>,
    last_error: Option<HostError>,
    recovery_error: Option<String>,
    shared: Arc<Shared>,
    /// The document part of the last snapshot, re-used while the revision stands.
    cached: Option<DocumentPart>,
}

/// The parts of a snapshot that change only with the document's revision.
#[derive(Clone)]
struct DocumentPart {
    revision: u64,
    project: Arc<Project>,
    tree: Arc<PartsTree>,
    facts: Arc<BTreeMap<PartId, PartFacts>>,
    model_size_mm: f64,
    model_box: Aabb,
}

/// A new session on `src`, and where it came from.
fn open_source(src: OpenSource) -> crate::Result<(Session, Origin)> {
    Ok(match src {
        OpenSource::Model { model, repair } => {
            let s = open::open_model(&model, None, repair)?;
            let origin = Origin {
                model,
                project_file: None,
                recovered: false,
            };
            (s, origin)
        }
        OpenSource::ProjectFile(p) => {
            let s = open::open_project_file(&p)?;
            let origin = Origin {
                model: open::model_arg(&s),
                project_file: Some(p),
                recovered: false,
            };
            (s, origin)
        }
        OpenSource::Recovered(project) => {
            let s = open::open_project(project, std::path::Path::new("."))?;
            let origin = Origin {
                model: open::model_arg(&s),
                project_file: None,
                recovered: true,
            };
            (s, origin)
        }
    })
}

fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "a panic without a message".into()
    }
}

impl Worker {
    fn run(&mut self, rx: Receiver<Envelope>) {
        while let Ok(env) = rx.recv() {
            let label = env.request.label();
            let progress = Arc::new(Progress::new());
            // Checked and installed under the state lock: a shutdown either comes first
            // (and this request is answered Stopped) or finds this progress to cancel.
            let stopped = {
                let mut st = lock(&self.shared.state);
                if !st.stopped {
                    st.queued = st.queued.saturating_sub(1);
                    *lock(&self.shared.current) = Some(progress.clone());
                }
                st.stopped
            };
            if stopped {
                self.finish(env, Err(HostError::Stopped), false);
                // Answer whatever is still queued, then stop.
                while let Ok(env) = rx.try_recv() {
                    self.finish(env, Err(HostError::Stopped), false);
                }
                break;
            }
            self.publish(Some(JobStatus {
                label: label.clone(),
                progress: progress.clone(),
                started: Instant::now(),
            }));
            self.session.set_progress(progress.clone());
            let fault = self.config.fault.clone();
            let request = env.request.clone();
            let result = catch_unwind(AssertUnwindSafe(|| {
                if let Some(f) = &fault {
                    f(&request);
                }
                self.execute(request, &progress)
            }));
            *lock(&self.shared.current) = None;
            let result = match result {
                Ok(Ok(outcome)) => Ok(outcome),
                Ok(Err(Error::Cancelled)) => Err(HostError::Cancelled { label }),
                Ok(Err(e)) => Err(HostError::Failed {
                    label,
                    error: Arc::new(e),
                }),
                Err(p) => Err(HostError::Panicked {
                    label,
                    message: panic_message(p.as_ref()),
                }),
            };
            let changed = matches!(result, Ok(Outcome::Changed | Outcome::Opened));
            if changed {
                self.revision += 1;
                self.write_recovery();
            }
            match &result {
                Ok(_) => self.last_error = None,
                Err(e) => self.last_error = Some(e.clone()),
            }
            self.finish(env, result, true);
        }
        let mut st = lock(&self.shared.state);
        st.stopped = true;
        st.unfinished = 0;
        self.shared.changed.notify_all();
    }

    /// Publishes the state after a request and sends its reply.
    fn finish(&mut self, env: Envelope, result: Result<Outcome, HostError>, ran: bool) {
        if ran {
            self.publish(None);
        }
        let label = env.request.label();
        {
            let mut st = lock(&self.shared.state);
            if !ran {
                st.queued = st.queued.saturating_sub(1);
            }
            st.unfinished = st.unfinished.saturating_sub(1);
        }
        if let Some(sub) = env.reply_to.upgrade() {
            let _ = sub.replies.send(Reply {
                ticket: env.ticket,
                label,
                result,
                generation: self.generation,
            });
        }
        self.shared.changed.notify_all();
        self.shared.wake_all();
    }

    fn execute(&mut self, request: Request, progress: &Progress) -> crate::Result<Outcome> {
        let s = &mut self.session;
        match request {
            Request::Apply { command, merge } => {
                s.apply_merging(command, merge)?;
                Ok(Outcome::Changed)
            }
            Request::Undo => Ok(if s.undo()? {
                Outcome::Changed
            } else {
                Outcome::Unchanged
            }),
            Request::Redo => Ok(if s.redo()? {
                Outcome::Changed
            } else {
                Outcome::Unchanged
            }),
            Request::Open(src) => {
                let (session, origin) = open_source(src)?;
                self.session = session;
                self.origin = Arc::new(origin);
                self.document += 1;
                self.facts_cache.clear();
                Ok(Outcome::Opened)
            }
            Request::Export { folder } => {
                let mut painter = painter(&self.config);
                let summary = export::export_folder(
                    s.project(),
                    s.tree(),
                    &folder,
                    &source_guard(s),
                    painter
                        .as_mut()
                        .map(|p| &mut **p as &mut dyn crate::picture::Painter),
                )?;
                Ok(Outcome::Exported(summary))
            }
            Request::Optimize { part, params } => {
                let mesh = s
                    .tree()
                    .parts
                    .get(&part)
                    .map(|p| p.mesh.clone())
                    .ok_or_else(|| {
                        Error::Project(format!(
                            "part {part} is gone (the document changed); place the section again"
                        ))
                    })?;
                let o = optimize::optimize(
                    &mesh,
                    &params,
                    s.evaluator().tolerances(),
                    &OptimizeSettings::default(),
                    progress,
                )?;
                Ok(Outcome::Optimized(Box::new(o)))
            }
            Request::Plan { settings } => {
                let plan = crate::plan::plan(s.project(), s.source(), &settings, progress)?;
                Ok(Outcome::Planned(Box::new(plan)))
            }
            Request::Coupon {
                spec,
                printer,
                folder,
            } => {
                let made = crate::coupon::make(&spec)?;
                let mut painter = painter(&self.config);
                let summary = export::export_coupon(
                    &made,
                    &crate::limits::printer(printer)?,
                    &folder,
                    &source_guard(s),
                    painter
                        .as_mut()
                        .map(|p| &mut **p as &mut dyn crate::picture::Painter),
                )?;
                Ok(Outcome::CouponWritten(summary))
            }
            Request::SetRecoveryFile(path) => {
                self.config.recovery_file = path;
                self.write_recovery();
                Ok(Outcome::Unchanged)
            }
            Request::ClearRecovery => {
                if let Some(p) = &self.config.recovery_file {
                    match std::fs::remove_file(p) {
                        Ok(()) => {}
                        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                        Err(e) => return Err(Error::io(p, e)),
                    }
                }
                Ok(Outcome::Unchanged)
            }
        }
    }

    fn write_recovery(&mut self) {
        let Some(path) = self.config.recovery_file.clone() else {
            return;
        };
        let r = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => {
                std::fs::create_dir_all(d).map_err(|e| Error::io(d, e))
            }
            _ => Ok(()),
        }
        .and_then(|_| {
            // A model path relative to the working folder would not be found when the
            // recovered session is opened from elsewhere: the recovery file has it absolute.
            let mut p = self.session.project().clone();
            if let Some(m) = &p.source.path {
                if m.is_relative() {
                    if let Ok(abs) = std::fs::canonicalize(m) {
                        p.source.path = Some(abs);
                    }
                }
            }
            p.save(&path)
        });
        self.recovery_error = r
            .err()
            .map(|e| format!("could not write the recovery file: {e}"));
    }

    fn facts(&mut self, tree: &PartsTree, project: &Project) -> BTreeMap<PartId, PartFacts> {
        let mut out = BTreeMap::new();
        for p in tree.leaves() {
            let build = project.printer.build_volume_mm;
            let size = *self
                .facts_cache
                .entry((p.key, build.map(f64::to_bits)))
                .or_insert_with(|| {
                    let (m, _) = export::print_orientation_for(p, build);
                    SizeFacts {
                        triangles: p.mesh.triangles.len(),
                        volume_mm3: p.mesh.signed_volume(),
                        bbox: p.mesh.bbox(),
                        print_size_mm: m.bbox().size(),
                    }
                });
            out.insert(
                p.id,
                PartFacts {
                    triangles: size.triangles,
                    volume_mm3: size.volume_mm3,
                    bbox: size.bbox,
                    print_size_mm: size.print_size_mm,
                    fits: export::fits(size.print_size_mm, &project.printer),
                },
            );
        }
        // Keep only facts of live meshes (stud parts included).
        let live: std::collections::HashSet<MeshKey> = tree.parts.values().map(|p| p.key).collect();
        self.facts_cache.retain(|(k, _), _| live.contains(k));
        out
    }

    /// Publishes a snapshot of the current state.
    fn publish(&mut self, job: Option<JobStatus>) {
        let doc = match &self.cached {
            Some(d) if d.revision == self.revision => d.clone(),
            _ => {
                let project = Arc::new(self.session.project().clone());
                let tree = Arc::new(self.session.tree().clone());
                // Geometry runs here (print orientation): a panic in it must not kill the
                // host, so it is guarded like a request; the facts are then left out.
                let facts = catch_unwind(AssertUnwindSafe(|| self.facts(&tree, &project)))
                    .unwrap_or_else(|p| {
                        self.last_error = Some(HostError::Panicked {
                            label: "Part facts".into(),
                            message: panic_message(p.as_ref()),
                        });
                        BTreeMap::new()
                    });
                let facts = Arc::new(facts);
                let model_box = tree.root().map_or(Aabb::EMPTY, |p| p.mesh.bbox());
                let model_size_mm = if tree.root().is_some() {
                    model_box.size().max_element()
                } else {
                    0.0
                };
                let d = DocumentPart {
                    revision: self.revision,
                    project,
                    tree,
                    facts,
                    model_size_mm,
                    model_box,
                };
                self.cached = Some(d.clone());
                d
            }
        };
        let h = self.session.history();
        let undo: Vec<String> = h.undo_labels().into_iter().map(String::from).collect();
        let redo: Vec<String> = h.redo_labels().into_iter().map(String::from).collect();
        self.generation += 1;
        let mut st = lock(&self.shared.state);
        let snap = Snapshot {
            generation: self.generation,
            revision: self.revision,
            document: self.document,
            project: doc.project,
            tree: doc.tree,
            facts: doc.facts,
            undo: Arc::from(undo),
            redo: Arc::from(redo),
            origin: self.origin.clone(),
            job,
            queued: st.queued,
            last_error: self.last_error.clone(),
            recovery_error: self.recovery_error.clone(),
            model_size_mm: doc.model_size_mm,
            model_box: doc.model_box,
            repair: self.session.repair_report().clone(),
        };
        st.latest = Arc::new(snap);
        drop(st);
        self.shared.changed.notify_all();
        self.shared.wake_all();
    }
}
