//! Screwing collision (SPEC §2.8, paper §6.1): does the cut-off piece M1 hit the rest M2
//! while it is screwed out?
//!
//! The motion f(θ) turns M1 about the bolt axis by θ and slides it θ·P/2π along the
//! section normal n (toward M1, away from M2), for as many turns as the thread engages; a
//! dowel is pulled straight out. Two checks:
//! - [`CollisionMethod::Revolve`] (ours, the default): M1 and M2 are sampled by lines
//!   parallel to the axis, at radii r and angles φ, each line giving the solid's axial
//!   intervals. After a turn the swept set is a solid of revolution, so the union of M1's
//!   intervals at radius r over all φ, stretched by the travel, is a superset of S there:
//!   an M2 line that misses it cannot collide, and most lines stop at that test. On the
//!   lines that do not, the sweep is followed exactly: M1's line at angle φ' passes angle
//!   φ after turning Δ = φ' − φ and again every turn, each time raised by the travel so
//!   far, which also times the first contact. The volume of I sums overlap length ×
//!   r·Δr·Δφ. Each triangle is tested only on the lines its (r, φ) range covers, and a
//!   triangle whose range covers many lines (the caps, long slivers, triangles near the
//!   axis) only on the lines of each ring's circle arcs inside it, so the cost is linear
//!   in the triangles (8–10 ms at 110k on a 2-core machine).
//! - [`CollisionMethod::Swept`] (the paper's): the signed distance of M1 sampled over the
//!   motion, S its zero iso-surface (marching tetrahedra), and I = S ∩ M2 by a Boolean.
//!
//! Both use the split pieces before the connector, which is how "the bolt inside its
//! hole" is left out: the bolt leaves its hole along the same screw motion, so it never
//! collides. The contact across the cut face has no volume and is left out too: the
//! revolve check keeps only positive-length overlaps, and the swept check removes I's
//! part within ¾ voxel of the face.
//!
//! Near the start of the motion, where M1 has turned less than a turn, the sweep is not a
//! solid of revolution; the exact pass handles that (on the demo's belly cut the full
//! revolution alone over-counts I by half: 18 008 against 11 969 mm³).

use std::f64::consts::TAU;

use glam::{DMat3, DQuat, DVec2, DVec3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::boolean::{BoolOp, BooleanEngine};
use crate::connector::{ConnectorKind, ConnectorReport};
use crate::error::{Error, Result};
use crate::geom::{fast_atan2, FAST_ATAN2_ERR};
use crate::mesh::{KeyedMesh, Mesh};
use crate::paper::section_axes;
use crate::sdf::{sample_grid, GridFrame, SignedDistance};
use crate::thread::Handedness;
use crate::tolerance::{MIN_COLLISION_VOXELS, SAMPLE_REL};

/// Which collision check runs after a cut.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CollisionMethod {
    /// The fast check in the (axial, radial) half-plane (the default).
    #[default]
    Revolve,
    /// The paper's swept volume and Boolean.
    Swept,
    /// No check.
    Off,
}

/// The unscrewing motion of M1.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Motion {
    /// A point of the bolt axis (O, on the section plane), mm.
    pub origin_mm: DVec3,
    /// Unit axis, the section normal: M1 moves this way when unscrewed.
    pub axis: DVec3,
    /// Thread pitch, mm (0 for a dowel).
    pub pitch_mm: f64,
    /// How far M1 travels before it is free, mm (the engagement length).
    pub travel_mm: f64,
    /// False for a dowel (pulled straight out).
    pub rotates: bool,
    /// Thread hand: a right-hand thread unscrews turning positively about `axis`.
    pub handedness: Handedness,
}

impl Motion {
    /// The motion of a built connector at a section with unit normal `normal` (toward
    /// M1).
    pub fn of(report: &ConnectorReport, normal: DVec3) -> Motion {
        Motion::new(
            report.kind,
            report.pitch_mm,
            report.length_mm,
            report.handedness,
            report.origin_mm,
            normal,
        )
    }

    /// The motion of a connector not built yet (`connector::sized` or `nominal`), for the
    /// live preview and the optimizer's candidates.
    pub fn nominal(
        n: &crate::connector::NominalConnector,
        handedness: Handedness,
        origin_mm: DVec3,
        normal: DVec3,
    ) -> Motion {
        Motion::new(
            n.kind,
            n.pitch_mm,
            n.length_mm,
            handedness,
            origin_mm,
            normal,
        )
    }

    /// The motion of a connector of `kind` (pitch and engagement length in mm) at O =
    /// `origin_mm`, section normal `normal`: a dowel (or a zero pitch) is pulled straight.
    pub fn new(
        kind: ConnectorKind,
        pitch_mm: f64,
        length_mm: f64,
        handedness: Handedness,
        origin_mm: DVec3,
        normal: DVec3,
    ) -> Motion {
        let rotates = kind != ConnectorKind::Dowel && pitch_mm > 0.0;
        Motion {
            origin_mm,
            axis: normal.normalize(),
            pitch_mm: if rotates { pitch_mm } else { 0.0 },
            travel_mm: length_mm.max(0.0),
            rotates,
            handedness,
        }
    }
    /// Turns until M1 is free.
    pub fn turns(&self) -> f64 {
        if self.rotates && self.pitch_mm > 0.0 {
            self.travel_mm / self.pitch_mm
        } else {
            0.0
        }
    }
    /// The rigid motion at travel `s_mm` ∈ [0, travel]: rotation and translation, as
    /// `x ↦ R·(x − o) + o + s·axis`.
    pub fn at(&self, s_mm: f64) -> (DMat3, DVec3) {
        let angle = if self.rotates && self.pitch_mm > 0.0 {
            let a = TAU * s_mm / self.pitch_mm;
            match self.handedness {
                Handedness::Right => a,
                Handedness::Left => -a,
            }
        } else {
            0.0
        };
        let r = DMat3::from_quat(DQuat::from_axis_angle(self.axis, angle));
        (r, self.origin_mm - r * self.origin_mm + self.axis * s_mm)
    }
}

/// The verdict of a collision check.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CollisionReport {
    /// True when M1 hits M2 while it is screwed out.
    pub collides: bool,
    /// Volume of the collision region I, mm³.
    pub volume_mm3: f64,
    /// Which check ran.
    pub method: CollisionMethod,
    /// Points of I (at most [`MAX_POINTS`]), mm, for highlighting.
    pub points_mm: Vec<DVec3>,
    /// Travel (mm along the axis) at which M1 first touches M2, when it collides (from the
    /// revolve lines, for both checks).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub first_contact_mm: Option<f64>,
    /// The point of I nearest the bolt axis, mm (the paper's p_c).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nearest_axis_mm: Option<DVec3>,
    /// The point of I farthest from the bolt axis, mm (the paper's p_f).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub farthest_axis_mm: Option<DVec3>,
    /// Turns the motion takes in all.
    pub turns: f64,
    /// Milliseconds the check took.
    pub ms: f64,
}

/// The swept volume and collision region as meshes, for display.
#[derive(Clone, Debug)]
pub struct CollisionMeshes {
    /// S: the swept volume (revolve: the outer envelope of revolution).
    pub swept: KeyedMesh,
    /// I, when the check builds it as a mesh (swept check).
    pub region: Option<KeyedMesh>,
}

/// A check's result.
#[derive(Clone, Debug)]
pub struct Collision {
    /// The verdict.
    pub report: CollisionReport,
    /// S and I for display.
    pub meshes: Option<CollisionMeshes>,
}

/// Most points of I a report carries.
pub const MAX_POINTS: usize = 256;

/// Settings of the checks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CollisionSettings {
    /// Revolve: sample radii across M1's reach.
    pub radii: usize,
    /// Revolve: sample angles per turn.
    pub angles: usize,
    /// Swept: voxels along the longest side of S's box.
    pub swept_resolution: usize,
}

impl Default for CollisionSettings {
    fn default() -> Self {
        CollisionSettings {
            radii: 160,
            angles: 120,
            swept_resolution: 64,
        }
    }
}

/// Checks screwing `m1` out of `m2` (the split pieces, closed) along `motion` with
/// `method` (not `Off`) and default settings.
pub fn check(
    m1: &Mesh,
    m2: &Mesh,
    motion: &Motion,
    method: CollisionMethod,
    engine: &dyn BooleanEngine,
) -> Result<Collision> {
    check_with(
        m1,
        m2,
        motion,
        method,
        &CollisionSettings::default(),
        engine,
    )
}

