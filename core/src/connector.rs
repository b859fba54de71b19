//! Stage 4: the connector (SPEC §2.7, paper §7): choose the thread, prove the wall around
//! the hole (exactly, `wall`), and build M1' = M1 ∪ B and M2' = M2 − H (or the stud /
//! dowel variants) by construction (`construct`), with the Booleans as the fallback.

use glam::{DMat3, DVec3};
use serde::{Deserialize, Serialize};

use crate::boolean::{BoolOp, BooleanEngine};
use crate::construct::{self, Footprint, Join, PartScan, Refusal};
use crate::error::{Error, Result};
use crate::geom::rotation_between;
use crate::mesh::Mesh;
use crate::thread::{self, Handedness, IsoProfile, ThreadedSolid};
use crate::wall;

/// What joins the two parts of a cut.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ConnectorKind {
    /// The paper's: a threaded bolt fused to one part, a threaded nut hole in the other.
    #[default]
    Bolt,
    /// A separate double-ended threaded stud; nut holes in both parts, so both print flat
    /// on their cut faces.
    Stud,
    /// A plain round pin fused to one part, a round hole with the same clearance in the
    /// other. Also the fallback below a printable thread size.
    Dowel,
}

/// Which part carries the bolt (or dowel pin).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BoltSide {
    /// The cut-off piece M1 (the paper's choice, the default).
    #[default]
    M1,
    /// The remainder M2.
    M2,
}

/// The user's connector settings for one cut.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ConnectorSpec {
    /// Kind asked for.
    pub kind: ConnectorKind,
    /// Bolt radius over inscribed radius, k, in [`crate::limits::BOLT_RATIO`] (0.2–0.8).
    pub bolt_ratio: f64,
    /// Pitch, mm; `None` for the ISO coarse pitch (at least `min_pitch_mm`).
    pub pitch_mm: Option<f64>,
    /// Smallest pitch the printer can print, mm.
    pub min_pitch_mm: f64,
    /// Engagement length, mm; `None` for 1.5 × the nominal diameter (at most
    /// [`DEFAULT_MAX_LENGTH_MM`]). Shortened to fit.
    pub length_mm: Option<f64>,
    /// Radial clearance between bolt and hole, mm.
    pub clearance_mm: f64,
    /// Which part carries the bolt.
    pub bolt_side: BoltSide,
    /// Handedness of the thread.
    pub handedness: Handedness,
    /// Least wall around the hole, mm.
    pub min_wall_mm: f64,
}

impl Default for ConnectorSpec {
    fn default() -> Self {
        ConnectorSpec {
            kind: ConnectorKind::Bolt,
            bolt_ratio: 2.0 / 3.0,
            pitch_mm: None,
            min_pitch_mm: 1.5,
            length_mm: None,
            clearance_mm: 0.3,
            bolt_side: BoltSide::M1,
            handedness: Handedness::Right,
            min_wall_mm: 1.2,
        }
    }
}

/// The default engagement length is 1.5 D, but no more than this, mm: a 300 mm figure
/// gets M30–M48 bolts from k = 2/3, and 40 mm of thread holds them well.
pub const DEFAULT_MAX_LENGTH_MM: f64 = 40.0;
/// Smallest nominal diameter printed as a thread (SPEC §8: M5 and larger).
pub const MIN_THREAD_DIAMETER_MM: f64 = 5.0;
/// How far a Boolean solid reaches behind the cut face so the Boolean is clean, mm (less
/// where the part is thinner there: `base_overlap`).
pub const BASE_OVERLAP_MM: f64 = 1.0;
/// Extra depth of a hole past the bolt's tip, before its 45° cone, mm.
const TIP_GAP_MM: f64 = 1.0;

/// What was made for one cut.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ConnectorReport {
    /// Kind made (may differ from the kind asked for, see `fallback`).
    pub kind: ConnectorKind,
    /// Why the kind changed, if it did.
    pub fallback: Option<String>,
    /// Nominal (major) diameter, mm (the pin diameter for a dowel).
    pub nominal_diameter_mm: f64,
    /// Pitch, mm (0 for a dowel).
    pub pitch_mm: f64,
    /// Engagement length in each receiving part, mm.
    pub length_mm: f64,
    /// Radial clearance, mm.
    pub clearance_mm: f64,
    /// Handedness.
    pub handedness: Handedness,
    /// Which part carries the bolt.
    pub bolt_side: BoltSide,
    /// Turns to screw it fully in (0 for a dowel).
    pub turns: f64,
    /// The axis starts here (the section centre O), mm.
    pub origin_mm: DVec3,
    /// Unit direction the bolt points, from its carrier's cut face into the receiver.
    pub direction: DVec3,
    /// Warnings (shortened bolt, …).
    pub warnings: Vec<String>,
    /// How the connector was joined to the parts.
    #[serde(default)]
    pub built_by: BuiltBy,
    /// Why the construction was refused (then the Boolean ran), when it was.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub boolean_because: Option<String>,
}

