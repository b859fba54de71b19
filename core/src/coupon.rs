//! The fit-test coupon: for each clearance, a thin plate carrying a short bolt and a block
//! with the matching threaded hole, made by the same connector code every cut uses
//! ([`crate::connector::build`]), so what the user calibrates is what their cuts print.
//!
//! Each pair is marked by notches along one side of both its parts (one notch for the
//! first clearance, two for the second, …), lined up when the pair is screwed together.
//! The user prints the coupon first, finds the clearance that screws smoothly, and sets it
//! as the project default.
//!
//! Every part is an extrusion of one notched square profile along the bolt axis, cut at
//! z = 0 (plate above, block below): closed and oriented by construction, star-shaped
//! about the axis so its caps are fans. Checked by the tests (closed, volume, clearance
//! measured through a section).

use glam::{DMat3, DVec2, DVec3};
use serde::Serialize;

use crate::boolean::ManifoldEngine;
use crate::connector::{self, ConnectorKind, ConnectorReport, ConnectorSpec};
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::thread::Handedness;

/// What to make.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CouponSpec {
    /// Nominal thread diameter, mm (an ISO coarse size, M5 or larger).
    pub nominal_diameter_mm: f64,
    /// One pair per clearance, mm (radial, as a cut's `clearance_mm`), in this order.
    pub clearances_mm: Vec<f64>,
    /// Smallest pitch the printer prints, mm (the ISO pitch is raised to it, as in cuts).
    pub min_pitch_mm: f64,
    /// Handedness.
    pub handedness: Handedness,
}

impl Default for CouponSpec {
    fn default() -> Self {
        CouponSpec {
            nominal_diameter_mm: 12.0,
            clearances_mm: vec![0.1, 0.2, 0.3, 0.4],
            min_pitch_mm: ConnectorSpec::default().min_pitch_mm,
            handedness: Handedness::Right,
        }
    }
}

/// Most pairs one coupon holds.
pub const MAX_PAIRS: usize = 8;
/// Thickness of the plate that carries the bolt, mm.
pub const PLATE_MM: f64 = 4.0;
/// Wall beyond the thread's outer radius on every side of the square, mm.
pub const SIDE_WALL_MM: f64 = 5.0;
/// Depth and half width of one marking notch, mm.
pub const NOTCH_MM: f64 = 1.0;
/// From one notch to the next, mm.
pub const NOTCH_STEP_MM: f64 = 2.5;
/// Material under the hole's tip cone, mm.
pub const FLOOR_MM: f64 = 2.0;

/// Which half of a pair.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum CouponRole {
    /// The plate with the bolt.
    Bolt,
    /// The block with the threaded hole.
    Hole,
}

/// One part of the coupon, in its assembled position (bolt axis on +z through the
/// origin's x/y of its pair, the pair's faces meeting at z = 0).
#[derive(Clone, Debug)]
pub struct CouponPart {
    /// File stem: `coupon-0.20-bolt`.
    pub name: String,
    /// Which half.
    pub role: CouponRole,
    /// Index of its pair in [`CouponSpec::clearances_mm`].
    pub pair: usize,
    /// The mesh, mm, closed and outward-oriented.
    pub mesh: Mesh,
}

/// One pair: its clearance, its marking and the connector that was made.
#[derive(Clone, Debug, Serialize)]
pub struct CouponPair {
    /// Radial clearance, mm.
    pub clearance_mm: f64,
    /// Notches on both its parts.
    pub notches: usize,
    /// The connector (thread size, pitch, length, clearance, wall).
    pub connector: ConnectorReport,
}

/// A made coupon: two parts per pair, bolt then hole.
#[derive(Clone, Debug)]
pub struct Coupon {
    /// The parts.
    pub parts: Vec<CouponPart>,
    /// The pairs, in the spec's order.
    pub pairs: Vec<CouponPair>,
}

/// Checks a coupon spec: an ISO coarse size of at least M5, 1 to [`MAX_PAIRS`] clearances
/// each in [`crate::limits::CLEARANCE_MM`], and a printable pitch.
pub fn check_spec(spec: &CouponSpec) -> Result<()> {
    crate::limits::thread_size(spec.nominal_diameter_mm)?;
    if spec.clearances_mm.is_empty() || spec.clearances_mm.len() > MAX_PAIRS {
        return Err(Error::Invalid(format!(
            "a coupon holds 1 to {MAX_PAIRS} clearances, not {}; give them as --clearances 0.1,0.2,0.3",
            spec.clearances_mm.len()
        )));
    }
    for &c in &spec.clearances_mm {
        crate::limits::CLEARANCE_MM.check(c)?;
    }
    crate::limits::MIN_PITCH_MM.check(spec.min_pitch_mm)?;
    Ok(())
}

