//! Placing a section from one click on the model (SPEC §4): the section goes through the
//! middle of the part under the click, with the normal of the thinnest cross-section there.

use glam::{DVec2, DVec3};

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

fn area_along(mesh: &Mesh, center: DVec3, n: DVec3, tol: &Tolerances) -> Option<(f64, f64)> {
    let s = Section::new(center, n, 0.0).ok()?;
    let c = contour::compute(mesh, &s, tol).ok()?;
    region_area_at(&c, center)
}

/// A unit vector perpendicular to `n`.
fn any_perp(n: DVec3) -> DVec3 {
    let a = if n.x.abs() < 0.9 { DVec3::X } else { DVec3::Y };
    n.cross(a).normalize()
}

/// The section through the click at `hit_mm` on `mesh` (a closed solid; `bvh` built on it)
/// whose ray came in along `ray_dir`: its centre is the midpoint between the hit and the
/// opposite wall, and its normal the direction of least cross-section area through that
/// centre — a coarse pass over the hemisphere, then two finer passes in shrinking cones
/// (12° and 4° half-angle) around the best.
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
    let eps = 1e-4 * mesh.bbox().diagonal().max(1.0);
    let exit = bvh
        .ray_cast(mesh, hit_mm + d * eps, d, 0.0)
        .ok_or_else(|| {
            Error::Section(
                "the click found no far side of the model under it (is the mesh closed?); click elsewhere"
                    .into(),
            )
        })?;
    let center = (hit_mm + exit.point) * 0.5;
    let mut tried = 0;
    let mut best: Option<(f64, f64, DVec3)> = None;
    let mut consider = |n: DVec3, best: &mut Option<(f64, f64, DVec3)>| {
        tried += 1;
        if let Some((a, reach)) = area_along(mesh, center, n, tol) {
            if a > 0.0 && best.is_none_or(|(ba, _, _)| a < ba) {
                *best = Some((a, reach, n));
            }
        }
    };
    // Fibonacci points on the upper hemisphere: n and −n give the same plane.
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    for i in 0..COARSE_DIRECTIONS {
        let z = 1.0 - (i as f64 + 0.5) / COARSE_DIRECTIONS as f64;
        let r = (1.0 - z * z).max(0.0).sqrt();
        let phi = golden * i as f64;
        consider(DVec3::new(r * phi.cos(), r * phi.sin(), z), &mut best);
    }
    for cone_deg in [12.0f64, 4.0] {
        let Some((_, _, n0)) = best else { break };
        let u = any_perp(n0);
        let v = n0.cross(u);
        let t = cone_deg.to_radians();
        for k in 0..12 {
            let phi = k as f64 * std::f64::consts::TAU / 12.0;
            let dir = (n0 * t.cos() + (u * phi.cos() + v * phi.sin()) * t.sin()).normalize();
            consider(dir, &mut best);
        }
    }
    let (area, reach, mut n) = best.ok_or_else(|| {
        Error::Section("no section through the click crosses the model; click on the model".into())
    })?;
    // Point the normal away from the bulk of the model: the cut-off piece is the limb.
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