/// The connector's solids in world coordinates (for display and for volume checks): what
/// was joined to the parts — closed on the cut face when built by construction, reaching
/// [`BASE_OVERLAP_MM`] behind it for the Booleans.
#[derive(Clone, Debug, Default)]
pub struct ConnectorSolids {
    /// The fused bolt or pin B.
    pub bolt: Option<Mesh>,
    /// The hole H in the receiving part.
    pub hole: Option<Mesh>,
    /// The separate stud (stud kind only).
    pub stud: Option<Mesh>,
    /// The hole in M1 (stud kind only).
    pub hole_m1: Option<Mesh>,
}

/// Result of [`build`]: the new parts and what was made.
#[derive(Clone, Debug)]
pub struct Connected {
    /// M1'.
    pub m1: Mesh,
    /// M2'.
    pub m2: Mesh,
    /// The stud part (stud kind only).
    pub stud: Option<Mesh>,
    /// The report.
    pub report: ConnectorReport,
    /// The solids used.
    pub solids: ConnectorSolids,
}

struct Sizing {
    kind: ConnectorKind,
    d_mm: f64,
    pitch_mm: f64,
    fallback: Option<String>,
}

fn sizing(spec: &ConnectorSpec, r_mm: f64, kind: ConnectorKind) -> Sizing {
    let k = spec.bolt_ratio.clamp(0.2, 0.8);
    let d_raw = 2.0 * k * r_mm;
    if kind == ConnectorKind::Dowel {
        return Sizing {
            kind,
            d_mm: (d_raw * 2.0).floor() / 2.0,
            pitch_mm: 0.0,
            fallback: None,
        };
    }
    match thread::standard_diameter_at_most(d_raw) {
        Some(d) if d >= MIN_THREAD_DIAMETER_MM => {
            let pitch = spec
                .pitch_mm
                .unwrap_or_else(|| thread::iso_coarse_pitch(d).max(spec.min_pitch_mm));
            Sizing {
                kind,
                d_mm: d,
                pitch_mm: pitch,
                fallback: None,
            }
        }
        _ => Sizing {
            kind: ConnectorKind::Dowel,
            d_mm: (d_raw * 2.0).floor() / 2.0,
            pitch_mm: 0.0,
            fallback: Some(format!(
                "a {d_raw:.1} mm thread is below M{MIN_THREAD_DIAMETER_MM:.0}, the smallest an FDM printer makes well; made a plain dowel instead"
            )),
        },
    }
}

fn place(mut m: Mesh, origin: DVec3, dir: DVec3) -> Mesh {
    let rot: DMat3 = rotation_between(DVec3::Z, dir);
    m.transform(rot, origin);
    m
}

fn bolt_solid(d: f64, p: f64, len: f64, hand: Handedness, z_start: f64) -> ThreadedSolid {
    let prof = IsoProfile {
        major_diameter_mm: d,
        pitch_mm: p,
    };
    let r_min = prof.minor_diameter_mm() / 2.0;
    ThreadedSolid {
        profile: prof,
        radial_offset_mm: 0.0,
        handedness: hand,
        z_start_mm: z_start,
        z_end_mm: len,
        thread_from_mm: 0.0,
        top_radius_mm: (r_min - 0.1 * p).max(0.2),
        bottom_radius_mm: 1e9,
        countersink: None,
    }
}

fn hole_solid(
    d: f64,
    p: f64,
    len: f64,
    clearance: f64,
    hand: Handedness,
    z_start: f64,
) -> ThreadedSolid {
    let prof = IsoProfile {
        major_diameter_mm: d,
        pitch_mm: p,
    };
    let r_out = d / 2.0 + clearance;
    ThreadedSolid {
        profile: prof,
        radial_offset_mm: clearance,
        handedness: hand,
        z_start_mm: z_start,
        z_end_mm: len + TIP_GAP_MM + r_out,
        thread_from_mm: f64::NEG_INFINITY,
        top_radius_mm: 0.2,
        bottom_radius_mm: 1e9,
        countersink: Some((0.0, r_out + 0.5)),
    }
}