/// [`check`] with explicit settings.
pub fn check_with(
    m1: &Mesh,
    m2: &Mesh,
    motion: &Motion,
    method: CollisionMethod,
    settings: &CollisionSettings,
    engine: &dyn BooleanEngine,
) -> Result<Collision> {
    let t = std::time::Instant::now();
    let c = match method {
        CollisionMethod::Revolve => revolve(m1, m2, motion, settings),
        CollisionMethod::Swept => {
            let mut c = swept(m1, m2, motion, settings, engine)?;
            if c.report.collides {
                // The swept volume does not time the contact; the revolve lines do.
                c.report.first_contact_mm =
                    revolve(m1, m2, motion, settings).report.first_contact_mm;
            }
            c
        }
        CollisionMethod::Off => {
            return Err(Error::Section(
                "no collision method chosen; pick revolve or swept".into(),
            ))
        }
    };
    Ok(finish(c, motion, t))
}

/// A check's report completed: the points nearest and farthest from the axis, the points
/// thinned to [`MAX_POINTS`], the time since `t`.
fn finish(mut c: Collision, motion: &Motion, t: std::time::Instant) -> Collision {
    // The extremes from the axis (the optimizer's p_c and p_f) before thinning.
    let dist = |p: &DVec3| {
        let d = *p - motion.origin_mm;
        (d - motion.axis * d.dot(motion.axis)).length()
    };
    let pts = &c.report.points_mm;
    c.report.nearest_axis_mm = pts
        .iter()
        .copied()
        .min_by(|a, b| dist(a).total_cmp(&dist(b)));
    c.report.farthest_axis_mm = pts
        .iter()
        .copied()
        .max_by(|a, b| dist(a).total_cmp(&dist(b)));
    c.report.points_mm = thin(std::mem::take(&mut c.report.points_mm));
    c.report.ms = t.elapsed().as_secs_f64() * 1e3;
    c
}

/// One triangle seen in the axis frame: its corners' (x, z) in the plane ⟂ axis, their
/// axial heights, and 1 / (twice its signed area in that plane), non-zero (a triangle
/// edge-on to the axis meets no line and is not kept).
#[derive(Clone, Copy)]
struct AxTri {
    q: [DVec2; 3],
    h: [f64; 3],
    inv_area: f64,
}

/// A mesh seen in the axis frame: the triangles that may contain a sample line, each
/// with its corners' (x, z) in the plane ⟂ axis and their axial heights.
struct AxialTriangles {
    tris: Vec<AxTri>,
    /// Per triangle its least and greatest height (a compact copy of `tris[t].h` for the
    /// scans that ask only that).
    span: Vec<(f64, f64)>,
}

/// The vertices of `mesh` in the axis frame (`inv` the frame's inverse, `origin` on the
/// axis), on both cores: a few flops each.
fn axial_vertices(mesh: &Mesh, inv: &DMat3, origin: DVec3) -> Vec<DVec3> {
    mesh.positions
        .par_iter()
        .with_min_len(1 << 14)
        .map(|&p| *inv * (p - origin))
        .collect()
}

/// How far M1 reaches: the greatest distance of a corner of one of its triangles from the
/// axis, and the least and greatest axial height of those corners (`local` its vertices
/// in the axis frame).
fn reach(mesh: &Mesh, local: &[DVec3]) -> (f64, f64, f64) {
    let (r2, lo, hi) = mesh
        .triangles
        .par_iter()
        .with_min_len(1 << 13)
        .fold(
            || (0.0f64, f64::INFINITY, f64::NEG_INFINITY),
            |(r2, lo, hi), t| {
                t.iter().fold((r2, lo, hi), |(r2, lo, hi), &i| {
                    let p = local[i as usize];
                    (r2.max(p.x * p.x + p.z * p.z), lo.min(p.y), hi.max(p.y))
                })
            },
        )
        .reduce(
            || (0.0, f64::INFINITY, f64::NEG_INFINITY),
            |a, b| (a.0.max(b.0), a.1.min(b.1), a.2.max(b.2)),
        );
    (r2.sqrt(), lo, hi)
}

/// `mesh` in the axis frame (`local` its vertices there) and sorted into the rings of
/// `lines`, in one pass over its triangles on both cores: only the triangles that may
/// contain a line are kept (most of a fine mesh's triangles lie between the lines, and
/// are dropped before anything of them is stored).
fn gather(mesh: &Mesh, local: &[DVec3], lines: &Lines) -> (AxialTriangles, RingBuckets) {
    // Per vertex its angle and radius in line steps ([`Polar`]), and where it lies outside
    // the square around the outermost ring (a bit per side), so that a triangle whose
    // corners' box misses it is rejected on three bytes, without reading its corners.
    let reach = lines.r(lines.nr - 1) + lines.dr;
    let (polar, outside): (Vec<Polar>, Vec<u8>) = local
        .par_iter()
        .with_min_len(1 << 14)
        .map(|l| {
            let code = u8::from(l.x > reach)
                | u8::from(l.x < -reach) << 1
                | u8::from(l.z > reach) << 2
                | u8::from(l.z < -reach) << 3;
            (Polar::of(DVec2::new(l.x, l.z), lines), code)
        })
        .unzip();
    let per_block: Vec<Block> = mesh
        .triangles
        .par_chunks(1 << 11)
        .map(|chunk| Block::of(chunk, local, &polar, &outside, lines))
        .collect();
    Block::assemble(&per_block, lines)
}

/// One block of a mesh's triangles, as [`gather`] keeps them: the triangles that may
/// contain a line, and their spans as (ring, span) with the triangle numbered within the
/// block.
struct Block {
    tris: Vec<AxTri>,
    spans: Vec<(u32, Span)>,
}

impl Block {
    /// The triangles of `chunk` that may contain a line of `lines`, given their mesh's
    /// vertices in the axis frame (`local`), as [`Polar`]s and as outside codes.
    fn of(
        chunk: &[[u32; 3]],
        local: &[DVec3],
        polar: &[Polar],
        outside: &[u8],
        lines: &Lines,
    ) -> Block {
        let (mut tris, mut spans) = (Vec::new(), Vec::new());
        for t in chunk {
            let code = |i: u32| outside.get(i as usize).copied().unwrap_or(0);
            if code(t[0]) & code(t[1]) & code(t[2]) != 0 {
                continue;
            }
            // Most triangles of a fine mesh lie between the lines: their corners' angles
            // and radii say so before their positions are read.
            let quick = quick_cover(&t.map(|i| polar[i as usize]), lines);
            if quick == Some(None) {
                continue;
            }
            let c = t.map(|i| local[i as usize]);
            let q = c.map(|p| DVec2::new(p.x, p.z));
            let area = (q[1] - q[0]).perp_dot(q[2] - q[0]);
            if area == 0.0 {
                // Edge-on to the axis: no line crosses it.
                continue;
            }
            let cover = match quick {
                Some(Some(partial)) => partial.with_least_radius(tri_min_radius(&q), lines),
                _ => cover(&q, lines),
            };
            let Some(cover) = cover else {
                continue;
            };
            let tri = AxTri {
                q,
                h: [c[0].y, c[1].y, c[2].y],
                inv_area: 1.0 / area,
            };
            let before = spans.len();
            spans_of(&tri, &cover, tris.len() as u32, lines, &mut spans);
            if spans.len() > before {
                tris.push(tri);
            }
        }
        Block { tris, spans }
    }

    /// The blocks' triangles in one list (in block order) and their spans by ring.
    fn assemble(per_block: &[Block], lines: &Lines) -> (AxialTriangles, RingBuckets) {
        let mut offset = Vec::with_capacity(per_block.len());
        let mut kept = 0u32;
        for b in per_block {
            offset.push(kept);
            kept += b.tris.len() as u32;
        }
        let mut tris = Vec::with_capacity(kept as usize);
        for b in per_block {
            tris.extend_from_slice(&b.tris);
        }
        let span = tris
            .iter()
            .map(|t| {
                (
                    t.h[0].min(t.h[1]).min(t.h[2]),
                    t.h[0].max(t.h[1]).max(t.h[2]),
                )
            })
            .collect();
        let mut start = vec![0u32; lines.nr + 1];
        for b in per_block {
            for (j, _) in &b.spans {
                start[*j as usize + 1] += 1;
            }
        }
        for j in 0..lines.nr {
            start[j + 1] += start[j];
        }
        let mut fill = start.clone();
        let mut spans = vec![Span::default(); start[lines.nr] as usize];
        for (b, &off) in per_block.iter().zip(&offset) {
            for &(j, sp) in &b.spans {
                spans[fill[j as usize] as usize] = Span {
                    t: sp.t + off,
                    ..sp
                };
                fill[j as usize] += 1;
            }
        }
        (AxialTriangles { tris, span }, RingBuckets { start, spans })
    }
}

/// Whether the triangle `q` contains the origin (on its boundary included).
fn contains_origin(q: &[DVec2; 3]) -> bool {
    let s = |a: DVec2, b: DVec2| (b - a).perp_dot(-a);
    let (s0, s1, s2) = (s(q[0], q[1]), s(q[1], q[2]), s(q[2], q[0]));
    (s0 >= 0.0 && s1 >= 0.0 && s2 >= 0.0) || (s0 <= 0.0 && s1 <= 0.0 && s2 <= 0.0)
}

