//! Placing a section from one click on the model (SPEC §4): the section goes through the
//! middle of the part under the click, with the normal of the thinnest cross-section there.

use glam::{DVec2, DVec3};
use rayon::prelude::*;

use crate::contour::{self, Contour, Section};
use crate::error::{Error, Result};
use crate::geom::signed_area;
use crate::mesh::bvh::Bvh;
use crate::mesh::Mesh;
use crate::tolerance::Tolerances;

/// Directions sampled over the hemisphere in the coarse pass.
pub const COARSE_DIRECTIONS: usize = 160;

/// A placed section and what was measured to choose it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placement {
    /// The section: centre inside the part, unit normal pointing away from the mesh's
    /// centroid (so the cut-off piece M1 is the far, smaller side), radius covering the
    /// region.
    pub section: Section,
    /// Area of the chosen cross-section region, mm².
    pub area_mm2: f64,
    /// Directions tried.
    pub tried: usize,
}

/// Area (mm², holes subtracted) of the region of `c` that contains `center`, or `None` when
/// no region does; also its outline's farthest distance from `center`, mm.
pub fn region_area_at(c: &Contour, center: DVec3) -> Option<(f64, f64)> {
    let q = c.frame.to_2d(center);
    let r = (0..c.regions.len()).find(|&r| c.region_contains(r, q))?;
    let ring = |l: usize| -> Vec<DVec2> {
        c.loops[l]
            .points
            .iter()
            .map(|p| c.frame.to_2d(*p))
            .collect()
    };
    let reg = &c.regions[r];
    let outer = ring(reg.outer);
    let reach = outer.iter().map(|p| (*p - q).length()).fold(0.0, f64::max);
    let mut a = signed_area(&outer).abs();
    for &h in &reg.holes {
        a -= signed_area(&ring(h)).abs();
    }
    Some((a, reach))
}

/// Area and reach of the region containing `center` in the section of `mesh` through
/// `center` with unit normal `n`, visiting only the triangles near the plane (found in
/// `bvh`) and, with `ball_mm`, within that distance of `center`.
///
/// Without a ball it gives exactly what [`region_area_at`] gives on the full
/// [`contour::compute`] (the same loops, from a superset of the crossed triangles). With a
/// ball it gives the same answer whenever the region lies inside the ball, and `None`
/// when it does not: a region inside the ball has its outer loop and every hole among the
/// ball's triangles (each crosses the plane inside the ball), so its loops are the whole
/// mesh's loops.
fn area_near(
    mesh: &Mesh,
    bvh: &Bvh,
    snap_mm: f64,
    center: DVec3,
    n: DVec3,
    ball_mm: Option<f64>,
) -> Option<(f64, f64)> {
    let frame = crate::geom::PlaneFrame::new(center, n);
    let mut tris = Vec::new();
    let ball = ball_mm.map(|r| (center, r));
    bvh.triangles_near_plane(center, frame.n, 2.0 * snap_mm, ball, &mut tris);
    let height = |v: u32| {
        let h = frame.height(mesh.positions[v as usize]);
        if h.abs() <= snap_mm {
            0.0
        } else {
            h
        }
    };
    let loops = contour::loops_of(mesh, &frame, height, tris, ball.is_some()).ok()?;
    let regions = contour::build_regions(&loops);
    // A contour of the crossed triangles only: its per-vertex heights are not needed here
    // and are left empty; it never leaves this function.
    let c = Contour {
        frame,
        heights: Vec::new(),
        loops,
        regions,
    };
    let (area, reach) = region_area_at(&c, center)?;
    // The outer loop may close through large triangles that merely touch the ball; only
    // a region inside the ball (a convex set) is sure to have all its holes among the
    // ball's triangles.
    if ball_mm.is_some_and(|r| reach > r) {
        return None;
    }
    Some((area, reach))
}

/// A unit vector perpendicular to `n`.
fn any_perp(n: DVec3) -> DVec3 {
    let a = if n.x.abs() < 0.9 { DVec3::X } else { DVec3::Y };
    n.cross(a).normalize()
}

/// The coarse pass's directions: Fibonacci points on the upper hemisphere (n and −n give
/// the same plane).
fn coarse_directions() -> Vec<DVec3> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..COARSE_DIRECTIONS)
        .map(|i| {
            let z = 1.0 - (i as f64 + 0.5) / COARSE_DIRECTIONS as f64;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let phi = golden * i as f64;
            DVec3::new(r * phi.cos(), r * phi.sin(), z)
        })
        .collect()
}

/// The cone half-angles of the finer passes, degrees.
const CONES_DEG: [f64; 2] = [12.0, 4.0];

/// Twelve directions on a cone of half-angle `cone_deg` around `n0`.
fn cone(n0: DVec3, cone_deg: f64) -> Vec<DVec3> {
    let u = any_perp(n0);
    let v = n0.cross(u);
    let t = cone_deg.to_radians();
    (0..12)
        .map(|k| {
            let phi = k as f64 * std::f64::consts::TAU / 12.0;
            (n0 * t.cos() + (u * phi.cos() + v * phi.sin()) * t.sin()).normalize()
        })
        .collect()
}