fn stud_solid(d: f64, p: f64, l1: f64, l2: f64, hand: Handedness, detail: Detail) -> Mesh {
    if detail == Detail::Draft {
        return thread::cylinder(draft_around(d / 2.0), -l1, l2, 0.0, DRAFT_SEGMENTS);
    }
    let prof = IsoProfile {
        major_diameter_mm: d,
        pitch_mm: p,
    };
    let r_tip = (prof.minor_diameter_mm() / 2.0 - 0.1 * p).max(0.2);
    ThreadedSolid {
        profile: prof,
        radial_offset_mm: 0.0,
        handedness: hand,
        z_start_mm: -l1,
        z_end_mm: l2,
        thread_from_mm: f64::NEG_INFINITY,
        top_radius_mm: r_tip,
        bottom_radius_mm: r_tip,
        countersink: None,
    }
    .mesh(thread::segments_for(d))
}

/// How a connector's solids are made.
///
/// `Print` is what every export, project and editor cut makes. `Draft` is for the planner's
/// search alone ([`crate::plan`]): each solid is replaced by a plain cylinder that contains
/// it (bolts, pins and studs: a polygon around the major diameter) or that it contains
/// (holes: a polygon inside the thread's minor diameter, with the hole's conical end), so
/// a part carrying many connectors stays near its model's triangle count, and a draft part
/// is never smaller where it is solid: its fit and its screwing check are never more
/// lenient than the printed part's. The planner evaluates its plan at `Print` detail
/// before returning it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Detail {
    /// The printed threads: [`thread::segments_for`] around, rows every P/16.
    #[default]
    Print,
    /// The planner's envelopes: [`DRAFT_SEGMENTS`] around, no thread.
    Draft,
}

/// Segments around a draft connector's cylinders.
pub const DRAFT_SEGMENTS: usize = 12;

/// How the connector is joined to the parts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BuiltBy {
    /// By construction ([`crate::construct`]): the cut face re-triangulated around the
    /// footprint, no Boolean.
    #[default]
    Construction,
    /// By Booleans (M1 ∪ B, M2 − H): asked for, or the construction refused.
    Boolean,
}

/// Builds the connector of one cut: by construction, falling back to the Boolean for a
/// part whose construction is refused (the report's `boolean_because` says why).
///
/// `m1` lies on the `normal` side of the cut face through `origin` (the centre O);
/// `inscribed_r_mm` is R at O. Preconditions: both parts closed and oriented.
pub fn build(
    m1: &Mesh,
    m2: &Mesh,
    origin: DVec3,
    normal: DVec3,
    inscribed_r_mm: f64,
    spec: &ConnectorSpec,
    engine: &dyn BooleanEngine,
) -> Result<Connected> {
    build_by(
        m1,
        m2,
        origin,
        normal,
        inscribed_r_mm,
        spec,
        engine,
        BuiltBy::Construction,
        Detail::Print,
    )
}

