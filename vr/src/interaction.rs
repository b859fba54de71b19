//! Two-handed section placement (the paper's §4.1) as a pure state machine: poses and
//! buttons in, view changes and document requests out. No OpenXR, no GL: the session feeds
//! it one [`Frame`] per display frame, and tests feed it recorded traces.
//!
//! - The dominant hand's aim ray hovers the model: [`Output::pick`] asks where it puts a
//!   section (the preview worker answers; [`Interaction::set_hover`] takes the answer), and
//!   the hover disc follows the last answer. Its trigger cuts there (`AddCut`), or clicks
//!   the panel button under the ray.
//! - The non-dominant squeeze near the newest cut's disc grabs it: the disc moves and
//!   turns rigidly with the hand, and the whole grab is one undo step (every `EditCut` of
//!   it carries the grab's [`MergeKey`]).
//! - Both squeezes away from the disc grab the model: it moves with the hands' midpoint,
//!   turns with the axis between them and scales with their distance — a view change only.
//! - The dominant thumbstick scales the brush; holding the non-dominant trigger snaps the
//!   turns of a grab to 15° steps; the dominant menu button recentres the model.

use glam::{DMat4, DQuat, DVec2, DVec3};

use screwsplit_core::contour::Section;
use screwsplit_core::document::{Command, CutId, MergeKey, PartId, Project};
use screwsplit_core::host::Request;
use screwsplit_core::pipeline::CutParams;

use crate::panel::{self, Button};
use crate::trace::{Frame, Hand, Pose};

/// Which hand.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Handedness {
    /// The left hand places (its aim ray and trigger).
    Left,
    /// The right hand places.
    Right,
}

/// How the interaction behaves (all lengths in metres of the tracking space).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings {
    /// The hand that aims and cuts.
    pub dominant: Handedness,
    /// The model's largest extent when it appears, m.
    pub working_size_m: f64,
    /// How far in front of the head it appears, m.
    pub distance_m: f64,
    /// How far below the head its centre appears (chest height), m.
    pub below_head_m: f64,
    /// The model's up axis in model coordinates (Y for OBJ files and the demo, Z else).
    pub model_up: DVec3,
    /// Turns of a grab snap to multiples of this while the non-dominant trigger is held.
    pub snap_rad: f64,
    /// Brush scale per second at full thumbstick (a factor; e^rate).
    pub brush_rate_per_s: f64,
    /// A squeeze within this distance of the disc (its centre or rim) grabs it, m.
    pub grab_reach_m: f64,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            dominant: Handedness::Right,
            working_size_m: 0.5,
            distance_m: 0.8,
            below_head_m: 0.35,
            model_up: DVec3::Y,
            snap_rad: 15f64.to_radians(),
            brush_rate_per_s: 1.0,
            grab_reach_m: 0.12,
        }
    }
}

/// Where the model stands in the tracking space: `world_m = shift + rot · (scale · model_mm)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModelPose {
    /// Metres per model millimetre.
    pub scale: f64,
    /// The model's turn.
    pub rot: DQuat,
    /// Where the model's origin is, m.
    pub shift_m: DVec3,
}

impl ModelPose {
    /// The tracking-space point of model point `m_mm`.
    pub fn to_world(&self, m_mm: DVec3) -> DVec3 {
        self.shift_m + self.rot * (m_mm * self.scale)
    }
    /// The tracking-space direction of model direction `d`.
    pub fn to_world_dir(&self, d: DVec3) -> DVec3 {
        self.rot * d
    }
    /// The model point (mm) at tracking-space point `w`.
    pub fn to_model(&self, w: DVec3) -> DVec3 {
        (self.rot.inverse() * (w - self.shift_m)) / self.scale
    }
    /// The model direction of tracking-space direction `d`.
    pub fn to_model_dir(&self, d: DVec3) -> DVec3 {
        self.rot.inverse() * d
    }
    /// The 4×4 matrix from model mm to tracking-space m.
    pub fn matrix(&self) -> DMat4 {
        DMat4::from_scale_rotation_translation(DVec3::splat(self.scale), self.rot, self.shift_m)
    }
    /// The model (centre `center_mm`, largest extent `size_mm`) standing in front of
    /// `head` at a comfortable working size, its front toward the head and its up axis up,
    /// wherever the tracking space's origin is.
    pub fn in_front_of(head: &Pose, center_mm: DVec3, size_mm: f64, s: &Settings) -> ModelPose {
        let f = head.forward();
        let level = DVec3::new(f.x, 0.0, f.z);
        let ahead = if level.length() > 1e-6 {
            level.normalize()
        } else {
            -DVec3::Z
        };
        // The model's up axis to +y, its front (+z of a Y-up model) toward the head.
        let upright = DQuat::from_rotation_arc(s.model_up.normalize_or(DVec3::Y), DVec3::Y);
        let yaw = DQuat::from_rotation_arc(-DVec3::Z, ahead);
        let rot = yaw * upright;
        let scale = s.working_size_m / size_mm.max(1e-9);
        let at = head.p() + ahead * s.distance_m - DVec3::Y * s.below_head_m;
        ModelPose {
            scale,
            rot,
            shift_m: at - rot * (center_mm * scale),
        }
    }
}