/// The placement of the best (area, reach, normal) at `center`: the normal pointed away
/// from the bulk of the model (the cut-off piece is the limb), the brush a little past the
/// region's reach.
fn placement(
    mesh: &Mesh,
    center: DVec3,
    best: Option<(f64, f64, DVec3)>,
    tried: usize,
) -> Result<Placement> {
    let (area, reach, mut n) = best.ok_or_else(|| {
        Error::Section("no section through the click crosses the model; click on the model".into())
    })?;
    let centroid =
        mesh.positions.iter().fold(DVec3::ZERO, |a, p| a + *p) / mesh.positions.len().max(1) as f64;
    if n.dot(center - centroid) < 0.0 {
        n = -n;
    }
    Ok(Placement {
        section: Section::new(center, n, reach * 1.1)?,
        area_mm2: area,
        tried,
    })
}

/// How far, in hit-to-exit thicknesses, the first search ball reaches from the centre.
pub const BALL_THICKNESSES: f64 = 1.5;

/// The section through the click at `hit_mm` on `mesh` (a closed solid; `bvh` built on it)
/// whose ray came in along `ray_dir`: its centre is the midpoint between the hit and the
/// opposite wall, and its normal the direction of least cross-section area through that
/// centre — a coarse pass over the hemisphere, then two finer passes in shrinking cones
/// (12° and 4° half-angle) around the best.
///
/// Only sections whose region lies within a ball around the centre compete: first a ball
/// of [`BALL_THICKNESSES`] × the hit-to-exit thickness, doubled until some direction's
/// region fits (at the model's size, every section competes). A person cutting off a limb
/// means a section near the click, and a plane through the whole body never is the
/// thinnest one there; the ball keeps each direction's work to the triangles near the
/// click (the directions run in parallel).
///
/// Errors when the ray finds no opposite wall (the mesh is not closed there).
pub fn thinnest_section(
    mesh: &Mesh,
    bvh: &Bvh,
    hit_mm: DVec3,
    ray_dir: DVec3,
    tol: &Tolerances,
) -> Result<Placement> {
    let d = ray_dir.normalize();
    let diag = mesh.bbox().diagonal().max(1.0);
    let eps = 1e-4 * diag;
    let exit = bvh
        .ray_cast(mesh, hit_mm + d * eps, d, 0.0)
        .ok_or_else(|| {
            Error::Section(
                "the click found no far side of the model under it (is the mesh closed?); click elsewhere"
                    .into(),
            )
        })?;
    let center = (hit_mm + exit.point) * 0.5;
    let snap = contour::snap_mm(mesh, tol);
    let mut tried = 0;
    let coarse = coarse_directions();
    let mut ball = BALL_THICKNESSES * (exit.point - hit_mm).length().max(eps);
    let best = loop {
        let within = (ball < diag).then_some(ball);
        // Best so far: (area, reach, normal); a later direction wins only when strictly
        // smaller, so the answer is the first minimum in the fixed order of directions.
        let mut best: Option<(f64, f64, DVec3)> = None;
        let mut consider_all = |dirs: &[DVec3], best: &mut Option<(f64, f64, DVec3)>| {
            tried += dirs.len();
            let areas: Vec<Option<(f64, f64)>> = dirs
                .par_iter()
                .map(|&n| area_near(mesh, bvh, snap, center, n, within))
                .collect();
            for (&n, a) in dirs.iter().zip(areas) {
                if let Some((a, reach)) = a {
                    if a > 0.0 && best.is_none_or(|(ba, _, _)| a < ba) {
                        *best = Some((a, reach, n));
                    }
                }
            }
        };
        consider_all(&coarse, &mut best);
        for cone_deg in CONES_DEG {
            let Some((_, _, n0)) = best else { break };
            consider_all(&cone(n0, cone_deg), &mut best);
        }
        if best.is_some() || within.is_none() {
            break best;
        }
        ball *= 2.0;
    };
    placement(mesh, center, best, tried)
}

/// The pre-ball placement, kept as the benchmark's baseline and the tests' reference: every
/// direction on the full [`contour::compute`] of the whole mesh, one after another.
pub fn thinnest_section_full(
    mesh: &Mesh,
    bvh: &Bvh,
    hit_mm: DVec3,
    ray_dir: DVec3,
    tol: &Tolerances,
) -> Result<Placement> {
    let d = ray_dir.normalize();
    let eps = 1e-4 * mesh.bbox().diagonal().max(1.0);
    let exit = bvh
        .ray_cast(mesh, hit_mm + d * eps, d, 0.0)
        .ok_or_else(|| Error::Section("the click found no far side of the model".into()))?;
    let center = (hit_mm + exit.point) * 0.5;
    let mut tried = 0;
    let mut best: Option<(f64, f64, DVec3)> = None;
    let mut consider = |n: DVec3, best: &mut Option<(f64, f64, DVec3)>| {
        tried += 1;
        let a = Section::new(center, n, 0.0)
            .ok()
            .and_then(|s| contour::compute(mesh, &s, tol).ok())
            .and_then(|c| region_area_at(&c, center));
        if let Some((a, reach)) = a {
            if a > 0.0 && best.is_none_or(|(ba, _, _)| a < ba) {
                *best = Some((a, reach, n));
            }
        }
    };
    for n in coarse_directions() {
        consider(n, &mut best);
    }
    for cone_deg in CONES_DEG {
        let Some((_, _, n0)) = best else { break };
        for n in cone(n0, cone_deg) {
            consider(n, &mut best);
        }
    }
    placement(mesh, center, best, tried)
}