/// [`build`], choosing how: `BuiltBy::Boolean` skips the construction (the reference the
/// tests and `bench` compare it with), and how finely: `Detail::Draft` for the planner's
/// search only.
#[allow(clippy::too_many_arguments)]
pub fn build_by(
    m1: &Mesh,
    m2: &Mesh,
    origin: DVec3,
    normal: DVec3,
    inscribed_r_mm: f64,
    spec: &ConnectorSpec,
    engine: &dyn BooleanEngine,
    how: BuiltBy,
    detail: Detail,
) -> Result<Connected> {
    let (carrier_is_m1, dir) = match spec.bolt_side {
        BoltSide::M1 => (true, -normal),
        BoltSide::M2 => (false, normal),
    };
    let receiver = if carrier_is_m1 { m2 } else { m1 };
    let carrier = if carrier_is_m1 { m1 } else { m2 };
    let first = sizing(spec, inscribed_r_mm, spec.kind);
    // Each part read once for every question the sizing and the construction ask of it:
    // sizes only shrink, so the first size's wall cylinder bounds them all (a question
    // outside it reads the part afresh). The bolt stands along `dir`, the holes go
    // along `dir` into the receiver and, for a stud, along `-dir` into the carrier.
    let reach = |d: DVec3| first_wall_cylinder(spec, &first, origin, d).bounds();
    let carrier_reach = match first.kind {
        ConnectorKind::Stud => reach(-dir),
        _ => reach(dir),
    };
    // The two parts side by side: each pass is memory-bound and partly serial.
    let (recv_scan, carr_scan) = rayon::join(
        || construct::scan(receiver, origin, -dir, face_tolerance(receiver), reach(dir)),
        || construct::scan(carrier, origin, dir, face_tolerance(carrier), carrier_reach),
    );
    let (sz, length, mut warnings) = size_with_wall(
        receiver,
        carrier,
        origin,
        dir,
        (Near::of(&recv_scan), Near::of(&carr_scan)),
        first,
        spec,
    )?;
    let c = spec.clearance_mm;
    let hand = spec.handedness;
    let shapes = Shapes {
        kind: sz.kind,
        d: sz.d_mm,
        p: sz.pitch_mm,
        len: length,
        clearance: c,
        hand,
        detail,
    };
    let mut solids = ConnectorSolids::default();
    let joiner = Joiner {
        engine,
        how,
        origin,
    };
    // The two parts are joined side by side; their refusals are kept in the order the
    // joins are listed in.
    let mut refusals = Vec::new();
    let (new_carrier, new_receiver, stud) = match sz.kind {
        ConnectorKind::Bolt | ConnectorKind::Dowel => {
            let (b, h) = (shapes.pin(), shapes.hole());
            let (carried, received) = rayon::join(
                || joiner.join(carrier, &carr_scan, &b, dir, Join::Add),
                || joiner.join(receiver, &recv_scan, &h, dir, Join::Subtract),
            );
            let ((nc, bolt), (nr, hole)) =
                (carried.take(&mut refusals)?, received.take(&mut refusals)?);
            solids.bolt = Some(bolt);
            solids.hole = Some(hole);
            (nc, nr, None)
        }
        ConnectorKind::Stud => {
            let s = place(
                stud_solid(sz.d_mm, sz.pitch_mm, length, length, hand, detail),
                origin,
                dir,
            );
            let h = shapes.hole();
            let (received, carried) = rayon::join(
                || joiner.join(receiver, &recv_scan, &h, dir, Join::Subtract),
                || joiner.join(carrier, &carr_scan, &h, -dir, Join::Subtract),
            );
            let ((nr, hole), (nc, hole_m1)) =
                (received.take(&mut refusals)?, carried.take(&mut refusals)?);
            solids.stud = Some(s.clone());
            solids.hole = Some(hole);
            solids.hole_m1 = Some(hole_m1);
            (nc, nr, Some(s))
        }
    };
    if let Some(f) = &sz.fallback {
        warnings.push(f.clone());
    }
    let (m1n, m2n) = if carrier_is_m1 {
        (new_carrier, new_receiver)
    } else {
        (new_receiver, new_carrier)
    };
    let turns = if sz.pitch_mm > 0.0 {
        length / sz.pitch_mm
    } else {
        0.0
    };
    let built_by = match (how, refusals.is_empty()) {
        (BuiltBy::Construction, true) => BuiltBy::Construction,
        _ => BuiltBy::Boolean,
    };
    Ok(Connected {
        m1: m1n,
        m2: m2n,
        stud,
        report: ConnectorReport {
            kind: sz.kind,
            fallback: sz.fallback,
            nominal_diameter_mm: sz.d_mm,
            pitch_mm: sz.pitch_mm,
            length_mm: length,
            clearance_mm: c,
            handedness: hand,
            bolt_side: spec.bolt_side,
            turns,
            origin_mm: origin,
            direction: dir,
            warnings,
            built_by,
            boolean_because: (!refusals.is_empty()).then(|| refusals.join("; ")),
        },
        solids,
    })
}

