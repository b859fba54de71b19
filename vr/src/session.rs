//! The OpenXR session on a thread of its own, with a GL context of its own
//! ([`crate::xlib`]): `xrWaitFrame` blocks there for the display period and never stalls
//! the desktop. The thread reaches the document through a [`HostHandle`] like any front
//! end, asks its own [`Previewer`] where the aim ray puts a section, steps the
//! [`Interaction`], and draws the same scene as the desktop with the same renderer into
//! each eye's swapchain image.
//!
//! [`Vr::start`] returns once the session exists (or says in words why it cannot: no
//! loader, no runtime, no headset, no OpenGL in the runtime, a refused session); the
//! desktop then polls [`Vr::status`] for the headset's and the hands' poses and the frame
//! times, and [`Vr::leave`] ends the session.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use glam::{DMat4, DVec3};
use openxr as xr;

use screwsplit_core::document::{Command, CutId};
use screwsplit_core::geom::RigidMotion;
use screwsplit_core::host::{HostHandle, Outcome, Request, Snapshot, Ticket};
use screwsplit_core::pipeline::{CutParams, CutPreview, PreviewDetail};
use screwsplit_core::preview::{Answer, PickIntent, PickJob, PickPart, Previewer};
use screwsplit_render::framebuffer::TextureTarget;
use screwsplit_render::style;
use screwsplit_render::{
    Disc, FrameSetup, Marker, MeshItem, Polyline, RenderMeshes, Renderer, Scene, View,
};

use crate::interaction::{Edit, GrabbableCut, Hover, Interaction, ModelPose, Output, Settings};
use crate::panel_paint::{PanelPainter, PanelText};
use crate::trace::{Frame, Hand, Pose};
use crate::xlib::GlxContext;

/// Why VR cannot start, in words a user can act on.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum VrError {
    /// No OpenXR loader library.
    #[error("the OpenXR loader is not installed ({0}); install it (Debian: libopenxr-loader1) and an OpenXR runtime such as SteamVR or Monado")]
    NoLoader(String),
    /// A loader but no active runtime.
    #[error("no OpenXR runtime is active ({0}); install and start SteamVR or Monado")]
    NoRuntime(String),
    /// A runtime, but no headset.
    #[error("the OpenXR runtime finds no headset; connect the headset, turn it on and try again")]
    NoHeadset,
    /// The runtime cannot share OpenGL images.
    #[error("the OpenXR runtime does not support OpenGL (XR_KHR_opengl_enable); use a runtime that does (SteamVR, Monado)")]
    NoOpenGl,
    /// The desktop's platform cannot give the VR thread a GL context.
    #[error("no OpenGL context for VR: {0}")]
    Platform(String),
    /// The runtime refused the session or failed during it.
    #[error("the OpenXR runtime refused the session ({0})")]
    Refused(String),
}

/// How VR runs.
#[derive(Clone, Debug)]
pub struct Options {
    /// The interaction's settings (handedness, working size, snapping, …).
    pub settings: Settings,
    /// Background of the headset's view.
    pub background: [u8; 4],
    /// The OpenXR loader library to use (`None`: the system's `libopenxr_loader.so.1`).
    pub loader: Option<std::path::PathBuf>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            settings: Settings::default(),
            background: [38, 40, 46, 255],
            loader: None,
        }
    }
}

/// What the desktop sees of a VR session.
#[derive(Clone, Debug, Default)]
pub struct Status {
    /// The session renders frames now.
    pub running: bool,
    /// Why it ended, once it has.
    pub ended: Option<String>,
    /// Frames submitted.
    pub frames: u64,
    /// The head (eye midpoint) in model coordinates, mm, and its forward direction.
    pub head_mm: Option<(DVec3, DVec3)>,
    /// The hands' aim rays in model coordinates: origin mm, direction.
    pub rays_mm: Vec<(DVec3, DVec3)>,
    /// Intervals between the last frames' `xrWaitFrame` returns, ms (at most 1000).
    pub frame_intervals_ms: Vec<f64>,
    /// The intervals that ended while the document host was computing (the last
    /// 100 000): what the headset showed while a cut, an undo or an export ran.
    pub busy_frame_intervals_ms: Vec<f64>,
    /// The runtime's display period, ms.
    pub period_ms: f64,
    /// Eye image size, pixels, and the swapchain format chosen.
    pub eye: ([u32; 2], String),
    /// A request the VR panel sent failed: the message.
    pub last_error: Option<String>,
}

