//! What the view shows of the parts, apart from the camera: hidden and isolated parts, the
//! exploded view and the screwing animation, and where each part is drawn.

use std::collections::BTreeSet;

use screwsplit_core::collision::Motion;
use screwsplit_core::document::{CutId, PartId, PartRole, PartsTree};
use screwsplit_core::geom::RigidMotion;

/// The screwing preview: M1 of a cut turns out of its thread.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScrewPreview {
    /// Which cut.
    pub cut: CutId,
    /// Progress of the motion in [0, 1].
    pub t: f64,
}

/// How far the exploded view moves a cut-off piece, in model sizes.
pub const EXPLODE_SPAN: f64 = 0.35;

/// The view's part state.
#[derive(Clone, Debug, Default)]
pub struct ViewState {
    /// Parts hidden in the view.
    pub hidden: BTreeSet<PartId>,
    /// When set, only this part is drawn.
    pub isolated: Option<PartId>,
    /// Exploded view, 0 (assembled) to 1.
    pub explode: f32,
    /// The screwing preview, when running.
    pub screw: Option<ScrewPreview>,
}

impl ViewState {
    /// True when part `id` is drawn.
    pub fn visible(&self, id: PartId) -> bool {
        match self.isolated {
            Some(i) => i == id,
            None => !self.hidden.contains(&id),
        }
    }

    /// Shows every part again.
    pub fn show_all(&mut self) {
        self.hidden.clear();
        self.isolated = None;
    }

    /// Advances the screwing animation by `dt_s` seconds (it takes three); false once it
    /// is over.
    pub fn step_screw(&mut self, dt_s: f64) -> bool {
        let Some(sp) = &mut self.screw else {
            return false;
        };
        sp.t += dt_s / 3.0;
        if sp.t >= 1.0 {
            self.screw = None;
            return false;
        }
        true
    }

    /// Where part `id` of `tree` is drawn (model → world): each cut above it moves its
    /// cut-off side along the cut normal in the exploded view, and the animated cut turns
    /// its cut-off piece along the unscrewing motion ([`Motion::at`]), stopping at the
    /// first contact when it collides. `model_size_mm` scales the exploded view.
    pub fn part_motion(&self, tree: &PartsTree, id: PartId, model_size_mm: f64) -> RigidMotion {
        let mut m = RigidMotion::IDENTITY;
        let mut cur = id;
        while let (Some(cut), Some(role)) = (cur.cut(), cur.role()) {
            let Some(out) = tree.cut(cut) else { break };
            let n = out.info.normal;
            let side = match role {
                PartRole::CutOff => 1.0,
                PartRole::Stud => 0.5,
                PartRole::Remainder => 0.0,
            };
            if role == PartRole::CutOff {
                if let Some(sp) = self.screw.filter(|s| s.cut == cut) {
                    let motion = Motion::of(&out.info.connector, n);
                    let travel = motion.travel_mm + 2.0;
                    // The animation stops where M1 first touches M2.
                    let stop = out
                        .info
                        .collision
                        .as_ref()
                        .filter(|k| k.collides)
                        .and_then(|k| k.first_contact_mm)
                        .map_or(travel, |f| f.min(travel));
                    let (r, t) = motion.at((sp.t * travel).min(stop));
                    m = RigidMotion { rot: r, shift: t }.after(&m);
                }
            }
            let offset = n * side * self.explode as f64 * EXPLODE_SPAN * model_size_mm;
            m = RigidMotion::translation(offset).after(&m);
            match tree.parts.get(&cur).and_then(|p| p.parent) {
                Some(parent) => cur = parent,
                None => break,
            }
        }
        m
    }
}