/// The triangle's least distance from the origin (0 when it contains it).
fn tri_min_radius(q: &[DVec2; 3]) -> f64 {
    if contains_origin(q) {
        return 0.0;
    }
    (0..3)
        .map(|i| crate::geom::point_segment_distance(DVec2::ZERO, q[i], q[(i + 1) % 3]))
        .fold(f64::INFINITY, f64::min)
}

/// Sample lines: radius index j (a ring), angle index k. Every ring has the same angle
/// count, so the volume estimate is as steady near the axis as far out (an angle count
/// growing with the radius was tried: 1.2× faster, but its volume moved up to 7.5 %
/// under a turn of the scene against 5 %).
struct Lines {
    dr: f64,
    nr: usize,
    nphi: usize,
    /// The unit direction of every angle.
    dirs: Vec<DVec2>,
}

/// A line's offset from its ring's middle, in ring widths, and from its angle step's
/// middle, in steps: a tiny irrational offset keeps the lines off the exact angles and
/// radii of axis-aligned test geometry.
const R_OFFSET: f64 = 0.5 + 1.234_567e-6;
const PHI_OFFSET: f64 = 0.5 + 2.345_678e-6;
/// Slack, in ring widths or angle steps, of a triangle's cover of lines: above the
/// rounding of its radii and angles, far below the offsets above.
const COVER_SLACK: f64 = 1e-9;

impl Lines {
    fn new(r_max: f64, nr: usize, nphi: usize) -> Lines {
        let dphi = TAU / nphi as f64;
        Lines {
            dr: r_max.max(1e-9) / nr as f64,
            nr,
            nphi,
            dirs: (0..nphi)
                .map(|k| {
                    let (s, c) = ((k as f64 + PHI_OFFSET) * dphi).sin_cos();
                    DVec2::new(c, s)
                })
                .collect(),
        }
    }
    fn dphi(&self) -> f64 {
        TAU / self.nphi as f64
    }
    fn r(&self, j: usize) -> f64 {
        (j as f64 + R_OFFSET) * self.dr
    }
    fn point(&self, j: usize, k: usize) -> DVec2 {
        self.dirs[k] * self.r(j)
    }
    /// The angles whose lines lie between `lo` and `hi` (angle steps, `lo ≤ hi`, at
    /// most a turn apart), widened by [`ARC_SLACK`]: `(k_start, span)`, the run of `span`
    /// angles from `k_start` on (wrapping round), or `None` when there is none.
    fn angles_between(&self, lo: f64, hi: f64) -> Option<(usize, usize)> {
        // Angle k is (k + PHI_OFFSET)·dphi.
        let n = self.nphi as i64;
        let k0 = ceil_i64(lo - PHI_OFFSET - ARC_SLACK);
        let k1 = floor_i64(hi - PHI_OFFSET + ARC_SLACK).min(k0 + n - 1);
        (k1 >= k0).then(|| (k0.rem_euclid(n) as usize, (k1 - k0) as usize + 1))
    }
}

/// The lines a triangle covers: rings `j0..=j1`, and on each of them `span` angles from
/// `k_start` on (wrapping round).
#[derive(Clone, Copy, PartialEq, Debug)]
struct Cover {
    j0: usize,
    j1: usize,
    k_start: usize,
    span: usize,
}

/// The lines a triangle can contain: the rings whose radius lies within its radii, and
/// the angles within its angular extent (with [`COVER_SLACK`]). The cheap questions come
/// first (the angles, the greatest radius), the least radius ([`tri_min_radius`]) only for
/// a triangle they keep; the answer is the same in any order (but for a triangle whose
/// least radius underflows to 0 without its containing the axis, below 1e-150 mm, which
/// no longer gets every angle: it holds no line either way).
fn cover(q: &[DVec2; 3], lines: &Lines) -> Option<Cover> {
    let n = lines.nphi;
    let around = contains_origin(q);
    let (k_start, span) = match around {
        true => (0, n),
        false => {
            // The fast arctangent: a cover wider by its error only adds candidates, which
            // the exact line tests reject.
            let a0 = fast_atan2(q[0].y, q[0].x);
            let mut lo: f64 = 0.0;
            let mut hi: f64 = 0.0;
            for p in &q[1..] {
                let mut d = fast_atan2(p.y, p.x) - a0;
                while d > std::f64::consts::PI {
                    d -= TAU;
                }
                while d <= -std::f64::consts::PI {
                    d += TAU;
                }
                lo = lo.min(d);
                hi = hi.max(d);
            }
            lines.angles_between((a0 + lo) / lines.dphi(), (a0 + hi) / lines.dphi())?
        }
    };
    let r_max = q.iter().map(|p| p.length()).fold(0.0, f64::max);
    // Ring j has radius (j + R_OFFSET)·dr.
    let j1 = floor_i64(r_max / lines.dr - R_OFFSET + COVER_SLACK);
    if j1 < 0 {
        return None;
    }
    let r_min = if around { 0.0 } else { tri_min_radius(q) };
    PartialCover { j1, k_start, span }.with_least_radius(r_min, lines)
}

/// A vertex seen from the axis in units of the sample lines: its angle in angle steps
/// (`fast_atan2 / dphi`, in [−n/2, n/2]) and its distance from the axis in ring widths.
#[derive(Clone, Copy, Default)]
struct Polar {
    angle: f64,
    radius: f64,
}

impl Polar {
    /// The point `q` of the plane ⟂ axis (mm), seen in `lines`' units.
    fn of(q: DVec2, lines: &Lines) -> Polar {
        Polar {
            angle: fast_atan2(q.y, q.x) * (lines.nphi as f64 / TAU),
            radius: q.length() / lines.dr,
        }
    }
}

/// A triangle's cover without its first ring: the angles and the last ring, from its
/// corners' [`Polar`]s alone.
#[derive(Clone, Copy, PartialEq, Debug)]
struct PartialCover {
    j1: i64,
    k_start: usize,
    span: usize,
}

impl PartialCover {
    /// The cover, given the triangle's least distance from the axis (mm).
    fn with_least_radius(self, r_min: f64, lines: &Lines) -> Option<Cover> {
        let j0 = ceil_i64(r_min / lines.dr - R_OFFSET - COVER_SLACK).max(0) as usize;
        let j1 = (self.j1 as usize).min(lines.nr - 1);
        if j0 >= lines.nr || j0 > j1 {
            return None;
        }
        let (k_start, span) = match r_min == 0.0 {
            true => (0, lines.nphi),
            false => (self.k_start, self.span),
        };
        Some(Cover {
            j0,
            j1,
            k_start,
            span,
        })
    }
}

/// [`cover`] from the corners' angles and radii, as far as they tell it: `Some(None)`
/// when the triangle covers no line, `Some(Some(_))` its angles and last ring, `None` when
/// a corner's angle alone cannot say: a corner on the axis (its angle is made up) or an
/// edge seen from the axis under a quarter turn or more, which a triangle around the axis
/// has. The angles are the same fast arctangent's as [`cover`]'s, so the answer is
/// [`cover`]'s up to the rounding of a division, far inside the slacks. (A NaN corner
/// passes the quarter-turn test and gets [`cover`]'s answer for it too.)
fn quick_cover(p: &[Polar; 3], lines: &Lines) -> Option<Option<PartialCover>> {
    let n = lines.nphi as f64;
    let wrap = |mut d: f64| {
        while d > 0.5 * n {
            d -= n;
        }
        while d <= -0.5 * n {
            d += n;
        }
        d
    };
    let r_max = p[0].radius.max(p[1].radius).max(p[2].radius);
    // Ring j has radius (j + R_OFFSET)·dr.
    let j1 = floor_i64(r_max - R_OFFSET + COVER_SLACK);
    if j1 < 0 {
        return Some(None);
    }
    if p.iter().any(|c| c.radius == 0.0) {
        return None;
    }
    let (d1, d2) = (wrap(p[1].angle - p[0].angle), wrap(p[2].angle - p[0].angle));
    // A triangle around the axis sees its edges under a whole turn, so one of them under
    // a third of a turn at least: edges all under a quarter turn keep the axis outside.
    let quarter = 0.25 * n;
    if d1.abs() >= quarter || d2.abs() >= quarter || wrap(d2 - d1).abs() >= quarter {
        return None;
    }
    let (lo, hi) = (d1.min(d2).min(0.0), d1.max(d2).max(0.0));
    Some(
        lines
            .angles_between(p[0].angle + lo, p[0].angle + hi)
            .map(|(k_start, span)| PartialCover { j1, k_start, span }),
    )
}

/// `x.floor()` as an integer, saturating (NaN gives 0), without the library call that
/// `f64::floor` is on the baseline x86-64 target.
fn floor_i64(x: f64) -> i64 {
    let i = x as i64;
    if (i as f64) > x {
        i.saturating_sub(1)
    } else {
        i
    }
}

/// `x.ceil()` as an integer, saturating (NaN gives 0), see [`floor_i64`].
fn ceil_i64(x: f64) -> i64 {
    let i = x as i64;
    if (i as f64) < x {
        i.saturating_add(1)
    } else {
        i
    }
}