/// A running VR session (its thread).
pub struct Vr {
    status: Arc<Mutex<Status>>,
    exit: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

impl Vr {
    /// Starts VR on the document behind `host`. Returns once the OpenXR session exists,
    /// or the reason it cannot (and the desktop goes on).
    pub fn start(host: HostHandle, options: Options) -> Result<Vr, VrError> {
        let status = Arc::new(Mutex::new(Status::default()));
        let exit = Arc::new(AtomicBool::new(false));
        let (tx, rx) = mpsc::channel();
        let (s, e) = (status.clone(), exit.clone());
        let thread = std::thread::Builder::new()
            .name("screwsplit-vr".into())
            .spawn(move || run(host, options, s, e, tx))
            .map_err(|e| VrError::Platform(format!("no thread for VR ({e})")))?;
        match rx.recv_timeout(Duration::from_secs(30)) {
            Ok(Ok(())) => Ok(Vr {
                status,
                exit,
                thread: Some(thread),
            }),
            Ok(Err(e)) => {
                let _ = thread.join();
                Err(e)
            }
            Err(_) => Err(VrError::Refused("it did not answer within 30 s".into())),
        }
    }

    /// The session as it is now.
    pub fn status(&self) -> Status {
        lock(&self.status).clone()
    }

    /// True while the session runs (until it ends, for whatever reason).
    pub fn running(&self) -> bool {
        lock(&self.status).ended.is_none()
    }