/// A section the preview worker placed under the aim ray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hover {
    /// The placed section with the cut settings (before the brush scale).
    pub params: CutParams,
    /// The part it cuts.
    pub part: PartId,
    /// The preview found it valid (it can be cut).
    pub valid: bool,
}

/// The cut the non-dominant hand can grab (the newest one), as the document has it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GrabbableCut {
    /// Which cut.
    pub id: CutId,
    /// The part it splits.
    pub target: PartId,
    /// Its parameters.
    pub params: CutParams,
}

impl GrabbableCut {
    /// The newest cut of `project`, if any.
    pub fn newest(project: &Project) -> Option<GrabbableCut> {
        project.cuts.last().map(|c| GrabbableCut {
            id: c.id,
            target: c.target,
            params: c.params,
        })
    }
}

/// A cut edit of a grab, for the session to send: the newest replaces older ones not sent
/// yet; `last` ones (the grab ended) must be sent.
#[derive(Clone, Debug, PartialEq)]
pub struct Edit {
    /// The `EditCut`.
    pub command: Command,
    /// The grab's key: all edits of one grab are one undo step.
    pub merge: MergeKey,
    /// The grab ended with this edit.
    pub last: bool,
}

/// What one frame asks for.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Output {
    /// Ask the preview worker where this ray (model coordinates: origin mm, direction)
    /// puts a section.
    pub pick: Option<(DVec3, DVec3)>,
    /// Requests for the document host, in order.
    pub requests: Vec<Request>,
    /// The newest edit of a disc grab.
    pub edit: Option<Edit>,
    /// Optimize this cut (the panel's button); the answer becomes an `EditCut`.
    pub optimize: Option<GrabbableCut>,
    /// The part and section the grabbed disc is at now (for its live preview), while
    /// grabbing.
    pub grabbed: Option<(PartId, CutParams)>,
    /// The user asked to leave VR.
    pub leave: bool,
    /// Where the aim ray meets the panel (panel coordinates in [0, 1]², y down).
    pub panel_cursor: Option<DVec2>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Grab {
    None,
    /// The disc of `cut` in the non-dominant hand.
    Disc {
        cut: GrabbableCut,
        hand0: Pose,
        key: MergeKey,
    },
    /// The model in both hands.
    Model {
        mid0: DVec3,
        axis0: DVec3,
        pose0: ModelPose,
    },
}

/// The interaction's state between frames.
#[derive(Clone, Debug)]
pub struct Interaction {
    settings: Settings,
    model_center_mm: DVec3,
    model_size_mm: f64,
    pose: Option<ModelPose>,
    panel: Option<panel::Placement>,
    prev: Option<Frame>,
    hover: Option<Hover>,
    brush_scale: f64,
    grab: Grab,
}

fn pressed(now: f64, before: f64) -> bool {
    now > 0.5 && before <= 0.5
}

/// `q` turned to the nearest multiple of `step` about its own axis.
fn snapped(q: DQuat, step: f64) -> DQuat {
    let (axis, angle) = q.to_axis_angle();
    if step <= 0.0 || !axis.is_finite() {
        return q;
    }
    DQuat::from_axis_angle(axis, (angle / step).round() * step)
}

impl Interaction {
    /// An interaction on a model of centre `center_mm` and largest extent `size_mm`.
    pub fn new(settings: Settings, center_mm: DVec3, size_mm: f64) -> Interaction {
        Interaction {
            settings,
            model_center_mm: center_mm,
            model_size_mm: size_mm,
            pose: None,
            panel: None,
            prev: None,
            hover: None,
            brush_scale: 1.0,
            grab: Grab::None,
        }
    }