/// A triangle whose (r, φ) box covers more lines than this is rasterized exactly, ring by
/// ring: the cost of the circle–triangle arcs then pays for itself in line tests saved.
const EXACT_COVER_LINES: usize = 32;

/// On which lines of each ring a triangle can lie: for triangle `t`, the angles
/// `k_start..k_start + span` (wrapping round) of ring `j`. Stored by ring (compressed
/// rows: ring `j` owns `spans[start[j]..start[j + 1]]`); [`RingBuckets::ring`] sorts a
/// ring's triangles into its angles when that ring is worked on, so the bucketing runs
/// ring by ring on every core and stays in cache.
struct RingBuckets {
    start: Vec<u32>,
    spans: Vec<Span>,
}

/// Triangle `t` may contain the lines `k_start..k_start + span` (wrapping) of one ring.
#[derive(Clone, Copy, Default)]
struct Span {
    t: u32,
    k_start: u16,
    span: u16,
}

impl RingBuckets {
    /// Ring `j`'s triangles by angle index: the triangles that may contain line (j, k),
    /// as compressed rows (angle `k` owns `ids[start[k]..start[k + 1]]`).
    fn ring(&self, j: usize, n: usize) -> (Vec<u32>, Vec<u32>) {
        let here = &self.spans[self.start[j] as usize..self.start[j + 1] as usize];
        // A span (at most `n` angles) is one run of angles, or two where it wraps round.
        let runs = |sp: &Span| {
            let (a, end) = (sp.k_start as usize, sp.k_start as usize + sp.span as usize);
            match end <= n {
                true => [a..end, 0..0],
                false => [a..n, 0..end - n],
            }
        };
        // The count per angle from each run's two ends (a difference array), not from
        // every angle of every run.
        let mut diff = vec![0i32; n + 1];
        for sp in here {
            for r in runs(sp) {
                if !r.is_empty() {
                    diff[r.start] += 1;
                    diff[r.end] -= 1;
                }
            }
        }
        let mut start = vec![0u32; n + 1];
        let mut live = 0i32;
        for k in 0..n {
            live += diff[k];
            start[k + 1] = start[k] + live as u32;
        }
        let mut fill = start.clone();
        let mut ids = vec![0u32; start[n] as usize];
        for sp in here {
            for r in runs(sp) {
                for k in r {
                    ids[fill[k] as usize] = sp.t;
                    fill[k] += 1;
                }
            }
        }
        (start, ids)
    }
}

/// Appends triangle `t`'s spans, one or more per ring, to `out`: its (r, φ) box on every
/// ring it spans, or, when that box covers more than [`EXACT_COVER_LINES`] lines, the
/// angles of each ring's circle inside the triangle ([`circle_arcs`]). `c` is the
/// triangle's [`cover`].
fn spans_of(tri: &AxTri, c: &Cover, t: u32, lines: &Lines, out: &mut Vec<(u32, Span)>) {
    let push = |out: &mut Vec<(u32, Span)>, j: usize, k_start: usize, span: usize| {
        out.push((
            j as u32,
            Span {
                t,
                k_start: k_start as u16,
                span: span as u16,
            },
        ));
    };
    if (c.j1 - c.j0 + 1) * c.span <= EXACT_COVER_LINES {
        for j in c.j0..=c.j1 {
            push(out, j, c.k_start, c.span);
        }
        return;
    }
    let mut arcs = Vec::new();
    for j in c.j0..=c.j1 {
        circle_arcs(&tri.q, tri.inv_area, lines.r(j), &mut arcs);
        for &(a, b) in &arcs {
            // b ≥ a, b − a ≤ 2π.
            if let Some((k_start, span)) = lines.angles_between(a / lines.dphi(), b / lines.dphi())
            {
                push(out, j, k_start, span);
            }
        }
    }
}

/// Slack of an exactly rasterized triangle's arcs, in angle steps: above the error of
/// [`fast_atan2`] (at most [`FAST_ATAN2_ERR`]) and the rounding of the circle–edge crossings
/// for the 4 to 4096 angles a ring may have (an angle step of at least 1.5e-3 rad).
const ARC_SLACK: f64 = 2.0 * FAST_ATAN2_ERR / 1.5e-3;

/// The angles `[a, b]` (rad, `a ≤ b ≤ a + 2π`) at which the circle of radius `r` about the
/// origin lies inside the triangle `q` (`inv_area` the reciprocal of its signed doubled
/// area, non-zero), written to `out`. Every crossing of the circle with an edge is an
/// entry or an exit (by the circle's direction against the edge's inward side); each arc
/// runs from an entry to the next exit. A circle crossing no edge is inside the triangle
/// whole or not at all. Near-tangent crossings count (the slack in the discriminant), so
/// rounding can only widen the arcs, never lose one.
fn circle_arcs(q: &[DVec2; 3], inv_area: f64, r: f64, out: &mut Vec<(f64, f64)>) {
    out.clear();
    let ccw = inv_area > 0.0;
    let mut events: [(f64, bool); 6] = [(0.0, false); 6];
    let mut n = 0;
    for e in 0..3 {
        let (a, b) = (q[e], q[(e + 1) % 3]);
        let d = b - a;
        let dd = d.length_squared();
        let ad = a.dot(d);
        let c = a.length_squared() - r * r;
        let disc = ad * ad - dd * c;
        if disc < -1e-12 * dd * r * r {
            continue;
        }
        let root = disc.max(0.0).sqrt();
        for t in [(-ad - root) / dd, (-ad + root) / dd] {
            if !(-1e-9..=1.0 + 1e-9).contains(&t) {
                continue;
            }
            let x = a + d * t;
            // The circle runs counter-clockwise along (−y, x); it enters the triangle's
            // side of this edge when that points inward (left of d for a CCW triangle).
            let inward = d.perp_dot(DVec2::new(-x.y, x.x)) > 0.0;
            events[n] = (fast_atan2(x.y, x.x), inward == ccw);
            n += 1;
        }
    }
    if n == 0 {
        // All inside or all outside: test one point of the circle.
        let p = DVec2::new(r, 0.0);
        let w0 = (q[1] - p).perp_dot(q[2] - p) * inv_area;
        let w1 = (q[2] - p).perp_dot(q[0] - p) * inv_area;
        if w0 >= 0.0 && w1 >= 0.0 && 1.0 - w0 - w1 >= 0.0 {
            out.push((0.0, TAU));
        }
        return;
    }
    let ev = &mut events[..n];
    ev.sort_by(|x, y| x.0.total_cmp(&y.0));
    for i in 0..n {
        if !ev[i].1 {
            continue;
        }
        // The next exit after this entry, going round.
        let a = ev[i].0;
        let exit = (1..=n).map(|s| ev[(i + s) % n]).find(|e| !e.1);
        let Some((b, _)) = exit else {
            // Entries only (rounding at a corner): take the whole circle.
            out.clear();
            out.push((0.0, TAU));
            return;
        };
        let b = if b < a { b + TAU } else { b };
        out.push((a, b));
    }
}

/// The solid's intervals along line (j, k): sorted, disjoint `[a, b]` in axial height,
/// appended to `out`. `hits` is scratch space (reused across lines, as `out` may be: the
/// check makes no allocation per line).
fn line_intervals(
    tris: &AxialTriangles,
    ids: &[u32],
    p: DVec2,
    hits: &mut Vec<(f64, i32)>,
    out: &mut Vec<(f64, f64)>,
) {
    hits.clear();
    for &t in ids {
        let tri = &tris.tris[t as usize];
        let q = &tri.q;
        let w0 = (q[1] - p).perp_dot(q[2] - p) * tri.inv_area;
        let w1 = (q[2] - p).perp_dot(q[0] - p) * tri.inv_area;
        let w2 = 1.0 - w0 - w1;
        if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
            continue;
        }
        let h = &tri.h;
        let y = w0 * h[0] + w1 * h[1] + w2 * h[2];
        // Normal·axis > 0 ⇔ the projected (x, z) triangle is clockwise: the line leaves
        // the solid there going up.
        hits.push((y, if tri.inv_area < 0.0 { -1 } else { 1 }));
    }
    hits.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let mut wind = 0;
    let mut start = 0.0;
    for &(y, s) in hits.iter() {
        let before = wind;
        wind += s;
        if before <= 0 && wind > 0 {
            start = y;
        } else if before > 0 && wind <= 0 && y > start {
            out.push((start, y));
        }
    }
}

fn union_intervals(mut v: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut out: Vec<(f64, f64)> = Vec::new();
    for (a, b) in v {
        match out.last_mut() {
            Some(l) if a <= l.1 => l.1 = l.1.max(b),
            _ => out.push((a, b)),
        }
    }
    out
}

