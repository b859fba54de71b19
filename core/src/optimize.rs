//! Section optimization (SPEC §2.9, paper §6.2): turn a section whose piece collides when
//! screwed out into one that does not.
//!
//! First the paper's four steps, iterated: (1) the line l through O along n; (2) the
//! points p_c and p_f of the collision region I closest to and farthest from l; (3) γ, the
//! angle between O→p_c and O→p_f, with v = O→p_c − O→p_f the rotating orientation; (4)
//! re-centre the section at O and rotate it by γ "along v". The paper does not spell out
//! the rotation axis; we tilt the normal toward v, i.e. rotate about `n × v` (so a section
//! leans away from a collision on one side). γ can be large (75° on the demo's belly cut,
//! one step), so then a search of the sections around the user's: tilts of 5° to 45° in
//! 12 directions and shifts along the normal of ¼ R to 1 R, nearest first (cost:
//! degrees/5 + shift/(¼R)), up to the rotation's own cost. The nearer of the two is handed
//! back. Every candidate is checked with the fast revolve check.

use glam::{DMat3, DQuat, DVec3};
use serde::{Deserialize, Serialize};

use crate::collision::{CollisionMethod, CollisionReport};
use crate::contour::Section;
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::pipeline::{preview_cut, CutParams};
use crate::progress::Progress;
use crate::tolerance::Tolerances;

/// One of the paper's rotation steps.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RotationStep {
    /// The section before the step (its centre is O).
    pub section: Section,
    /// O, mm.
    pub center_mm: DVec3,
    /// Unit normal n before the step.
    pub normal: DVec3,
    /// Point of I nearest the line l, mm.
    pub p_c_mm: DVec3,
    /// Point of I farthest from l, mm.
    pub p_f_mm: DVec3,
    /// γ, rad.
    pub gamma_rad: f64,
    /// v = O→p_c − O→p_f.
    pub v: DVec3,
    /// The unit rotation axis, `n × v` normalized.
    pub axis: DVec3,
    /// Collision volume before the step, mm³.
    pub volume_mm3: f64,
}

/// Which step of the optimizer gave its answer (JSON: `none`, `rotation`, `search`,
/// `failed`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FoundBy {
    /// The section did not collide: nothing to do.
    None,
    /// The paper's rotation steps gave the nearest collision-free section.
    Rotation,
    /// The search found one nearer than the rotation's (or the rotation found none).
    Search,
    /// Neither found a collision-free section.
    Failed,
}

/// What the optimizer found.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Optimized {
    /// The section handed back: collision-free when `collision_free`.
    pub section: Section,
    /// True when `section` screws out without collision.
    pub collision_free: bool,
    /// The paper's rotation steps taken.
    pub steps: Vec<RotationStep>,
    /// The collision-free section the paper's rotation steps reached, if they did.
    pub rotation_section: Option<Section>,
    /// Which step gave `section`.
    pub found_by: FoundBy,
    /// Candidates the search checked.
    pub searched: usize,
    /// The check of the section handed back.
    pub collision: CollisionReport,
}

/// Settings of the optimizer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OptimizeSettings {
    /// Most rotation steps (the paper's "predefined maximum").
    pub max_steps: usize,
    /// Search after the steps when still colliding.
    pub search: bool,
}

impl Default for OptimizeSettings {
    fn default() -> Self {
        OptimizeSettings {
            max_steps: 8,
            search: true,
        }
    }
}

/// A section's centre, split and revolve verdict: what one candidate costs.
pub struct Evaluated {
    /// The section re-centred at O.
    pub section: Section,
    /// R at O, mm.
    pub radius_mm: f64,
    /// The verdict.
    pub collision: CollisionReport,
}

/// Evaluates `section` under `params`' centre method and connector: the live preview
/// (contour, centre O, exact split, the nominal connector's revolve check).
pub fn evaluate(
    mesh: &Mesh,
    params: &CutParams,
    section: Section,
    tol: &Tolerances,
) -> Result<Evaluated> {
    let p = CutParams {
        section,
        collision: CollisionMethod::Revolve,
        ..*params
    };
    let pv = preview_cut(mesh, &p, tol)?;
    let collision = pv
        .collision
        .ok_or_else(|| Error::Section("the collision check did not run".into()))?;
    Ok(Evaluated {
        section: Section {
            center_mm: pv.center_mm,
            ..section
        },
        radius_mm: pv.radius_mm,
        collision,
    })
}