    /// Where the model stands (`None` before the first frame).
    pub fn model_pose(&self) -> Option<ModelPose> {
        self.pose
    }
    /// Where the panel floats (`None` before the first frame).
    pub fn panel(&self) -> Option<panel::Placement> {
        self.panel
    }
    /// The settings.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }
    /// The brush scale the thumbstick set (1 at the start).
    pub fn brush_scale(&self) -> f64 {
        self.brush_scale
    }
    /// The section under the aim ray, with the brush scale applied (what the trigger cuts).
    pub fn hover(&self) -> Option<(Hover, CutParams)> {
        self.hover.map(|h| (h, self.scaled(h.params)))
    }
    /// True while the non-dominant hand holds the disc.
    pub fn grabbing_disc(&self) -> bool {
        matches!(self.grab, Grab::Disc { .. })
    }
    /// True while both hands hold the model.
    pub fn grabbing_model(&self) -> bool {
        matches!(self.grab, Grab::Model { .. })
    }

    /// Takes the preview worker's answer for the last pick (`None`: the ray hits nothing).
    pub fn set_hover(&mut self, hover: Option<Hover>) {
        self.hover = hover;
    }

    /// Puts the model (and the panel) in front of `head` again.
    pub fn recenter(&mut self, head: &Pose) {
        let s = &self.settings;
        self.pose = Some(ModelPose::in_front_of(
            head,
            self.model_center_mm,
            self.model_size_mm,
            s,
        ));
        self.panel = Some(panel::Placement::beside(head, s));
    }

    fn scaled(&self, mut p: CutParams) -> CutParams {
        p.section.radius_mm *= self.brush_scale;
        p
    }