/// Per radius: the swept intervals (full revolution) and the collision segments
/// `(angle index, lo, hi, travel at first contact)`.
type RadiusResult = (Vec<(f64, f64)>, Vec<(usize, f64, f64, f64)>);

fn revolve(m1: &Mesh, m2: &Mesh, motion: &Motion, s: &CollisionSettings) -> Collision {
    RevolveScene::new(m1, m2, motion.origin_mm, motion.axis, s).sweep(motion)
}

/// The revolve check's geometry about one axis: both pieces seen in the axis frame and
/// sorted into the sample lines. It needs the axis (the section normal through O) but not
/// the motion's pitch or travel, so a caller that is still sizing the connector can make
/// it meanwhile ([`crate::pipeline::preview_cut_at`] does) and then
/// [`RevolveScene::check`] the motion the sizing gives.
pub struct RevolveScene {
    axes: DMat3,
    origin_mm: DVec3,
    axis: DVec3,
    t1: AxialTriangles,
    t2: AxialTriangles,
    lines: Lines,
    b1: RingBuckets,
    b2: RingBuckets,
    r_max: f64,
    h_lo: f64,
    h_hi: f64,
}

impl RevolveScene {
    /// The scene of screwing `m1` out of `m2` (the split pieces, closed) about the axis
    /// through `origin_mm` along `axis` (need not be unit), at the lines of `s`.
    pub fn new(
        m1: &Mesh,
        m2: &Mesh,
        origin_mm: DVec3,
        axis: DVec3,
        s: &CollisionSettings,
    ) -> RevolveScene {
        let axis = axis.normalize();
        let axes = section_axes(axis);
        let o = origin_mm;
        let inv = axes.transpose();
        let l1 = axial_vertices(m1, &inv, o);
        let (r_max, h_lo, h_hi) = reach(m1, &l1);
        let lines = Lines::new(r_max, s.radii.max(1), s.angles.max(4));
        // All of M2 within reach: a line's intervals need every crossing, even far ones.
        let ((t1, b1), (t2, b2)) = rayon::join(
            || gather(m1, &l1, &lines),
            || gather(m2, &axial_vertices(m2, &inv, o), &lines),
        );
        RevolveScene {
            axes,
            origin_mm,
            axis,
            t1,
            t2,
            lines,
            b1,
            b2,
            r_max,
            h_lo,
            h_hi,
        }
    }

    /// The revolve check of `motion`, whose axis and origin must be the scene's (to
    /// 1e-12); errors otherwise. The verdict is [`check_with`]'s for the same pieces,
    /// motion and settings.
    pub fn check(&self, motion: &Motion) -> Result<Collision> {
        let same_axis = (motion.axis - self.axis).length() <= 1e-12
            && (motion.origin_mm - self.origin_mm).length()
                <= 1e-12 * (1.0 + self.origin_mm.length());
        if !same_axis {
            return Err(Error::Section(
                "internal: the screwing motion is about another axis than its revolve scene; make the scene for this axis".into(),
            ));
        }
        let t = std::time::Instant::now();
        Ok(finish(self.sweep(motion), motion, t))
    }

    fn sweep(&self, motion: &Motion) -> Collision {
        let (axes, r_max, h_lo, h_hi) = (self.axes, self.r_max, self.h_lo, self.h_hi);
        let (t1, t2, lines, b1, b2) = (&self.t1, &self.t2, &self.lines, &self.b1, &self.b2);
        let o = self.origin_mm;
        let travel = motion.travel_mm;
        let turns = motion.turns();
        let eps = SAMPLE_REL * (r_max + (h_hi - h_lo) + travel).max(1.0);
        let rotates = motion.rotates;
        let pitch = motion.pitch_mm;
        let sgn: i64 = match motion.handedness {
            Handedness::Right => 1,
            Handedness::Left => -1,
        };
        // Per radius: swept intervals (rotating) and the collision segments of every line.
        let per_radius: Vec<RadiusResult> = (0..lines.nr)
            .into_par_iter()
            .map(|j| {
                let nphi = lines.nphi;
                let mut scratch = Vec::new();
                let (s1, r1) = b1.ring(j, nphi);
                // M1's intervals on every line of the ring, in one list: line k's are
                // `m1_all[m1_start[k]..m1_start[k + 1]]`.
                let mut m1_all: Vec<(f64, f64)> = Vec::new();
                let mut m1_start: Vec<usize> = Vec::with_capacity(nphi + 1);
                m1_start.push(0);
                for k in 0..nphi {
                    let ids = &r1[s1[k] as usize..s1[k + 1] as usize];
                    line_intervals(t1, ids, lines.point(j, k), &mut scratch, &mut m1_all);
                    m1_start.push(m1_all.len());
                }
                let m1_line = |k: usize| &m1_all[m1_start[k]..m1_start[k + 1]];
                let stretch = |v: &[(f64, f64)]| -> Vec<(f64, f64)> {
                    union_intervals(v.iter().map(|&(a, b)| (a, b + travel)).collect())
                };
                let all = union_intervals(m1_all.clone());
                let swept_all = stretch(&all);
                let mut hits = Vec::new();
                if swept_all.is_empty() {
                    // Nothing of M1 passes this ring: nothing to meet.
                    return (swept_all, hits);
                }
                let band = (swept_all[0].0, swept_all[swept_all.len() - 1].1);
                let (s2, r2) = b2.ring(j, nphi);
                let mut w = Vec::new();
                for k in 0..nphi {
                    let ids = &r2[s2[k] as usize..s2[k + 1] as usize];
                    // An interval of M2 meets the sweep only if it ends above the sweep's
                    // bottom and starts below its top: some crossing above, some below.
                    let span = |t: &u32| t2.span[*t as usize];
                    let above = || ids.iter().any(|t| span(t).1 > band.0 + eps);
                    let below = || ids.iter().any(|t| span(t).0 < band.1 - eps);
                    if !(above() && below()) {
                        continue;
                    }
                    w.clear();
                    line_intervals(t2, ids, lines.point(j, k), &mut scratch, &mut w);
                    // Filter: the full revolution (a superset of the sweep) at this radius.
                    let filter = if rotates {
                        &swept_all
                    } else {
                        &stretch(m1_line(k))
                    };
                    let candidate = w
                        .iter()
                        .any(|&(a, b)| filter.iter().any(|&(c, d)| b.min(d) - a.max(c) > eps));
                    if !candidate {
                        continue;
                    }
                    let mut covered: Vec<(f64, f64)> = Vec::new();
                    let mut contact = f64::INFINITY;
                    let mut meet = |lo: f64, hi: f64, s_at: f64| {
                        if hi - lo > eps {
                            covered.push((lo, hi));
                            contact = contact.min(s_at);
                        }
                    };
                    for &(a, b) in &w {
                        if !rotates {
                            // A pulled dowel touches when its top reaches the interval.
                            for &(c, d) in m1_line(k) {
                                meet(a.max(c), b.min(d + travel), (a - d).max(0.0));
                            }
                            continue;
                        }
                        // Exact (to the sampling): M1's line k2 passes angle k after turning
                        // Δ and then every full turn, its intervals laid up by the travel
                        // s0 = s_Δ + m·pitch then. Only the passes that can meet [a, b] are
                        // visited: from the last one below it, while the interval's bottom
                        // stays under b.
                        for k2 in 0..nphi {
                            let base = m1_line(k2);
                            let steps = (sgn * (k2 as i64 - k as i64)).rem_euclid(nphi as i64);
                            let s_delta = steps as f64 / nphi as f64 * pitch;
                            for &(c, d) in base {
                                let mut m = if pitch > 0.0 {
                                    ((a - d - s_delta) / pitch).floor().max(0.0)
                                } else {
                                    0.0
                                };
                                loop {
                                    let s0 = s_delta + m * pitch;
                                    if s0 > travel + eps || c + s0 >= b - eps {
                                        break;
                                    }
                                    meet(a.max(c + s0), b.min(d + s0), s0);
                                    if pitch <= 0.0 {
                                        break;
                                    }
                                    m += 1.0;
                                }
                            }
                        }
                    }
                    for (lo, hi) in union_intervals(covered) {
                        hits.push((k, lo, hi, contact));
                    }
                }
                (swept_all, hits)
            })
            .collect();
        let mut volume = 0.0;
        let mut points = Vec::new();
        let mut first: Option<f64> = None;
        for (j, (_, hits)) in per_radius.iter().enumerate() {
            let area = lines.r(j) * lines.dr * lines.dphi();
            for &(k, lo, hi, sc) in hits {
                volume += (hi - lo) * area;
                first = Some(first.map_or(sc, |f: f64| f.min(sc)));
                let p2 = lines.point(j, k);
                points.push(o + axes * DVec3::new(p2.x, 0.5 * (lo + hi), p2.y));
            }
        }
        // S for display: the outer radius of the swept set per height, revolved.
        let swept = envelope_mesh(&per_radius, lines, &axes, o);
        Collision {
            report: CollisionReport {
                collides: volume > 0.0,
                volume_mm3: volume,
                method: CollisionMethod::Revolve,
                points_mm: points,
                first_contact_mm: first,
                nearest_axis_mm: None,
                farthest_axis_mm: None,
                turns,
                ms: 0.0,
            },
            meshes: swept.map(|swept| CollisionMeshes {
                swept: KeyedMesh::new(swept),
                region: None,
            }),
        }
    }
}