/// The paper's step from a colliding section: p_c, p_f, γ, v and the rotated section.
/// `None` when I has fewer than two distinct points or γ is zero (nothing to turn by).
pub fn rotation_step(ev: &Evaluated) -> Option<(RotationStep, Section)> {
    let o = ev.section.center_mm;
    let n = ev.section.normal;
    let dist = |p: &DVec3| {
        let d = *p - o;
        (d - n * d.dot(n)).length()
    };
    let p_c = ev.collision.nearest_axis_mm?;
    let p_f = ev.collision.farthest_axis_mm?;
    if dist(&p_f) - dist(&p_c) <= 0.0 {
        return None;
    }
    let (a, b) = (p_c - o, p_f - o);
    let gamma = a.angle_between(b);
    let v = a - b;
    let axis = n.cross(v).normalize_or_zero();
    if gamma.is_nan() || gamma <= 1e-9 || axis == DVec3::ZERO {
        return None;
    }
    let r = DMat3::from_quat(DQuat::from_axis_angle(axis, gamma));
    let new = Section {
        center_mm: o,
        normal: (r * n).normalize(),
        radius_mm: ev.section.radius_mm,
    };
    Some((
        RotationStep {
            section: ev.section,
            center_mm: o,
            normal: n,
            p_c_mm: p_c,
            p_f_mm: p_f,
            gamma_rad: gamma,
            v,
            axis,
            volume_mm3: ev.collision.volume_mm3,
        },
        new,
    ))
}

/// Optimizes `params.section` on `mesh` (closed, oriented): the paper's rotation steps,
/// then (when `settings.search`) the nearest collision-free section around the user's.
/// Errors only when the user's own section is invalid; cancelling returns
/// [`Error::Cancelled`].
pub fn optimize(
    mesh: &Mesh,
    params: &CutParams,
    tol: &Tolerances,
    settings: &OptimizeSettings,
    progress: &Progress,
) -> Result<Optimized> {
    let first = evaluate(mesh, params, params.section, tol)?;
    let (r0, o0) = (first.radius_mm, first.section.center_mm);
    if !first.collision.collides {
        return Ok(Optimized {
            section: first.section,
            collision_free: true,
            steps: Vec::new(),
            rotation_section: None,
            found_by: FoundBy::None,
            searched: 0,
            collision: first.collision,
        });
    }
    let mut steps = Vec::new();
    let mut cur = first;
    let mut best: Option<Evaluated> = None;
    for _ in 0..settings.max_steps {
        progress.check()?;
        let Some((step, next)) = rotation_step(&cur) else {
            break;
        };
        steps.push(step);
        match evaluate(mesh, params, next, tol) {
            Ok(ev) if !ev.collision.collides => {
                best = Some(ev);
                break;
            }
            Ok(ev) => cur = ev,
            Err(_) => break,
        }
    }
    let user = params.section;
    let n = user.normal.normalize();
    let start_o = o0;
    let r = r0.max(1e-3);
    // How far a section is from the user's: 1 per 5° of tilt, 1 per ¼ R of shift.
    let cost = |s: &Section| {
        s.normal.angle_between(n).to_degrees() / 5.0
            + ((s.center_mm - start_o).dot(n) / (0.25 * r)).abs()
    };
    let rotation = best;
    let bound = rotation
        .as_ref()
        .map_or(f64::INFINITY, |ev| cost(&ev.section));
    let mut searched = 0;
    if settings.search {
        let f = crate::geom::PlaneFrame::new(DVec3::ZERO, n);
        let mut cands: Vec<(f64, f64, f64, f64)> = Vec::new(); // (cost, tilt°, azimuth°, shift)
        for ti in 0..=9 {
            let tilt = 5.0 * ti as f64;
            for si in -4i32..=4 {
                let shift = 0.25 * r * si as f64;
                let c = tilt / 5.0 + si.unsigned_abs() as f64;
                if ti == 0 {
                    if si != 0 {
                        cands.push((c, 0.0, 0.0, shift));
                    }
                    continue;
                }
                for az in 0..12 {
                    cands.push((c, tilt, az as f64 * 30.0, shift));
                }
            }
        }
        cands.retain(|c| c.0 < bound);
        cands.sort_by(|a, b| a.0.total_cmp(&b.0));
        progress.begin(cands.len() as u32);
        for (_, tilt, az, shift) in cands {
            progress.check()?;
            progress.advance(1);
            searched += 1;
            let (sa, ca) = az.to_radians().sin_cos();
            let dir = f.u * ca + f.v * sa;
            let nn = (n * tilt.to_radians().cos() + dir * tilt.to_radians().sin()).normalize();
            let c = start_o + n * shift;
            let Ok(sec) = Section::new(c, nn, user.radius_mm) else {
                continue;
            };
            if let Ok(ev) = evaluate(mesh, params, sec, tol) {
                if !ev.collision.collides {
                    return Ok(Optimized {
                        section: ev.section,
                        collision_free: true,
                        steps,
                        rotation_section: rotation.map(|r| r.section),
                        found_by: FoundBy::Search,
                        searched,
                        collision: ev.collision,
                    });
                }
            }
        }
    }
    if let Some(ev) = rotation {
        return Ok(Optimized {
            section: ev.section,
            collision_free: true,
            steps,
            rotation_section: Some(ev.section),
            found_by: FoundBy::Rotation,
            searched,
            collision: ev.collision,
        });
    }
    Ok(Optimized {
        section: cur.section,
        collision_free: false,
        steps,
        rotation_section: None,
        found_by: FoundBy::Failed,
        searched,
        collision: cur.collision,
    })
}