    /// Asks the session to end (it returns to the desktop; the document is untouched).
    pub fn leave(&self) {
        self.exit.store(true, Ordering::SeqCst);
    }
}

impl Drop for Vr {
    fn drop(&mut self) {
        self.exit.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn refused(e: xr::sys::Result) -> VrError {
    VrError::Refused(format!("{e}"))
}

/// Everything the session made during start-up, in drop order.
struct Setup {
    swapchains: Vec<EyeChain>,
    actions: Actions,
    space: xr::Space,
    view_space: xr::Space,
    frame_stream: xr::FrameStream<xr::OpenGL>,
    frame_wait: xr::FrameWaiter,
    session: xr::Session<xr::OpenGL>,
    panel: PanelPainter,
    renderer: Renderer,
    gl: GlxContext,
    instance: xr::Instance,
    srgb: bool,
}

struct EyeChain {
    chain: xr::Swapchain<xr::OpenGL>,
    targets: Vec<TextureTarget>,
    size: [u32; 2],
}

struct HandActions {
    path: xr::Path,
    grip: xr::Space,
    aim: xr::Space,
}

struct Actions {
    set: xr::ActionSet,
    trigger: xr::Action<f32>,
    squeeze: xr::Action<f32>,
    stick: xr::Action<xr::Vector2f>,
    menu: xr::Action<bool>,
    grip: xr::Action<xr::Posef>,
    /// Kept alive with the set (its spaces are in `hands`).
    _aim: xr::Action<xr::Posef>,
    hands: [HandActions; 2],
}

/// GL_SRGB8_ALPHA8, GL_RGBA8, GL_RGB10_A2.
const GL_SRGB8_ALPHA8: u32 = 0x8C43;
const GL_RGBA8: u32 = 0x8058;
const GL_RGB10_A2: u32 = 0x8059;

fn format_name(f: u32) -> String {
    match f {
        GL_SRGB8_ALPHA8 => "GL_SRGB8_ALPHA8".into(),
        GL_RGBA8 => "GL_RGBA8".into(),
        GL_RGB10_A2 => "GL_RGB10_A2".into(),
        x => format!("{x:#x}"),
    }
}

fn setup(options: &Options) -> Result<Setup, VrError> {
    // SAFETY: loading an OpenXR loader library (the system's, by its standard name, or
    // the one the options name); its entry points are the loader's.
    #[allow(unsafe_code)]
    let entry = match &options.loader {
        None => unsafe { xr::Entry::load(&()) },
        Some(p) => unsafe { xr::Entry::load_from(p, &()) },
    }
    .map_err(|e| VrError::NoLoader(format!("{e}")))?;
    let exts = entry.enumerate_extensions().map_err(|e| match e {
        xr::sys::Result::ERROR_RUNTIME_UNAVAILABLE | xr::sys::Result::ERROR_RUNTIME_FAILURE => {
            VrError::NoRuntime(format!("{e}"))
        }
        e => VrError::NoRuntime(format!("{e}")),
    })?;
    if !exts.khr_opengl_enable {
        return Err(VrError::NoOpenGl);
    }
    let mut want = xr::ExtensionSet::default();
    want.khr_opengl_enable = true;
    let instance = entry
        .create_instance(
            &xr::ApplicationInfo {
                application_name: "screwsplit",
                application_version: 1,
                engine_name: "screwsplit",
                engine_version: 1,
                api_version: xr::Version::new(1, 0, 0),
            },
            &want,
            &[],
            &(),
        )
        .map_err(|e| match e {
            xr::sys::Result::ERROR_RUNTIME_UNAVAILABLE | xr::sys::Result::ERROR_RUNTIME_FAILURE => {
                VrError::NoRuntime(format!("{e}"))
            }
            e => refused(e),
        })?;
    let system = instance
        .system(xr::FormFactor::HEAD_MOUNTED_DISPLAY)
        .map_err(|e| match e {
            xr::sys::Result::ERROR_FORM_FACTOR_UNAVAILABLE => VrError::NoHeadset,
            e => refused(e),
        })?;
    // The runtime must be asked for its GL requirements before a session (the spec).
    let req = instance
        .graphics_requirements::<xr::OpenGL>(system)
        .map_err(refused)?;
    if req.min_api_version_supported > xr::Version::new(3, 3, 0) {
        return Err(VrError::Platform(format!(
            "the runtime needs OpenGL {} or newer",
            req.min_api_version_supported
        )));
    }
    let gl = GlxContext::new().map_err(VrError::Platform)?;
    let b = gl.binding();
    // SAFETY: the binding's handles are the live GLX objects of `gl`, current on this
    // thread, which outlives the session (field order of `Setup`).
    #[allow(unsafe_code)]
    let (session, frame_wait, frame_stream) = unsafe {
        instance.create_session::<xr::OpenGL>(
            system,
            &xr::opengl::SessionCreateInfo::Xlib {
                x_display: b.x_display,
                visualid: b.visual_id,
                glx_fb_config: b.glx_fb_config,
                glx_drawable: b.glx_drawable as _,
                glx_context: b.glx_context,
            },
        )
    }
    .map_err(refused)?;
    // The runtime may have switched contexts while making images; ours is current again.
    gl.make_current().map_err(VrError::Platform)?;
    let renderer = Renderer::new(gl.gl.clone()).map_err(VrError::Platform)?;
    let panel = PanelPainter::new(&renderer, gl.gl.clone()).map_err(VrError::Platform)?;
    let actions = actions(&instance, &session).map_err(refused)?;
    let spaces = session.enumerate_reference_spaces().map_err(refused)?;
    let kind = if spaces.contains(&xr::ReferenceSpaceType::STAGE) {
        xr::ReferenceSpaceType::STAGE
    } else {
        xr::ReferenceSpaceType::LOCAL
    };
    let space = session
        .create_reference_space(kind, xr::Posef::IDENTITY)
        .map_err(refused)?;
    let view_space = session
        .create_reference_space(xr::ReferenceSpaceType::VIEW, xr::Posef::IDENTITY)
        .map_err(refused)?;
    // Swapchains: sRGB where offered (GL encodes on write), else a linear format (the
    // shader encodes).
    let formats = session.enumerate_swapchain_formats().map_err(refused)?;
    let format = [GL_SRGB8_ALPHA8, GL_RGBA8, GL_RGB10_A2]
        .into_iter()
        .find(|f| formats.contains(f))
        .ok_or_else(|| {
            VrError::Refused(format!(
                "no colour format this program can draw (offered: {})",
                formats
                    .iter()
                    .map(|f| format_name(*f))
                    .collect::<Vec<_>>()
                    .join(", ")
            ))
        })?;
    let views = instance
        .enumerate_view_configuration_views(system, xr::ViewConfigurationType::PRIMARY_STEREO)
        .map_err(refused)?;
    let mut swapchains = Vec::new();
    for v in &views {
        let size = [
            v.recommended_image_rect_width,
            v.recommended_image_rect_height,
        ];
        let chain = session
            .create_swapchain(&xr::SwapchainCreateInfo {
                create_flags: xr::SwapchainCreateFlags::EMPTY,
                usage_flags: xr::SwapchainUsageFlags::COLOR_ATTACHMENT
                    | xr::SwapchainUsageFlags::SAMPLED,
                format,
                sample_count: 1,
                width: size[0],
                height: size[1],
                face_count: 1,
                array_size: 1,
                mip_count: 1,
            })
            .map_err(refused)?;
        gl.make_current().map_err(VrError::Platform)?;
        let images = chain.enumerate_images().map_err(refused)?;
        gl.make_current().map_err(VrError::Platform)?;
        let targets = images
            .iter()
            .map(|t| TextureTarget::new(&renderer, *t, size[0], size[1]))
            .collect::<Result<Vec<_>, String>>()
            .map_err(VrError::Platform)?;
        swapchains.push(EyeChain {
            chain,
            targets,
            size,
        });
    }
    Ok(Setup {
        swapchains,
        actions,
        space,
        view_space,
        frame_stream,
        frame_wait,
        session,
        panel,
        renderer,
        gl,
        instance,
        srgb: format == GL_SRGB8_ALPHA8,
    })
}

/// One action set: trigger, squeeze, thumbstick, menu, grip and aim poses, for both hands,
/// with suggested bindings for the common controllers.
fn actions(instance: &xr::Instance, session: &xr::Session<xr::OpenGL>) -> xr::Result<Actions> {
    let set = instance.create_action_set("screwsplit", "screwsplit", 0)?;
    let left = instance.string_to_path("/user/hand/left")?;
    let right = instance.string_to_path("/user/hand/right")?;
    let sub = [left, right];
    let trigger = set.create_action::<f32>("trigger", "Place / press", &sub)?;
    let squeeze = set.create_action::<f32>("squeeze", "Grab", &sub)?;
    let stick = set.create_action::<xr::Vector2f>("thumbstick", "Brush size", &sub)?;
    let menu = set.create_action::<bool>("menu", "Recentre", &sub)?;
    let grip = set.create_action::<xr::Posef>("grip", "Hand", &sub)?;
    let aim = set.create_action::<xr::Posef>("aim", "Pointer", &sub)?;
    let p = |s: &str| instance.string_to_path(s);
    let hands = ["left", "right"];
    // (profile, [(action kind, component)]): components per hand.
    let profiles: [(&str, &[(&str, &str)]); 4] = [
        (
            "/interaction_profiles/khr/simple_controller",
            &[
                ("trigger", "select/click"),
                ("menu", "menu/click"),
                ("grip", "grip/pose"),
                ("aim", "aim/pose"),
            ],
        ),
        (
            "/interaction_profiles/oculus/touch_controller",
            &[
                ("trigger", "trigger/value"),
                ("squeeze", "squeeze/value"),
                ("stick", "thumbstick"),
                ("grip", "grip/pose"),
                ("aim", "aim/pose"),
            ],
        ),
        (
            "/interaction_profiles/valve/index_controller",
            &[
                ("trigger", "trigger/value"),
                ("squeeze", "squeeze/value"),
                ("stick", "thumbstick"),
                ("menu", "b/click"),
                ("grip", "grip/pose"),
                ("aim", "aim/pose"),
            ],
        ),
        (
            "/interaction_profiles/htc/vive_controller",
            &[
                ("trigger", "trigger/value"),
                ("squeeze", "squeeze/click"),
                ("stick", "trackpad"),
                ("menu", "menu/click"),
                ("grip", "grip/pose"),
                ("aim", "aim/pose"),
            ],
        ),
    ];
    for (profile, comps) in profiles {
        let mut b = Vec::new();
        for hand in hands {
            for (kind, comp) in comps {
                let path = p(&format!("/user/hand/{hand}/input/{comp}"))?;
                b.push(match *kind {
                    "trigger" => xr::Binding::new(&trigger, path),
                    "squeeze" => xr::Binding::new(&squeeze, path),
                    "stick" => xr::Binding::new(&stick, path),
                    "menu" => xr::Binding::new(&menu, path),
                    "grip" => xr::Binding::new(&grip, path),
                    _ => xr::Binding::new(&aim, path),
                });
            }
        }
        // The Touch controller's menu button is on the left hand only.
        if profile.ends_with("touch_controller") {
            b.push(xr::Binding::new(
                &menu,
                p("/user/hand/left/input/menu/click")?,
            ));
        }
        instance.suggest_interaction_profile_bindings(p(profile)?, &b)?;
    }
    session.attach_action_sets(&[&set])?;
    let hand = |path: xr::Path| -> xr::Result<HandActions> {
        Ok(HandActions {
            path,
            grip: grip.create_space(session, path, xr::Posef::IDENTITY)?,
            aim: aim.create_space(session, path, xr::Posef::IDENTITY)?,
        })
    };
    let hands = [hand(left)?, hand(right)?];
    Ok(Actions {
        set,
        trigger,
        squeeze,
        stick,
        menu,
        grip,
        _aim: aim,
        hands,
    })
}

fn pose_of(p: xr::Posef) -> Pose {
    Pose {
        position: [
            p.position.x as f64,
            p.position.y as f64,
            p.position.z as f64,
        ],
        orientation: [
            p.orientation.x as f64,
            p.orientation.y as f64,
            p.orientation.z as f64,
            p.orientation.w as f64,
        ],
    }
}

/// The world → eye matrix of an eye at pose `p`.
fn view_matrix(p: &Pose) -> DMat4 {
    DMat4::from_rotation_translation(p.q(), p.p()).inverse()
}

/// What the VR thread keeps between frames besides the OpenXR objects.
struct Live {
    host: HostHandle,
    snap: Arc<Snapshot>,
    previews: Previewer,
    meshes: RenderMeshes,
    interaction: Option<Interaction>,
    document: u64,
    pending_pick: Option<u64>,
    hover_preview: Option<CutPreview>,
    /// The newest grab edit not sent yet, and the request of this thread in flight.
    unsent: Option<Edit>,
    in_flight: Option<Ticket>,
    optimizing: HashMap<Ticket, CutId>,
    settings: Settings,
}

impl Live {
    fn interaction(&mut self) -> &mut Interaction {
        let snap = &self.snap;
        let settings = self.settings;
        if self.interaction.is_none() || self.document != snap.document {
            let b = snap.model_box;
            self.document = snap.document;
            self.interaction = Some(Interaction::new(
                settings,
                b.center(),
                snap.model_size_mm.max(1e-6),
            ));
        }
        self.interaction
            .get_or_insert_with(|| Interaction::new(settings, DVec3::ZERO, 1.0))
    }

    /// Replies, the snapshot, the preview worker's answers.
    fn poll(&mut self, status: &Mutex<Status>) {
        for r in self.host.poll() {
            if Some(r.ticket) == self.in_flight {
                self.in_flight = None;
            }
            match (&r.result, self.optimizing.remove(&r.ticket)) {
                (Ok(Outcome::Optimized(o)), Some(id)) if o.collision_free => {
                    let params =
                        self.snap
                            .project
                            .cuts
                            .iter()
                            .find(|c| c.id == id)
                            .map(|c| CutParams {
                                section: o.section,
                                ..c.params
                            });
                    if let Some(params) = params {
                        self.host.apply(Command::EditCut { id, params }, None);
                    }
                }
                (Err(e), _) => lock(status).last_error = Some(e.to_string()),
                _ => {}
            }
        }
        self.snap = self.host.snapshot();
        for a in self.previews.poll() {
            if let Answer::Picked(p) = a {
                if Some(p.seq) != self.pending_pick {
                    continue;
                }
                self.pending_pick = None;
                let hover = match (p.hit, p.placement, &p.preview) {
                    (Some(h), Some(Ok(pl)), pv) => {
                        self.hover_preview = pv.as_ref().and_then(|v| v.preview.clone().ok());
                        Some(Hover {
                            params: CutParams::new(pl.section),
                            part: h.part,
                            valid: self.hover_preview.is_some(),
                        })
                    }
                    _ => {
                        self.hover_preview = None;
                        None
                    }
                };
                self.interaction().set_hover(hover);
            }
        }
        self.meshes.poll();
    }

    /// Acts on one frame's output.
    fn act(&mut self, out: &Output) {
        if let Some((o, d)) = out.pick {
            if self.pending_pick.is_none() || self.previews.busy() {
                let parts = self
                    .snap
                    .tree
                    .leaves()
                    .into_iter()
                    .map(|p| PickPart {
                        id: p.id,
                        mesh: p.mesh.clone(),
                        key: p.key,
                        motion: RigidMotion::IDENTITY,
                    })
                    .collect();
                let seq = self.previews.pick(PickJob {
                    origin: o,
                    dir: d,
                    parts,
                    intent: PickIntent::Place,
                    template: CutParams::new(screwsplit_core::contour::Section {
                        center_mm: DVec3::ZERO,
                        normal: DVec3::Z,
                        radius_mm: 1.0,
                    }),
                    // The hover's verdict stays on the panel while the hand rests: the
                    // full check (the worker runs off the headset's thread).
                    detail: PreviewDetail::Full,
                });
                self.pending_pick = Some(seq);
            }
        }
        for r in &out.requests {
            let t = self.host.send(r.clone());
            self.in_flight = Some(t);
        }
        if let Some(c) = out.optimize {
            let t = self.host.send(Request::Optimize {
                part: c.target,
                params: c.params,
            });
            self.optimizing.insert(t, c.id);
        }
        if let Some(e) = &out.edit {
            self.unsent = Some(e.clone());
        }
        // A grab's edits go one at a time (the newest), and its last one always.
        let last = self.unsent.as_ref().is_some_and(|e| e.last);
        if self.in_flight.is_none() || last {
            if let Some(e) = self.unsent.take() {
                self.in_flight = Some(self.host.apply(e.command, Some(e.merge)));
            }
        }
    }
}

fn run(
    host: HostHandle,
    options: Options,
    status: Arc<Mutex<Status>>,
    exit: Arc<AtomicBool>,
    ready: mpsc::Sender<Result<(), VrError>>,
) {
    let mut s = match setup(&options) {
        Ok(s) => s,
        Err(e) => {
            lock(&status).ended = Some(e.to_string());
            let _ = ready.send(Err(e));
            return;
        }
    };
    {
        let mut st = lock(&status);
        st.eye = (
            s.swapchains.first().map_or([0, 0], |c| c.size),
            if s.srgb {
                "sRGB".into()
            } else {
                "linear".into()
            },
        );
    }
    let _ = ready.send(Ok(()));
    let snap = host.snapshot();
    let mut live = Live {
        host,
        snap,
        previews: Previewer::spawn(),
        meshes: RenderMeshes::new(),
        interaction: None,
        document: 0,
        pending_pick: None,
        hover_preview: None,
        unsent: None,
        in_flight: None,
        optimizing: HashMap::new(),
        settings: options.settings,
    };
    let why = frame_loop(&mut s, &mut live, &options, &status, &exit);
    let mut st = lock(&status);
    st.running = false;
    st.ended = Some(why);
}

/// Appends `v`, keeping the last `n` values.
fn keep_last(list: &mut Vec<f64>, v: f64, n: usize) {
    list.push(v);
    if list.len() > n {
        list.drain(..list.len() - n);
    }
}

/// Runs frames until the session ends; returns why it ended.
fn frame_loop(
    s: &mut Setup,
    live: &mut Live,
    options: &Options,
    status: &Mutex<Status>,
    exit: &AtomicBool,
) -> String {
    let mut events = xr::EventDataBuffer::new();
    let mut running = false;
    let mut exit_asked = false;
    let mut last_wait: Option<Instant> = None;
    loop {
        if exit.load(Ordering::SeqCst) && !exit_asked {
            exit_asked = true;
            if running {
                if let Err(e) = s.session.request_exit() {
                    return format!("ended ({e})");
                }
            } else {
                return "left VR".into();
            }
        }
        loop {
            let ev = match s.instance.poll_event(&mut events) {
                Ok(Some(ev)) => ev,
                Ok(None) => break,
                Err(e) => return format!("the runtime failed ({e})"),
            };
            match ev {
                xr::Event::SessionStateChanged(e) => match e.state() {
                    xr::SessionState::READY => {
                        if let Err(e) = s.session.begin(xr::ViewConfigurationType::PRIMARY_STEREO) {
                            return format!("the session could not begin ({e})");
                        }
                        running = true;
                        lock(status).running = true;
                    }
                    xr::SessionState::STOPPING => {
                        let _ = s.session.end();
                        running = false;
                        lock(status).running = false;
                    }
                    xr::SessionState::EXITING | xr::SessionState::LOSS_PENDING => {
                        return if exit_asked {
                            "left VR".into()
                        } else {
                            "the runtime ended the session".into()
                        };
                    }
                    _ => {}
                },
                xr::Event::InstanceLossPending(_) => return "the runtime went away".into(),
                _ => {}
            }
        }
        live.poll(status);
        if !running {
            std::thread::sleep(Duration::from_millis(10));
            continue;
        }
        let state = match s.frame_wait.wait() {
            Ok(st) => st,
            Err(e) => return format!("the runtime failed ({e})"),
        };
        let now = Instant::now();
        {
            let mut st = lock(status);
            if let Some(t) = last_wait {
                let dt_ms = (now - t).as_secs_f64() * 1e3;
                keep_last(&mut st.frame_intervals_ms, dt_ms, 1000);
                if live.snap.busy() {
                    keep_last(&mut st.busy_frame_intervals_ms, dt_ms, 100_000);
                }
            }
            st.period_ms = state.predicted_display_period.as_nanos() as f64 / 1e6;
        }
        last_wait = Some(now);
        if let Err(e) = s.frame_stream.begin() {
            return format!("the runtime failed ({e})");
        }
        if !state.should_render {
            if let Err(e) = s.frame_stream.end(
                state.predicted_display_time,
                xr::EnvironmentBlendMode::OPAQUE,
                &[],
            ) {
                return format!("the runtime failed ({e})");
            }
            continue;
        }
        match frame(s, live, options, status, exit, state.predicted_display_time) {
            Ok(()) => lock(status).frames += 1,
            Err(e) => return format!("the runtime failed ({e})"),
        }
    }
}

/// Reads the devices, steps the interaction, draws both eyes and submits them.
fn frame(
    s: &mut Setup,
    live: &mut Live,
    options: &Options,
    status: &Mutex<Status>,
    exit: &AtomicBool,
    time: xr::Time,
) -> xr::Result<()> {
    let a = &s.actions;
    s.session.sync_actions(&[(&a.set).into()])?;
    let head = s.view_space.locate(&s.space, time)?;
    let hand = |i: usize| -> xr::Result<Hand> {
        let h = &a.hands[i];
        let grip = h.grip.locate(&s.space, time)?;
        let aim = h.aim.locate(&s.space, time)?;
        let tracked = grip
            .location_flags
            .contains(xr::SpaceLocationFlags::POSITION_VALID);
        let stick = a.stick.state(&s.session, h.path)?.current_state;
        Ok(Hand {
            active: tracked && a.grip.is_active(&s.session, h.path)?,
            grip: pose_of(grip.pose),
            aim: pose_of(aim.pose),
            trigger: a.trigger.state(&s.session, h.path)?.current_state as f64,
            squeeze: a.squeeze.state(&s.session, h.path)?.current_state as f64,
            thumbstick: [stick.x as f64, stick.y as f64],
            menu: a.menu.state(&s.session, h.path)?.current_state,
        })
    };
    let t_s = time.as_nanos() as f64 / 1e9;
    let f = Frame {
        t_s,
        head: pose_of(head.pose),
        left: hand(0)?,
        right: hand(1)?,
    };
    let cut = GrabbableCut::newest(&live.snap.project);
    let out = live.interaction().step(&f, cut);
    live.act(&out);
    if out.leave {
        // The loop asks the runtime to end the session, and says why it ended.
        exit.store(true, Ordering::SeqCst);
    }
    let it = live.interaction().clone();
    let Some(pose) = it.model_pose() else {
        return Ok(());
    };
    {
        let mut st = lock(status);
        let fwd = f.head.forward();
        st.head_mm = Some((pose.to_model(f.head.p()), pose.to_model_dir(fwd)));
        st.rays_mm = [f.left, f.right]
            .iter()
            .filter(|h| h.active)
            .map(|h| (pose.to_model(h.aim.p()), pose.to_model_dir(h.aim.forward())))
            .collect();
    }
    let mut scene = scene(live, &it, &pose, &f, &out);
    if let Some(p) = it.panel() {
        let _ = s.gl.make_current();
        let hot = out.panel_cursor.and_then(crate::panel::button_at);
        let text = panel_text(live, &it, status);
        scene.images.push(s.panel.image(&text, hot, &p));
    }
    let (_, views) =
        s.session
            .locate_views(xr::ViewConfigurationType::PRIMARY_STEREO, time, &s.space)?;
    let _ = s.gl.make_current();
    s.renderer.set_framebuffer_srgb(s.srgb);
    let mut layer_views = Vec::new();
    for (eye, v) in s.swapchains.iter_mut().zip(&views) {
        let i = eye.chain.acquire_image()? as usize;
        eye.chain.wait_image(xr::Duration::INFINITE)?;
        let _ = s.gl.make_current();
        let ep = pose_of(v.pose);
        let view = View::frustum(
            view_matrix(&ep),
            v.fov.angle_left as f64,
            v.fov.angle_right as f64,
            v.fov.angle_down as f64,
            v.fov.angle_up as f64,
            (0.02, 50.0),
        );
        if let Some(t) = eye.targets.get(i) {
            let mut setup = FrameSetup::whole(eye.size[0], eye.size[1], options.background);
            setup.encode_srgb = !s.srgb;
            t.draw(&mut s.renderer, &scene, &view, &setup);
        }
        eye.chain.release_image()?;
        layer_views.push((v.pose, v.fov, eye.size));
    }
    s.renderer.set_framebuffer_srgb(false);
    let rect = |size: [u32; 2]| xr::Rect2Di {
        offset: xr::Offset2Di { x: 0, y: 0 },
        extent: xr::Extent2Di {
            width: size[0] as i32,
            height: size[1] as i32,
        },
    };
    let proj: Vec<xr::CompositionLayerProjectionView<xr::OpenGL>> = s
        .swapchains
        .iter()
        .zip(&layer_views)
        .map(|(eye, (p, fov, size))| {
            xr::CompositionLayerProjectionView::new()
                .pose(*p)
                .fov(*fov)
                .sub_image(
                    xr::SwapchainSubImage::new()
                        .swapchain(&eye.chain)
                        .image_array_index(0)
                        .image_rect(rect(*size)),
                )
        })
        .collect();
    let layer = xr::CompositionLayerProjection::new()
        .space(&s.space)
        .views(&proj);
    s.frame_stream
        .end(time, xr::EnvironmentBlendMode::OPAQUE, &[&layer])?;
    Ok(())
}

/// The headset's scene: the same parts as the desktop, the hover disc with its contour and
/// centre, the newest cut's disc, the hands and their rays, the panel.
fn scene(live: &mut Live, it: &Interaction, pose: &ModelPose, f: &Frame, out: &Output) -> Scene {
    let mut scene = Scene::default();
    let m = pose.matrix();
    let snap = live.snap.clone();
    for (i, p) in snap.tree.leaves().into_iter().enumerate() {
        if let Some(mesh) = live.meshes.want(p.key, &p.mesh) {
            let fits = snap.facts.get(&p.id).is_none_or(|f| f.fits);
            scene.meshes.push(MeshItem {
                key: p.key,
                mesh,
                model: m,
                color: style::part_color(i, fits),
                highlight: false,
            });
        }
    }
    let disc = |params: &CutParams, color: [u8; 4], scene: &mut Scene| {
        let sec = params.section;
        scene.discs.push(Disc {
            center: pose.to_world(sec.center_mm),
            normal: pose.to_world_dir(sec.normal),
            radius_mm: sec.radius_mm * pose.scale,
            color,
        });
    };
    if let Some((_, grabbed)) = out.grabbed {
        disc(&grabbed, [255, 200, 80, 60], &mut scene);
    } else if let Some(c) = GrabbableCut::newest(&snap.project) {
        disc(&c.params, [255, 200, 80, 30], &mut scene);
    }
    if let Some((h, params)) = it.hover() {
        let color = if h.valid {
            [90, 200, 255, 50]
        } else {
            [255, 90, 90, 50]
        };
        disc(&params, color, &mut scene);
        if let Some(pv) = &live.hover_preview {
            for (li, l) in pv.loops.iter().enumerate() {
                let chosen = pv.region_loops.contains(&li);
                scene.lines.push(Polyline {
                    points: l.iter().map(|p| pose.to_world(*p)).collect(),
                    closed: true,
                    color: if chosen {
                        style::CONTOUR
                    } else {
                        style::OTHER_LOOPS
                    },
                    width_px: if chosen { 3.0 } else { 1.5 },
                });
            }
            scene.markers.push(Marker {
                center: pose.to_world(pv.center_mm),
                radius_px: 5.0,
                color: style::CENTER,
            });
        }
    }
    for h in [&f.left, &f.right] {
        if !h.active {
            continue;
        }
        scene.markers.push(Marker {
            center: h.grip.p(),
            radius_px: 8.0,
            color: [220, 220, 230, 255],
        });
        let o = h.aim.p();
        scene.lines.push(Polyline {
            points: vec![o, o + h.aim.forward() * 0.6],
            closed: false,
            color: [120, 220, 255, 255],
            width_px: 2.0,
        });
    }
    if let Some(p) = it.panel() {
        panel_outline(&mut scene, &p, out.panel_cursor);
    }
    scene
}

/// What the panel says: the hovered section's facts and verdict, the parts.
fn panel_text(live: &Live, it: &Interaction, status: &Mutex<Status>) -> PanelText {
    let snap = &live.snap;
    let leaves = snap.tree.leaves().len();
    let too_big = snap.facts.values().filter(|f| !f.fits).count();
    let mut lines = Vec::new();
    let mut warning = lock(status).last_error.clone();
    match (it.hover(), &live.hover_preview) {
        (Some((_, params)), Some(pv)) => {
            lines.push(format!("Makes: {}", pv.connector));
            lines.push(format!(
                "Face {:.0} mm², R = {:.1} mm, brush {:.0} mm",
                pv.face_area_mm2, pv.radius_mm, params.section.radius_mm
            ));
            if let Some(c) = &pv.collision {
                lines.push(format!("{}", c).chars().take(70).collect());
            }
            lines.push("Trigger: cut here".into());
        }
        (Some(_), None) => {
            warning.get_or_insert_with(|| "No valid section here; aim elsewhere".into());
        }
        _ => lines.push("Aim at the model to place a section".into()),
    }
    lines.push(format!(
        "{leaves} parts{}",
        if too_big > 0 {
            format!(", {too_big} too big for the printer")
        } else {
            ", all fit the printer".into()
        }
    ));
    PanelText {
        title: "screwsplit".into(),
        lines,
        warning,
    }
}

/// The panel's frame and button outlines (its text is drawn by the panel painter).
fn panel_outline(scene: &mut Scene, p: &crate::panel::Placement, cursor: Option<glam::DVec2>) {
    let rect = |r: [f64; 4]| -> Vec<DVec3> {
        [[r[0], r[1]], [r[2], r[1]], [r[2], r[3]], [r[0], r[3]]]
            .iter()
            .map(|c| p.point(glam::DVec2::new(c[0], c[1])))
            .collect()
    };
    scene.lines.push(Polyline {
        points: rect([0.0, 0.0, 1.0, 1.0]),
        closed: true,
        color: [200, 200, 210, 255],
        width_px: 2.0,
    });
    for (b, _, r) in crate::panel::BUTTONS {
        let hot = cursor.and_then(crate::panel::button_at) == Some(b);
        scene.lines.push(Polyline {
            points: rect(r),
            closed: true,
            color: if hot {
                style::CONTOUR
            } else {
                [150, 160, 175, 255]
            },
            width_px: if hot { 3.0 } else { 1.5 },
        });
    }
    if let Some(c) = cursor {
        scene.markers.push(Marker {
            center: p.point(c),
            radius_px: 4.0,
            color: [255, 255, 255, 255],
        });
    }
}