/// At most [`MAX_POINTS`] of `points`, evenly spread through the list.
fn thin(points: Vec<DVec3>) -> Vec<DVec3> {
    if points.len() <= MAX_POINTS {
        return points;
    }
    let step = points.len().div_ceil(MAX_POINTS);
    points.into_iter().step_by(step).collect()
}

/// A surface of revolution through the outermost swept radius at each sampled height.
fn envelope_mesh(
    per_radius: &[RadiusResult],
    lines: &Lines,
    axes: &DMat3,
    o: DVec3,
) -> Option<Mesh> {
    let swept = |j: usize| &per_radius[j].0;
    let (lo, hi) = per_radius
        .iter()
        .flat_map(|p| &p.0)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), iv| {
            (a.min(iv.0), b.max(iv.1))
        });
    if lo >= hi {
        return None;
    }
    const ROWS: usize = 48;
    const SEG: usize = 48;
    let dh = (hi - lo) / ROWS as f64;
    let radius_at = |h: f64| -> f64 {
        (0..lines.nr)
            .rev()
            .find(|&j| swept(j).iter().any(|iv| iv.0 <= h && h <= iv.1))
            .map_or(0.0, |j| lines.r(j) + 0.5 * lines.dr)
    };
    let mut positions = Vec::new();
    let mut triangles = Vec::new();
    for row in 0..=ROWS {
        let h = lo + dh * row as f64;
        let r = radius_at(h.clamp(lo + 1e-9, hi - 1e-9)).max(1e-3);
        for s in 0..SEG {
            let a = TAU * s as f64 / SEG as f64;
            positions.push(o + *axes * DVec3::new(r * a.cos(), h, r * a.sin()));
        }
    }
    let bottom = positions.len() as u32;
    positions.push(o + *axes * DVec3::new(0.0, lo, 0.0));
    let top = positions.len() as u32;
    positions.push(o + *axes * DVec3::new(0.0, hi, 0.0));
    let id = |row: usize, s: usize| (row * SEG + s % SEG) as u32;
    for row in 0..ROWS {
        for s in 0..SEG {
            let (a, b, c, d) = (
                id(row, s),
                id(row, s + 1),
                id(row + 1, s + 1),
                id(row + 1, s),
            );
            triangles.push([a, c, b]);
            triangles.push([a, d, c]);
        }
    }
    for s in 0..SEG {
        triangles.push([bottom, id(0, s), id(0, s + 1)]);
        triangles.push([top, id(ROWS, s + 1), id(ROWS, s)]);
    }
    Some(Mesh::new(positions, triangles))
}

// ---------------------------------------------------------------------------------------
// The paper's swept volume.

fn swept(
    m1: &Mesh,
    m2: &Mesh,
    motion: &Motion,
    s: &CollisionSettings,
    engine: &dyn BooleanEngine,
) -> Result<Collision> {
    let axes = section_axes(motion.axis);
    let o = motion.origin_mm;
    let inv = axes.transpose();
    let local: Vec<DVec3> = m1.positions.iter().map(|p| inv * (*p - o)).collect();
    let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
    for p in &local {
        lo = lo.min(*p);
        hi = hi.max(*p);
    }
    let r_max = local
        .iter()
        .map(|p| DVec2::new(p.x, p.z).length())
        .fold(0.0, f64::max);
    let travel = motion.travel_mm;
    // S's box in the axis frame: the cylinder M1 sweeps.
    let s_lo = DVec3::new(-r_max, lo.y, -r_max);
    let s_hi = DVec3::new(r_max, hi.y + travel, r_max);
    let h = (s_hi - s_lo).max_element() / s.swept_resolution.max(8) as f64;
    let pad = 2.0 * h;
    let band = 3.0 * h;
    let sdf = SignedDistance::new(m1);
    // M1's field, in the same frame, over M1's own box.
    let g1 = grid_over(o, axes, lo - DVec3::splat(pad), hi + DVec3::splat(pad), h);
    let v1 = sample_grid(&sdf, &g1, band);
    let d1 = |p: DVec3| trilinear(&g1, &v1, band, p);
    let gs = grid_over(
        o,
        axes,
        s_lo - DVec3::splat(pad),
        s_hi + DVec3::splat(pad),
        h,
    );
    let field = if motion.rotates {
        helical_min(&d1, &gs, motion, (lo.y, hi.y), r_max + pad, h, band)
    } else {
        straight_min(&d1, &gs, travel, band)
    };
    let s_mesh = marching_tetrahedra(&gs, &field, 0.0);
    if s_mesh.is_empty() {
        return Err(Error::Section(
            "the swept volume came out empty; the cut-off piece is smaller than a voxel".into(),
        ));
    }
    let i_raw = engine.apply(&s_mesh, m2, BoolOp::Intersection)?;
    // Leave out the contact across the cut face: I within ¾ voxel of the plane, over the
    // cut face (M1's vertices on the plane give its reach). The cap is flat, so the field
    // is linear there and S's bottom is accurate to far less; only the rim is rounded by
    // interpolation.
    let on_plane = SAMPLE_REL * (s_hi - s_lo).max_element().max(1.0);
    let face_reach = local
        .iter()
        .filter(|p| p.y.abs() <= on_plane)
        .map(|p| DVec2::new(p.x, p.z).length())
        .fold(0.0, f64::max);
    let mut slab = crate::thread::cylinder(face_reach + pad, -0.75 * h, 0.75 * h, 0.0, 96);
    // The cylinder runs along its z; the frame's axis is its y (a rotation, det +1).
    slab.transform(axes * DMat3::from_cols(DVec3::X, -DVec3::Z, DVec3::Y), o);
    let region = if i_raw.is_empty() {
        i_raw
    } else {
        engine.apply(&i_raw, &slab, BoolOp::Difference)?
    };
    let volume = region.signed_volume().max(0.0);
    let collides = volume > MIN_COLLISION_VOXELS * h * h * h;
    let points = if collides {
        region.positions.clone()
    } else {
        Vec::new()
    };
    Ok(Collision {
        report: CollisionReport {
            collides,
            volume_mm3: if collides { volume } else { 0.0 },
            method: CollisionMethod::Swept,
            points_mm: points,
            first_contact_mm: None,
            nearest_axis_mm: None,
            farthest_axis_mm: None,
            turns: motion.turns(),
            ms: 0.0,
        },
        meshes: Some(CollisionMeshes {
            swept: KeyedMesh::new(s_mesh),
            region: collides.then(|| KeyedMesh::new(region)),
        }),
    })
}

/// Sliding-window minimum: `out[i] = min(v[i..=i + w])` (clamped to the end), by a
/// monotonic deque in O(n).
fn window_min(v: &[f64], w: usize, out: &mut [f64]) {
    let mut dq: std::collections::VecDeque<usize> = std::collections::VecDeque::new();
    let n = v.len();
    let mut next = 0;
    for i in 0..out.len().min(n) {
        let end = (i + w).min(n - 1);
        while next <= end {
            while dq.back().is_some_and(|&b| v[b] >= v[next]) {
                dq.pop_back();
            }
            dq.push_back(next);
            next += 1;
        }
        while dq.front().is_some_and(|&f| f < i) {
            dq.pop_front();
        }
        out[i] = dq.front().map_or(f64::INFINITY, |&f| v[f]);
    }
}

/// A dowel pulled out by `travel`: d_S(x) = min over t ∈ [0, travel] of d(x − t·axis),
/// a sliding minimum down each grid column.
fn straight_min(d1: &dyn Fn(DVec3) -> f64, gs: &GridFrame, travel: f64, band: f64) -> Vec<f64> {
    let [nx, ny, nz] = gs.corners;
    let w = (travel / gs.h_mm).ceil() as usize;
    let mut field = vec![band; gs.len()];
    for k in 0..nz {
        for i in 0..nx {
            // Column bottom-up, reversed so the window looks down.
            let col: Vec<f64> = (0..ny).rev().map(|j| d1(gs.local(i, j, k))).collect();
            let mut out = vec![band; ny];
            window_min(&col, w, &mut out);
            for (r, j) in (0..ny).rev().enumerate() {
                field[gs.index(i, j, k)] = out[r].min(band);
            }
        }
    }
    field
}