/// The sizing loop: from `sz`, the largest connector whose hole (and, for a stud, both
/// holes) fits with its wall by the exact proof, stepping down the standard sizes, then
/// to a dowel; with its length and the warnings saying what changed.
fn size_with_wall(
    receiver: &Mesh,
    carrier: &Mesh,
    origin: DVec3,
    dir: DVec3,
    (recv, carr): (Near, Near),
    mut sz: Sizing,
    spec: &ConnectorSpec,
) -> Result<(Sizing, f64, Vec<String>)> {
    let mut warnings = Vec::new();
    // Find a size whose hole fits with the wall; step down the standard sizes if needed.
    // The wall proof is exact (`wall`): no triangle of the receiver comes within the wall
    // of the hole's solid. Sizes only shrink, so the first one's cylinder
    // ([`first_wall_cylinder`]) bounds every question: its candidate triangles were
    // gathered once.
    let (tol_recv, tol_carr) = (recv.plane_tol_mm, carr.plane_tol_mm);
    let (recv_near, carr_near) = (recv.cands, carr.cands);
    let length = loop {
        let wanted = wanted_length(spec, sz.d_mm);
        let r_check = sz.d_mm / 2.0 + spec.clearance_mm + spec.min_wall_mm;
        let extra = TIP_GAP_MM + sz.d_mm / 2.0 + spec.clearance_mm;
        let free = |part: &Mesh, cands: &[usize], dir: DVec3, tol: f64| {
            wall::free_height(
                part,
                cands,
                origin,
                dir,
                r_check,
                wanted + extra + spec.min_wall_mm,
                tol,
                WALL_PRECISION_MM,
            )
        };
        // The wall also caps the hole's tip.
        let mut len =
            (free(receiver, recv_near, dir, tol_recv) - extra - spec.min_wall_mm).min(wanted);
        if sz.kind == ConnectorKind::Stud {
            let free1 = free(carrier, carr_near, -dir, tol_carr);
            len = len.min(free1 - extra - spec.min_wall_mm);
        }
        let min_len = (2.0 * sz.pitch_mm).max(0.5 * sz.d_mm).max(2.0);
        if len >= min_len {
            if len < wanted - 1e-9 {
                warnings.push(format!(
                    "bolt shortened from {wanted:.1} mm to {len:.1} mm to keep a {:.1} mm wall around the hole",
                    spec.min_wall_mm
                ));
            }
            break len;
        }
        // Too little room: try the next smaller size, then a dowel.
        let smaller = thread::ISO_COARSE
            .iter()
            .rev()
            .find(|(d, _)| *d < sz.d_mm - 1e-9 && *d >= MIN_THREAD_DIAMETER_MM)
            .map(|&(d, _)| d);
        match (sz.kind, smaller) {
            (ConnectorKind::Dowel, _) if sz.d_mm > 3.0 => {
                sz.d_mm = (sz.d_mm - 1.0).max(3.0);
            }
            (ConnectorKind::Dowel, _) => {
                return Err(Error::Section(format!(
                    "no room for a connector: the part receiving it is less than {:.1} mm deep around the centre; move the section to a thicker place",
                    min_len + extra + spec.min_wall_mm
                )))
            }
            (_, Some(d)) => {
                warnings.push(format!("M{} did not fit with its wall; using M{d}", sz.d_mm));
                sz.d_mm = d;
                sz.pitch_mm = spec
                    .pitch_mm
                    .unwrap_or_else(|| thread::iso_coarse_pitch(d).max(spec.min_pitch_mm));
            }
            (_, None) => {
                sz.fallback = Some(format!(
                    "no thread of M{MIN_THREAD_DIAMETER_MM:.0} or more fits with its wall; made a plain dowel instead"
                ));
                sz.kind = ConnectorKind::Dowel;
                sz.d_mm = (sz.d_mm - 1.0).max(3.0);
                sz.pitch_mm = 0.0;
            }
        }
    };
    Ok((sz, length, warnings))
}

/// What the sizing loop knows of one part: the triangles near the first size's wall
/// cylinder ([`wall::candidates`] for it; unused for a bolt's carrier) and the plane's
/// tolerance, mm.
#[derive(Clone, Copy)]
struct Near<'a> {
    cands: &'a [usize],
    plane_tol_mm: f64,
}