    fn hands<'a>(&self, f: &'a Frame) -> (&'a Hand, &'a Hand) {
        match self.settings.dominant {
            Handedness::Right => (&f.right, &f.left),
            Handedness::Left => (&f.left, &f.right),
        }
    }

    /// One display frame: `frame` is what the devices report; `cut` is the newest cut of
    /// the document as the last snapshot has it (what the non-dominant hand can grab).
    pub fn step(&mut self, frame: &Frame, cut: Option<GrabbableCut>) -> Output {
        let mut out = Output::default();
        if self.pose.is_none() {
            self.recenter(&frame.head);
        }
        let prev = self.prev.unwrap_or(*frame);
        let (dom, non) = self.hands(frame);
        let (dom0, non0) = self.hands(&prev);
        let (dom, non, dom0, non0) = (*dom, *non, *dom0, *non0);
        let dt = (frame.t_s - prev.t_s).clamp(0.0, 0.25);
        let snap = non.active && non.trigger > 0.5;

        if dom.active && dom.menu && !dom0.menu {
            self.recenter(&frame.head);
        }
        // The brush: the dominant thumbstick's forward/back.
        let stick = dom.stick().y;
        if dom.active && stick.abs() > 0.15 {
            self.brush_scale = (self.brush_scale
                * (self.settings.brush_rate_per_s * stick * dt).exp())
            .clamp(0.2, 5.0);
        }

        self.grabs(frame, dom, non, non0, snap, cut, &mut out);

        // The aim ray: the panel first, else the model.
        if dom.active && !self.grabbing_model() {
            let cursor = self
                .panel
                .and_then(|p| p.hit(dom.aim.p(), dom.aim.forward()));
            out.panel_cursor = cursor;
            let click = pressed(dom.trigger, dom0.trigger);
            match cursor {
                Some(uv) => {
                    if click {
                        if let Some(b) = panel::button_at(uv) {
                            self.press(b, cut, &mut out);
                        }
                    }
                }
                None => {
                    if let Some(pose) = self.pose {
                        out.pick = Some((
                            pose.to_model(dom.aim.p()),
                            pose.to_model_dir(dom.aim.forward()),
                        ));
                    }
                    if click {
                        self.press(Button::Cut, cut, &mut out);
                    }
                }
            }
        }
        self.prev = Some(*frame);
        out
    }

    /// The squeezes: a disc grab, a model grab, or their ends.
    #[allow(clippy::too_many_arguments)]
    fn grabs(
        &mut self,
        frame: &Frame,
        dom: Hand,
        non: Hand,
        non0: Hand,
        snap: bool,
        cut: Option<GrabbableCut>,
        out: &mut Output,
    ) {
        let both = dom.active && non.active && dom.squeeze > 0.5 && non.squeeze > 0.5;
        match self.grab {
            Grab::None => {
                if both {
                    self.start_model_grab(frame);
                } else if non.active && pressed(non.squeeze, non0.squeeze) {
                    self.start_disc_grab(&non, cut);
                }
            }
            Grab::Disc { cut: c, hand0, key } => {
                let params = self.disc_at(&c, &hand0, &non.grip, snap);
                let held = non.active && non.squeeze > 0.5;
                out.grabbed = Some((c.target, params));
                if params != c.params || !held {
                    out.edit = Some(Edit {
                        command: Command::EditCut { id: c.id, params },
                        merge: key,
                        last: !held,
                    });
                }
                if !held {
                    self.grab = Grab::None;
                    out.grabbed = None;
                }
            }
            Grab::Model { mid0, axis0, pose0 } => {
                if !both {
                    self.grab = Grab::None;
                    return;
                }
                let (l, r) = (frame.left.grip.p(), frame.right.grip.p());
                let (mid, axis) = ((l + r) * 0.5, r - l);
                let turn = DQuat::from_rotation_arc(
                    axis0.normalize_or(DVec3::X),
                    axis.normalize_or(DVec3::X),
                );
                let turn = if snap {
                    snapped(turn, self.settings.snap_rad)
                } else {
                    turn
                };
                let scale = pose0.scale * (axis.length() / axis0.length().max(1e-6));
                // The model point that was at the hands' midpoint stays under it.
                let held = pose0.to_model(mid0);
                let rot = turn * pose0.rot;
                self.pose = Some(ModelPose {
                    scale,
                    rot,
                    shift_m: mid - rot * (held * scale),
                });
            }
        }
    }

    fn start_model_grab(&mut self, frame: &Frame) {
        let Some(pose0) = self.pose else { return };
        let (l, r) = (frame.left.grip.p(), frame.right.grip.p());
        if (r - l).length() < 1e-3 {
            return;
        }
        self.grab = Grab::Model {
            mid0: (l + r) * 0.5,
            axis0: r - l,
            pose0,
        };
    }

    fn start_disc_grab(&mut self, hand: &Hand, cut: Option<GrabbableCut>) {
        let (Some(pose), Some(c)) = (self.pose, cut) else {
            return;
        };
        let s = c.params.section;
        let center = pose.to_world(s.center_mm);
        let grip = hand.grip.p();
        let n = pose.to_world_dir(s.normal).normalize_or(DVec3::Y);
        let rim_m = s.radius_mm * pose.scale;
        // Near the centre, or near the disc itself (within its rim, close to its plane).
        let off = grip - center;
        let along = off.dot(n);
        let across = (off - n * along).length();
        let reach = self.settings.grab_reach_m;
        if off.length() > reach && (along.abs() > reach || across > rim_m + reach) {
            return;
        }
        self.grab = Grab::Disc {
            cut: c,
            hand0: hand.grip,
            key: MergeKey::fresh(),
        };
    }

    /// The grabbed cut's parameters with its disc moved as the hand moved since `hand0`.
    fn disc_at(&self, c: &GrabbableCut, hand0: &Pose, hand: &Pose, snap: bool) -> CutParams {
        let Some(pose) = self.pose else {
            return c.params;
        };
        let turn = hand.q() * hand0.q().inverse();
        let turn = if snap {
            snapped(turn, self.settings.snap_rad)
        } else {
            turn
        };
        let s = c.params.section;
        // The disc's centre keeps its place relative to the hand.
        let center_w = pose.to_world(s.center_mm);
        let moved = hand.p() + turn * (center_w - hand0.p());
        let normal_w = turn * pose.to_world_dir(s.normal);
        let mut p = c.params;
        p.section = Section {
            center_mm: pose.to_model(moved),
            normal: pose.to_model_dir(normal_w).normalize_or(s.normal),
            radius_mm: s.radius_mm,
        };
        p
    }

    /// A panel button (or the trigger on the model, which is Cut).
    fn press(&mut self, b: Button, cut: Option<GrabbableCut>, out: &mut Output) {
        match b {
            Button::Cut => {
                if let Some((h, params)) = self.hover().filter(|(h, _)| h.valid) {
                    out.requests.push(Request::Apply {
                        command: Command::AddCut {
                            params,
                            target: Some(h.part),
                        },
                        merge: None,
                    });
                }
            }
            Button::Undo => out.requests.push(Request::Undo),
            Button::Redo => out.requests.push(Request::Redo),
            Button::Optimize => out.optimize = cut,
            Button::Leave => out.leave = true,
        }
    }
}