/// The coupon of `spec`, every thread exactly as a cut with that clearance would make it
/// (the connector's own construction; its wall check passes by the sizes chosen here).
pub fn make(spec: &CouponSpec) -> Result<Coupon> {
    check_spec(spec)?;
    let d = spec.nominal_diameter_mm;
    let max_c = spec.clearances_mm.iter().fold(0.0f64, |a, &b| a.max(b));
    let notch_row = (spec.clearances_mm.len() as f64 - 1.0) * NOTCH_STEP_MM / 2.0;
    let half = (d / 2.0 + max_c + SIDE_WALL_MM + NOTCH_MM).max(notch_row + NOTCH_MM + 2.0);
    // The section's inscribed radius, less the notches; the bolt ratio that asks for a
    // raw diameter half a millimetre over D picks exactly M·D.
    let r_in = half - NOTCH_MM;
    let length = d.max(8.0);
    let mut parts = Vec::new();
    let mut pairs = Vec::new();
    for (i, &c) in spec.clearances_mm.iter().enumerate() {
        let notches = i + 1;
        let profile = notched_square(half, notches);
        let hole_depth = length + 1.0 + d / 2.0 + c + FLOOR_MM + 1.0;
        let plate = extrude(&profile, 0.0, PLATE_MM);
        let block = extrude(&profile, -hole_depth, 0.0);
        let conn = ConnectorSpec {
            kind: ConnectorKind::Bolt,
            bolt_ratio: (d + 0.5) / (2.0 * r_in),
            pitch_mm: None,
            min_pitch_mm: spec.min_pitch_mm,
            length_mm: Some(length),
            clearance_mm: c,
            bolt_side: connector::BoltSide::M1,
            handedness: spec.handedness,
            min_wall_mm: ConnectorSpec::default().min_wall_mm,
        };
        let made = connector::build(
            &plate,
            &block,
            DVec3::ZERO,
            DVec3::Z,
            r_in,
            &conn,
            &ManifoldEngine::auto(),
        )?;
        let r = &made.report;
        if r.kind != ConnectorKind::Bolt
            || (r.nominal_diameter_mm - d).abs() > 1e-9
            || (r.clearance_mm - c).abs() > 1e-12
        {
            return Err(Error::Invalid(format!(
                "the coupon's M{d} pair for {c} mm came out as {:?} M{} ({}); report this as a bug",
                r.kind,
                r.nominal_diameter_mm,
                r.warnings.join("; ")
            )));
        }
        // The pair's own spot along x, so the assembled coupon is a row of pairs.
        let at = DVec3::new(i as f64 * (2.0 * half + 10.0), 0.0, 0.0);
        let stem = format!("coupon-{c:.2}");
        for (role, mut mesh) in [(CouponRole::Bolt, made.m1), (CouponRole::Hole, made.m2)] {
            mesh.transform(DMat3::IDENTITY, at);
            let suffix = match role {
                CouponRole::Bolt => "bolt",
                CouponRole::Hole => "hole",
            };
            parts.push(CouponPart {
                name: format!("{stem}-{suffix}"),
                role,
                pair: i,
                mesh,
            });
        }
        pairs.push(CouponPair {
            clearance_mm: c,
            notches,
            connector: made.report,
        });
    }
    Ok(Coupon { parts, pairs })
}

/// A square of half side `half` about the origin, counter-clockwise, with `notches`
/// V-notches (depth and half width [`NOTCH_MM`]) spread along its +y side. Star-shaped
/// about the origin for up to [`MAX_PAIRS`] notches.
fn notched_square(half: f64, notches: usize) -> Vec<DVec2> {
    let mut p = vec![DVec2::new(-half, -half), DVec2::new(half, -half)];
    p.push(DVec2::new(half, half));
    // Along +y, from +x to −x, centred.
    let step = NOTCH_STEP_MM;
    let x0 = step * (notches as f64 - 1.0) / 2.0;
    for k in 0..notches {
        let x = x0 - step * k as f64;
        p.push(DVec2::new(x + NOTCH_MM, half));
        p.push(DVec2::new(x, half - NOTCH_MM));
        p.push(DVec2::new(x - NOTCH_MM, half));
    }
    p.push(DVec2::new(-half, half));
    p
}

/// The prism of the counter-clockwise, star-shaped (about the origin) polygon `poly`
/// between heights `z0 < z1`: closed, outward-oriented; each cap is a fan about the
/// origin.
fn extrude(poly: &[DVec2], z0: f64, z1: f64) -> Mesh {
    let n = poly.len();
    let mut positions = Vec::with_capacity(2 * n + 2);
    for z in [z0, z1] {
        positions.extend(poly.iter().map(|q| DVec3::new(q.x, q.y, z)));
    }
    let (c0, c1) = (2 * n as u32, 2 * n as u32 + 1);
    positions.push(DVec3::new(0.0, 0.0, z0));
    positions.push(DVec3::new(0.0, 0.0, z1));
    let mut triangles = Vec::with_capacity(4 * n);
    for i in 0..n {
        let j = (i + 1) % n;
        let (a, b) = (i as u32, j as u32);
        let (at, bt) = (a + n as u32, b + n as u32);
        triangles.push([a, b, bt]);
        triangles.push([a, bt, at]);
        triangles.push([c0, b, a]);
        triangles.push([c1, at, bt]);
    }
    Mesh {
        positions,
        triangles,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_notched_prism_is_closed_with_the_volume_of_its_profile() {
        for notches in 1..=MAX_PAIRS {
            let p = notched_square(12.0, notches);
            let area: f64 = (0..p.len())
                .map(|i| p[i].perp_dot(p[(i + 1) % p.len()]) / 2.0)
                .sum();
            let expect = 24.0 * 24.0 - notches as f64 * NOTCH_MM * NOTCH_MM;
            assert!((area - expect).abs() < 1e-9, "{notches}: {area}");
            // Star-shaped about the origin: every fan triangle turns counter-clockwise.
            for i in 0..p.len() {
                assert!(
                    p[i].perp_dot(p[(i + 1) % p.len()]) > 0.0,
                    "{notches}: edge {i}"
                );
            }
            let m = extrude(&p, -3.0, 2.0);
            let rep = crate::mesh::report::MeshReport::of(
                &m,
                false,
                &crate::tolerance::Tolerances::default(),
            );
            assert!(rep.is_closed_manifold(), "{notches}");
            assert!((rep.signed_volume_mm3 - 5.0 * expect).abs() < 1e-9);
        }
    }
}