impl<'a> Near<'a> {
    fn of(scan: &'a PartScan) -> Near<'a> {
        Near {
            cands: scan.near(),
            plane_tol_mm: scan.plane_tol_mm(),
        }
    }
}

/// The wall cylinder of the first size the sizing loop tries, on the axis from `origin`
/// along unit `dir`: the hole's radius plus clearance and wall, up the wanted length, the
/// tip gap and the tip's wall. Every later size is smaller, so this bounds every question
/// the loop asks.
fn first_wall_cylinder(
    spec: &ConnectorSpec,
    sz: &Sizing,
    origin: DVec3,
    dir: DVec3,
) -> wall::Cylinder {
    let r = sz.d_mm / 2.0 + spec.clearance_mm + spec.min_wall_mm;
    wall::Cylinder {
        origin,
        dir,
        radius_mm: r,
        height_mm: wanted_length(spec, sz.d_mm) + TIP_GAP_MM + r,
    }
}

/// The engagement length a connector of nominal diameter `d_mm` asks for before the wall
/// proof shortens it, mm: the spec's, or 1.5 × d up to [`DEFAULT_MAX_LENGTH_MM`]; at
/// least 0.5.
fn wanted_length(spec: &ConnectorSpec, d_mm: f64) -> f64 {
    spec.length_mm
        .unwrap_or((1.5 * d_mm).min(DEFAULT_MAX_LENGTH_MM))
        .max(0.5)
}

/// Bisection precision of the wall proof's free depth, mm.
const WALL_PRECISION_MM: f64 = 0.01;

/// Corners this close to the cut plane lie on the cut face: [`crate::tolerance::CUT_FACE_REL`]
/// of the part's diagonal.
fn face_tolerance(part: &Mesh) -> f64 {
    use rayon::prelude::*;
    let b = part
        .positions
        .par_chunks(1 << 14)
        .map(crate::geom::Aabb::from_points)
        .reduce(|| crate::geom::Aabb::EMPTY, |a, b| a.union(&b));
    crate::tolerance::CUT_FACE_REL * (b.max - b.min).length()
}

/// One connector's sizes, and its surfaces in its own frame (axis +z, face at z = 0).
struct Shapes {
    kind: ConnectorKind,
    d: f64,
    p: f64,
    len: f64,
    clearance: f64,
    hand: Handedness,
    detail: Detail,
}

/// The radius of a [`DRAFT_SEGMENTS`]-gon whose edges touch the circle of radius `r_mm`:
/// the polygon contains the circle.
fn draft_around(r_mm: f64) -> f64 {
    r_mm / (std::f64::consts::PI / DRAFT_SEGMENTS as f64).cos()
}

/// A connector solid that can be made open at the face (for the construction) or closed
/// from a given start (for the Boolean and display).
enum Shape {
    Thread(ThreadedSolid),
    Cylinder {
        radius: f64,
        top: f64,
        chamfer: f64,
        segments: usize,
    },
}

impl Shape {
    fn closed(&self, z_start: f64) -> Mesh {
        match self {
            Shape::Thread(t) => {
                let mut t = *t;
                t.z_start_mm = z_start;
                t.mesh(thread::segments_for(t.profile.major_diameter_mm))
            }
            Shape::Cylinder {
                radius,
                top,
                chamfer,
                segments,
            } => thread::cylinder(*radius, z_start, *top, *chamfer, *segments),
        }
    }
    /// The surface from the face (z = 0) up, its ring the first vertices.
    fn open(&self) -> (Mesh, usize) {
        match self {
            Shape::Thread(t) => {
                let mut t = *t;
                t.z_start_mm = 0.0;
                let n = thread::segments_for(t.profile.major_diameter_mm);
                (t.mesh_open_bottom(n), n.max(8))
            }
            Shape::Cylinder {
                radius,
                top,
                chamfer,
                segments,
            } => (
                thread::cylinder_open_bottom(*radius, 0.0, *top, *chamfer, *segments),
                (*segments).max(8),
            ),
        }
    }
}

impl Shapes {
    /// The bolt (or dowel pin).
    fn pin(&self) -> Shape {
        if self.detail == Detail::Draft {
            // A flat-topped cylinder around the major diameter: contains the bolt.
            return Shape::Cylinder {
                radius: draft_around(self.d / 2.0),
                top: self.len,
                chamfer: 0.0,
                segments: DRAFT_SEGMENTS,
            };
        }
        match self.kind {
            ConnectorKind::Dowel => {
                let r = self.d / 2.0;
                Shape::Cylinder {
                    radius: r,
                    top: self.len,
                    chamfer: 0.5f64.min(r * 0.3),
                    segments: thread::segments_for(self.d),
                }
            }
            _ => Shape::Thread(bolt_solid(self.d, self.p, self.len, self.hand, 0.0)),
        }
    }
    /// The hole for it.
    fn hole(&self) -> Shape {
        if self.detail == Detail::Draft {
            // Inside the hole: its least radius, and its 45° end down to 0.2 mm at the top.
            let (r, top) = match self.kind {
                ConnectorKind::Dowel => {
                    let r = self.d / 2.0 + self.clearance;
                    (r, self.len + TIP_GAP_MM + r)
                }
                _ => {
                    let t = hole_solid(self.d, self.p, self.len, self.clearance, self.hand, 0.0);
                    (
                        t.profile.minor_diameter_mm() / 2.0 + t.radial_offset_mm,
                        t.z_end_mm,
                    )
                }
            };
            // Inside the printed polygon too: its edges lie a sagitta inside the circle.
            let r = r * (std::f64::consts::PI / thread::segments_for(self.d) as f64).cos();
            return Shape::Cylinder {
                radius: r,
                top,
                chamfer: (r - 0.2).max(0.0),
                segments: DRAFT_SEGMENTS,
            };
        }
        match self.kind {
            ConnectorKind::Dowel => {
                let r = self.d / 2.0 + self.clearance;
                Shape::Cylinder {
                    radius: r,
                    top: self.len + TIP_GAP_MM + r,
                    chamfer: r - 0.2,
                    segments: thread::segments_for(self.d),
                }
            }
            _ => Shape::Thread(hole_solid(
                self.d,
                self.p,
                self.len,
                self.clearance,
                self.hand,
                0.0,
            )),
        }
    }
}

/// Joins connector shapes to parts: by construction unless told otherwise or refused,
/// then by Boolean; collects the refusals.
struct Joiner<'a> {
    engine: &'a dyn BooleanEngine,
    how: BuiltBy,
    origin: DVec3,
}