/// A screw motion: d_S(x) = min over θ ∈ [0, Θ] of d(f_θ⁻¹ x). The motion's helices are
/// straight lines on a sheared cylindrical grid (radius r_i, angle ψ_k = ±kΔψ, height
/// H0 + lΔh − kP/N with Δh = P/q), where the pre-image of sample (k, l) at θ = mΔψ is
/// sample (k + m, l), and one turn later the same angle q rows lower. So each sample's
/// minimum over the motion is a sliding-window minimum along a line: O(samples), where
/// sampling θ point by point costs O(samples × steps).
fn helical_min(
    d1: &(dyn Fn(DVec3) -> f64 + Sync),
    gs: &GridFrame,
    motion: &Motion,
    (y_lo, y_hi): (f64, f64),
    r_reach: f64,
    h: f64,
    band: f64,
) -> Vec<f64> {
    let p = motion.pitch_mm;
    let sgn = match motion.handedness {
        Handedness::Right => 1.0,
        Handedness::Left => -1.0,
    };
    let nr = (r_reach / h).ceil() as usize + 2;
    let nphi = ((TAU * r_reach / h).ceil() as usize).max(16);
    let dpsi = TAU / nphi as f64;
    let q = (p / h).ceil().max(1.0) as usize;
    let dh = p / q as f64;
    let shear = p / nphi as f64;
    let m_steps = (motion.turns() * nphi as f64).ceil() as usize;
    // Heights covered: M1's range and the travel, with a turn of margin for the shear.
    let h0 = y_lo - 2.0 * h - p;
    let nl = ((y_hi + motion.travel_mm + 2.0 * h + p - h0) / dh).ceil() as usize + 2;
    let psi = |k: usize| sgn * k as f64 * dpsi;
    let height = |k: usize, l: i64| h0 + l as f64 * dh - k as f64 * shear;
    let at = |i: usize, k: usize, l: i64| {
        let r = i as f64 * h;
        let (sn, cs) = psi(k).sin_cos();
        d1(DVec3::new(r * cs, height(k, l), r * sn))
    };
    // D on the sheared grid, then its minimum along the helices, per radius.
    let result: Vec<Vec<f64>> = (0..nr)
        .into_par_iter()
        .map(|i| {
            let mut e = vec![band; nphi * nl];
            for l in 0..nl {
                for k in 0..nphi {
                    e[l * nphi + k] = at(i, k, l as i64);
                }
            }
            let get = |n: usize, l: i64| -> f64 {
                let (k, w) = (n % nphi, n / nphi);
                let ll = l - (w * q) as i64;
                if ll < 0 || ll >= nl as i64 {
                    at(i, k, ll)
                } else {
                    e[ll as usize * nphi + k]
                }
            };
            let mut out = vec![band; nphi * nl];
            let mut line = vec![0.0; nphi + m_steps];
            let mut mins = vec![0.0; nphi];
            for l in 0..nl {
                for (n, v) in line.iter_mut().enumerate() {
                    *v = get(n, l as i64);
                }
                window_min(&line, m_steps, &mut mins);
                out[l * nphi..(l + 1) * nphi].copy_from_slice(&mins);
            }
            out
        })
        .collect();
    // Back to the Cartesian grid by trilinear interpolation in (r, k, l).
    let [nx, ny, _] = gs.corners;
    let mut field = vec![band; gs.len()];
    field.par_chunks_mut(nx).enumerate().for_each(|(row, out)| {
        let (j, k) = (row % ny, row / ny);
        for (i, v) in out.iter_mut().enumerate() {
            let x = gs.local(i, j, k);
            let r = DVec2::new(x.x, x.z).length();
            let fi = r / h;
            if fi >= (nr - 1) as f64 {
                continue;
            }
            let mut ang = (sgn * x.z.atan2(x.x)).rem_euclid(TAU);
            if !ang.is_finite() {
                ang = 0.0;
            }
            let fk = ang / dpsi;
            let i0 = fi.floor() as usize;
            let k0 = (fk.floor() as usize).min(nphi - 1);
            let (ti, tk) = (fi - i0 as f64, fk - k0 as f64);
            let sample = |ii: usize, kk: usize| -> f64 {
                // kk may be nphi: the same angle as 0, one turn on (q rows lower).
                let (kw, turn) = if kk >= nphi {
                    (kk - nphi, q as f64)
                } else {
                    (kk, 0.0)
                };
                let fl = (x.y - h0 + kk as f64 * shear) / dh - turn;
                let l0 = fl.floor();
                let tl = fl - l0;
                let g = |l: f64| -> f64 {
                    if l < 0.0 || l >= nl as f64 {
                        band
                    } else {
                        result[ii][l as usize * nphi + kw]
                    }
                };
                g(l0) * (1.0 - tl) + g(l0 + 1.0) * tl
            };
            let a = sample(i0, k0) * (1.0 - tk) + sample(i0, k0 + 1) * tk;
            let b = sample(i0 + 1, k0) * (1.0 - tk) + sample(i0 + 1, k0 + 1) * tk;
            *v = (a * (1.0 - ti) + b * ti).min(band);
        }
    });
    field
}

fn grid_over(o: DVec3, axes: DMat3, lo: DVec3, hi: DVec3, h: f64) -> GridFrame {
    let n = ((hi - lo) / h).ceil();
    GridFrame {
        origin_mm: o,
        axes,
        min_local_mm: lo,
        h_mm: h,
        corners: [n.x as usize + 1, n.y as usize + 1, n.z as usize + 1],
    }
}

/// M1's signed distance at local point `p`: trilinear in the sampled grid, `band` (the
/// clamp) outside it.
fn trilinear(g: &GridFrame, v: &[f64], band: f64, p: DVec3) -> f64 {
    let q = (p - g.min_local_mm) / g.h_mm;
    let [nx, ny, nz] = g.corners;
    if q.x < 0.0
        || q.y < 0.0
        || q.z < 0.0
        || q.x >= (nx - 1) as f64
        || q.y >= (ny - 1) as f64
        || q.z >= (nz - 1) as f64
    {
        return band;
    }
    let (i, j, k) = (q.x as usize, q.y as usize, q.z as usize);
    let f = q - DVec3::new(i as f64, j as f64, k as f64);
    let at = |a: usize, b: usize, c: usize| v[g.index(i + a, j + b, k + c)];
    let lerp = |a: f64, b: f64, t: f64| a + (b - a) * t;
    let x00 = lerp(at(0, 0, 0), at(1, 0, 0), f.x);
    let x10 = lerp(at(0, 1, 0), at(1, 1, 0), f.x);
    let x01 = lerp(at(0, 0, 1), at(1, 0, 1), f.x);
    let x11 = lerp(at(0, 1, 1), at(1, 1, 1), f.x);
    lerp(lerp(x00, x10, f.y), lerp(x01, x11, f.y), f.z)
}

/// The `iso` level set of `values` on `grid` as a closed, oriented triangle mesh
/// (outward = toward larger values), by marching tetrahedra on the Freudenthal split of
/// each cube (every cube split the same way, so faces match and the surface is
/// watertight). Corners on the grid's border must be above `iso` for a closed surface.
pub fn marching_tetrahedra(grid: &GridFrame, values: &[f64], iso: f64) -> Mesh {
    const TETS: [[usize; 4]; 6] = [
        [0, 1, 3, 7],
        [0, 1, 5, 7],
        [0, 2, 3, 7],
        [0, 2, 6, 7],
        [0, 4, 5, 7],
        [0, 4, 6, 7],
    ];
    let [nx, ny, nz] = grid.corners;
    let tiny = SAMPLE_REL * grid.h_mm;
    let val = |n: usize| {
        let v = values[n] - iso;
        if v.abs() < tiny {
            tiny
        } else {
            v
        }
    };
    let mut index: std::collections::HashMap<(usize, usize), u32> = Default::default();
    let mut positions: Vec<DVec3> = Vec::new();
    let mut triangles: Vec<[u32; 3]> = Vec::new();
    for k in 0..nz.saturating_sub(1) {
        for j in 0..ny.saturating_sub(1) {
            for i in 0..nx.saturating_sub(1) {
                let ids: [usize; 8] = std::array::from_fn(|c| {
                    grid.index(i + (c & 1), j + ((c >> 1) & 1), k + ((c >> 2) & 1))
                });
                let vs = ids.map(val);
                if vs.iter().all(|v| *v > 0.0) || vs.iter().all(|v| *v < 0.0) {
                    continue;
                }
                let ps: [DVec3; 8] = std::array::from_fn(|c| {
                    grid.world(i + (c & 1), j + ((c >> 1) & 1), k + ((c >> 2) & 1))
                });
                for tet in TETS {
                    let inside: Vec<usize> = tet.iter().copied().filter(|&c| vs[c] < 0.0).collect();
                    let outside: Vec<usize> =
                        tet.iter().copied().filter(|&c| vs[c] >= 0.0).collect();
                    if inside.is_empty() || outside.is_empty() {
                        continue;
                    }
                    let mut e = |a: usize, b: usize| {
                        let key = (ids[a].min(ids[b]), ids[a].max(ids[b]));
                        *index.entry(key).or_insert_with(|| {
                            let t = vs[a] / (vs[a] - vs[b]);
                            positions.push(ps[a] + (ps[b] - ps[a]) * t);
                            (positions.len() - 1) as u32
                        })
                    };
                    let polys: Vec<[u32; 3]> = match inside.len() {
                        1 => {
                            let a = inside[0];
                            vec![[e(a, outside[0]), e(a, outside[1]), e(a, outside[2])]]
                        }
                        3 => {
                            let b = outside[0];
                            vec![[e(inside[0], b), e(inside[1], b), e(inside[2], b)]]
                        }
                        _ => {
                            let (a, b) = (inside[0], inside[1]);
                            let (c, d) = (outside[0], outside[1]);
                            let q = [e(a, c), e(a, d), e(b, d), e(b, c)];
                            vec![[q[0], q[1], q[2]], [q[0], q[2], q[3]]]
                        }
                    };
                    let cin = inside.iter().map(|&c| ps[c]).sum::<DVec3>() / inside.len() as f64;
                    let cout = outside.iter().map(|&c| ps[c]).sum::<DVec3>() / outside.len() as f64;
                    let out_dir = cout - cin;
                    for mut t in polys {
                        if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
                            continue;
                        }
                        let [a, b, c] = t.map(|v| positions[v as usize]);
                        if (b - a).cross(c - a).dot(out_dir) < 0.0 {
                            t.swap(1, 2);
                        }
                        triangles.push(t);
                    }
                }
            }
        }
    }
    Mesh::new(positions, triangles)
}