/// A part joined with a connector shape: the new part and the shape's solid, and why the
/// construction refused it (the Boolean then made it), if it did.
struct Joined {
    made: Result<(Mesh, Mesh)>,
    refusal: Option<String>,
}

impl Joined {
    /// What was made, its refusal (if any) appended to `refusals`.
    fn take(self, refusals: &mut Vec<String>) -> Result<(Mesh, Mesh)> {
        refusals.extend(self.refusal);
        self.made
    }
}

impl Joiner<'_> {
    /// `scanned`: the part's [`construct::scan`] for this face.
    fn join(
        &self,
        part: &Mesh,
        scanned: &PartScan,
        shape: &Shape,
        dir: DVec3,
        join: Join,
    ) -> Joined {
        let mut refusal = None;
        if self.how == BuiltBy::Construction {
            let (surface, ring_len) = shape.open();
            // The solid it amounts to: the same surface closed on the face (what
            // `shape.closed(0.0)` makes, without making the surface twice).
            let solid = thread::close_bottom(surface.clone(), ring_len);
            let fp = Footprint {
                surface: place(surface, self.origin, dir),
                ring_len,
                origin: self.origin,
                dir,
            };
            match construct::attach_scanned(part, scanned, &fp, join) {
                Ok(m) => {
                    return Joined {
                        made: Ok((m, place(solid, self.origin, dir))),
                        refusal: None,
                    }
                }
                Err(Refusal(why)) => refusal = Some(why),
            }
        }
        let tol = scanned.plane_tol_mm();
        let depth = base_overlap(part, shape, self.origin, dir, tol);
        let solid = place(shape.closed(-depth), self.origin, dir);
        let op = match join {
            Join::Add => BoolOp::Union,
            Join::Subtract => BoolOp::Difference,
        };
        Joined {
            made: self.engine.apply(part, &solid, op).map(|m| (m, solid)),
            refusal,
        }
    }
}

/// How far a Boolean solid reaches behind the face (into its own part for a bolt, away
/// from the part for a hole), mm: [`BASE_OVERLAP_MM`], so that the Boolean never meets the
/// face flush, or half the room the part leaves there when it leaves less (the exact
/// wall proof, [`wall::free_height`], on the cylinder around the solid's base). A reach
/// deeper than a thin carrier would poke out through its far side as a nub.
fn base_overlap(part: &Mesh, shape: &Shape, origin: DVec3, dir: DVec3, tol: f64) -> f64 {
    let radius = shape
        .closed(-BASE_OVERLAP_MM)
        .positions
        .iter()
        .filter(|p| p.z <= 0.0)
        .map(|p| p.truncate().length())
        .fold(0.0, f64::max);
    let cyl = wall::Cylinder {
        origin,
        dir: -dir,
        radius_mm: radius,
        height_mm: BASE_OVERLAP_MM,
    };
    let near = wall::candidates(part, &cyl);
    let free = wall::free_height(
        part,
        &near,
        origin,
        -dir,
        radius,
        BASE_OVERLAP_MM,
        tol,
        WALL_PRECISION_MM,
    );
    if free >= BASE_OVERLAP_MM {
        BASE_OVERLAP_MM
    } else {
        0.5 * free
    }
}

/// The connector a section would get, not built yet: from the sizing rule alone
/// ([`nominal`]) or after the wall proof on the split pieces ([`sized`], what the live
/// preview shows).
#[derive(Clone, Debug, PartialEq)]
pub struct NominalConnector {
    /// The kind it would be (a thread too small for FDM falls back to a dowel).
    pub kind: ConnectorKind,
    /// Nominal diameter, mm.
    pub diameter_mm: f64,
    /// Thread pitch, mm (0 for a dowel).
    pub pitch_mm: f64,
    /// Engagement length, mm.
    pub length_mm: f64,
    /// Why the kind changed, if it did.
    pub fallback: Option<String>,
}

/// The nominal connector for a face whose inscribed (or K3M) radius is `r_mm`.
pub fn nominal(spec: &ConnectorSpec, r_mm: f64) -> NominalConnector {
    let sz = sizing(spec, r_mm, spec.kind);
    NominalConnector {
        kind: sz.kind,
        diameter_mm: sz.d_mm,
        pitch_mm: sz.pitch_mm,
        length_mm: wanted_length(spec, sz.d_mm),
        fallback: sz.fallback,
    }
}

/// The connector a cut would get after the wall proof (what [`build`] will make), for
/// the live preview: the sizing loop on the split pieces, without joining anything.
/// Errors as [`build`] does when no connector fits.
pub fn sized(
    m1: &Mesh,
    m2: &Mesh,
    origin: DVec3,
    normal: DVec3,
    inscribed_r_mm: f64,
    spec: &ConnectorSpec,
) -> Result<NominalConnector> {
    let (receiver, carrier, dir) = match spec.bolt_side {
        BoltSide::M1 => (m2, m1, -normal),
        BoltSide::M2 => (m1, m2, normal),
    };
    let start = sizing(spec, inscribed_r_mm, spec.kind);
    let near = |part: &Mesh, dir: DVec3| {
        wall::candidates(part, &first_wall_cylinder(spec, &start, origin, dir))
    };
    let recv_near = near(receiver, dir);
    let (carr_near, tol_carr) = match start.kind {
        ConnectorKind::Stud => (near(carrier, -dir), face_tolerance(carrier)),
        _ => (Vec::new(), 0.0),
    };
    let recv = Near {
        cands: &recv_near,
        plane_tol_mm: face_tolerance(receiver),
    };
    let carr = Near {
        cands: &carr_near,
        plane_tol_mm: tol_carr,
    };
    let (sz, length, _) =
        size_with_wall(receiver, carrier, origin, dir, (recv, carr), start, spec)?;
    Ok(NominalConnector {
        kind: sz.kind,
        diameter_mm: sz.d_mm,
        pitch_mm: sz.pitch_mm,
        length_mm: length,
        fallback: sz.fallback,
    })
}

/// The ISO designation of a thread, `M20×2.5` (diameter and pitch in mm): the one place
/// the wording of a thread is made.
pub fn thread_label(diameter_mm: f64, pitch_mm: f64) -> String {
    let p = format!("{pitch_mm:.2}");
    let p = p.trim_end_matches('0').trim_end_matches('.');
    format!("M{diameter_mm:.0}×{p}")
}

impl ConnectorKind {
    /// The kind in words, lower case (`bolt`, `stud`, `dowel`).
    pub fn noun(self) -> &'static str {
        match self {
            ConnectorKind::Bolt => "bolt",
            ConnectorKind::Stud => "stud",
            ConnectorKind::Dowel => "dowel",
        }
    }
}

/// What the sizing rule gives: `bolt M20×2.5, 30 mm long` or `dowel Ø8.0 mm, 12 mm deep`.
impl std::fmt::Display for NominalConnector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.kind {
            ConnectorKind::Dowel => write!(
                f,
                "dowel Ø{:.1} mm, {:.0} mm deep",
                self.diameter_mm, self.length_mm
            ),
            k => write!(
                f,
                "{} {}, {:.0} mm long",
                k.noun(),
                thread_label(self.diameter_mm, self.pitch_mm),
                self.length_mm
            ),
        }
    }
}

/// What was built: `bolt M20×2.5, 30 mm long, 12.0 turns` or `dowel Ø8.0 mm, 12 mm deep`.
impl std::fmt::Display for ConnectorReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.kind {
            ConnectorKind::Dowel => write!(
                f,
                "dowel Ø{:.1} mm, {:.0} mm deep",
                self.nominal_diameter_mm, self.length_mm
            ),
            k => write!(
                f,
                "{} {}, {:.0} mm long, {:.1} turns",
                k.noun(),
                thread_label(self.nominal_diameter_mm, self.pitch_mm),
                self.length_mm,
                self.turns
            ),
        }
    }
}