impl CollisionMethod {
    /// The check in words (`revolve`, `swept-volume`, `no`), as in "revolve check".
    pub fn adjective(self) -> &'static str {
        match self {
            CollisionMethod::Revolve => "revolve",
            CollisionMethod::Swept => "swept-volume",
            CollisionMethod::Off => "no",
        }
    }
}

/// The screwing verdict in words — the one wording the CLI, the editor and the VR panel
/// show: `screws out freely (12.0 turns, revolve check)` or `the piece hits the rest while
/// screwed out (123.4 mm³, first contact after 3.2 mm, revolve check)`.
impl std::fmt::Display for CollisionReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.collides {
            write!(
                f,
                "the piece hits the rest while screwed out ({:.1} mm³",
                self.volume_mm3
            )?;
            if let Some(d) = self.first_contact_mm {
                write!(f, ", first contact after {d:.1} mm")?;
            }
            write!(f, ", {} check)", self.method.adjective())
        } else {
            write!(
                f,
                "screws out freely ({:.1} turns, {} check)",
                self.turns,
                self.method.adjective()
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_atan2_is_within_its_stated_error_everywhere() {
        let mut worst: f64 = 0.0;
        for i in 0..200_000 {
            let a = i as f64 / 200_000.0 * TAU - std::f64::consts::PI;
            for r in [1e-6, 1.0, 3e4] {
                let (y, x) = (r * a.sin(), r * a.cos());
                worst = worst.max((fast_atan2(y, x) - y.atan2(x)).abs());
            }
        }
        assert!(worst < FAST_ATAN2_ERR, "worst error {worst:e} rad");
        assert!(worst > 1e-7, "the bound is loose: worst {worst:e} rad");
    }

    /// Every angle at which the circle is inside the triangle lies in one of the arcs (and
    /// most angles in the arcs are inside): 400 random triangles, rings through them.
    #[test]
    fn circle_arcs_hold_every_angle_inside_the_triangle() {
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut rnd = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut arcs = Vec::new();
        let (mut inside, mut in_arcs) = (0usize, 0usize);
        for case in 0..400 {
            let s = if case % 4 == 0 { 20.0 } else { 3.0 };
            let c = DVec2::new(rnd() * 20.0 - 10.0, rnd() * 20.0 - 10.0);
            let q = [0, 1, 2].map(|_| c + DVec2::new(rnd() - 0.5, rnd() - 0.5) * s);
            let area = (q[1] - q[0]).perp_dot(q[2] - q[0]);
            if area.abs() < 1e-6 {
                continue;
            }
            let inv_area = 1.0 / area;
            for ri in 0..12 {
                let r = 0.2 + ri as f64 * 1.3;
                circle_arcs(&q, inv_area, r, &mut arcs);
                for k in 0..720 {
                    let phi = (k as f64 + 0.37) / 720.0 * TAU;
                    let p = DVec2::new(phi.cos(), phi.sin()) * r;
                    let w0 = (q[1] - p).perp_dot(q[2] - p) * inv_area;
                    let w1 = (q[2] - p).perp_dot(q[0] - p) * inv_area;
                    let hit = w0 >= 0.0 && w1 >= 0.0 && 1.0 - w0 - w1 >= 0.0;
                    let covered = arcs.iter().any(|&(a, b)| {
                        let x = a + (phi - a).rem_euclid(TAU);
                        x <= b + 1e-9
                    });
                    if hit {
                        inside += 1;
                        assert!(
                            covered,
                            "case {case}, r {r}: angle {phi} inside but in no arc of {arcs:?}"
                        );
                    }
                    in_arcs += covered as usize;
                }
            }
        }
        assert!(inside > 10_000, "{inside}");
        // Exact up to the slack: hardly any angle in the arcs is outside the triangle.
        assert!(
            (in_arcs as f64) < 1.01 * inside as f64,
            "{in_arcs} in arcs, {inside} inside"
        );
    }

    /// Whether line (j, k) passes inside the triangle `q` (its barycentric test).
    fn line_inside(q: &[DVec2; 3], lines: &Lines, j: usize, k: usize) -> bool {
        let p = lines.point(j, k);
        let inv_area = 1.0 / (q[1] - q[0]).perp_dot(q[2] - q[0]);
        let w0 = (q[1] - p).perp_dot(q[2] - p) * inv_area;
        let w1 = (q[2] - p).perp_dot(q[0] - p) * inv_area;
        w0 >= 0.0 && w1 >= 0.0 && 1.0 - w0 - w1 >= 0.0
    }

    fn in_cover(c: &Option<Cover>, lines: &Lines, j: usize, k: usize) -> bool {
        c.is_some_and(|c| {
            (c.j0..=c.j1).contains(&j) && (k + lines.nphi - c.k_start) % lines.nphi < c.span
        })
    }

    /// A thin wedge with a corner on the axis lies between two angles: the quick cover
    /// leaves it to [`cover`] (a corner on the axis has no angle), which gives it every
    /// angle of its rings, as it does to any triangle touching the axis.
    #[test]
    fn a_corner_on_the_axis_is_left_to_the_exact_cover() {
        let lines = Lines::new(50.0, 160, 120);
        let q = [DVec2::ZERO, DVec2::new(1.0, 0.001), DVec2::new(1.0, -0.001)];
        assert_eq!(quick_cover(&q.map(|p| Polar::of(p, &lines)), &lines), None);
        let c = cover(&q, &lines).expect("the wedge reaches the first rings");
        assert_eq!((c.j0, c.span), (0, lines.nphi));
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(3000))]
        /// The cover from the corners' angles and radii alone (what the scene asks of
        /// every triangle) holds every line inside the triangle, says "none" only where
        /// none is, leaves the triangles around the axis to [`cover`], and is [`cover`]'s
        /// answer (a corner exactly on the axis: the fixed case above).
        #[test]
        fn the_quick_cover_is_the_cover(
            r in 0.0f64..70.0,
            phi in 0.0f64..TAU,
            log_size in -3.0f64..2.0,
            corners in proptest::collection::vec((-1.0f64..1.0, -1.0f64..1.0), 3),
        ) {
            let lines = Lines::new(50.0, 160, 120);
            let c = DVec2::new(phi.cos(), phi.sin()) * r;
            let size = 10f64.powf(log_size);
            let q = [0, 1, 2].map(|i| c + DVec2::new(corners[i].0, corners[i].1) * size);
            let area = (q[1] - q[0]).perp_dot(q[2] - q[0]);
            proptest::prop_assume!(area.abs() > 1e-12 * size * size);
            let exact = cover(&q, &lines);
            let quick = quick_cover(&q.map(|p| Polar::of(p, &lines)), &lines);
            let got = match quick {
                None => exact,
                Some(None) => None,
                Some(Some(partial)) => {
                    proptest::prop_assert!(!contains_origin(&q), "a triangle around the axis got a partial cover");
                    partial.with_least_radius(tri_min_radius(&q), &lines)
                }
            };
            proptest::prop_assert_eq!(got, exact, "quick {:?}", quick);
            // Every line inside the triangle is covered (the rings its radii can reach).
            let r_hi = q.iter().map(|p| p.length()).fold(0.0, f64::max);
            let j_hi = ((r_hi / lines.dr) as usize + 1).min(lines.nr - 1);
            for j in 0..=j_hi {
                for k in 0..lines.nphi {
                    if line_inside(&q, &lines, j, k) {
                        proptest::prop_assert!(in_cover(&got, &lines, j, k), "line ({}, {}) inside but not covered by {:?}", j, k, got);
                    }
                }
            }
        }
    }
}
