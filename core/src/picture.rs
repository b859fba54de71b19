//! Pictures of an export — each 3MF's thumbnail and `ASSEMBLY.md`'s assembly and step
//! pictures — described as plain data ([`Shot`]); a front end that has a renderer paints
//! them through a [`Painter`]. Core draws nothing itself (it has no GL).
//!
//! Where no painter is given, or painting fails, the export still succeeds: the 3MFs go
//! without thumbnails and `ASSEMBLY.md` says why the pictures were skipped.

use std::sync::Arc;

use glam::{DMat3, DVec3};

use crate::ids::{CutId, PartId, PartRole};
use crate::mesh::{Mesh, MeshKey};
use crate::tree::PartsTree;

/// Thumbnail size inside each 3MF (`Metadata/thumbnail.png`), pixels, square: the size
/// PrusaSlicer writes.
pub const THUMBNAIL_PX: u32 = 256;

/// Size of `ASSEMBLY.md`'s pictures, pixels (width, height).
pub const PICTURE_PX: [u32; 2] = [640, 480];

/// Background of every picture, sRGB (opaque).
pub const BACKGROUND: [u8; 4] = [236, 238, 242, 255];

/// Part colours, sRGB, by leaf index (the editor and the headset draw with them too).
pub const PALETTE: [[u8; 3]; 8] = [
    [86, 156, 214],
    [230, 159, 0],
    [0, 158, 115],
    [204, 121, 167],
    [240, 228, 66],
    [213, 94, 0],
    [120, 190, 240],
    [150, 150, 150],
];

/// The part a step adds, in a step picture: a red no part of the palette comes near
/// (a test finds it by hue).
pub const HIGHLIGHT: [u8; 4] = [228, 30, 60, 255];

/// Parts a step picture shows for context only.
pub const CONTEXT: [u8; 4] = [178, 180, 186, 255];

/// The colour of the `index`-th leaf part.
pub fn palette(index: usize) -> [u8; 4] {
    let c = PALETTE[index % PALETTE.len()];
    [c[0], c[1], c[2], 255]
}

/// Which axis of the model points up, from its source: +Y for OBJ files and the demo,
/// +Z otherwise (STL and 3MF come from CAD and printers, which use Z up).
pub fn model_up(source_name: &str) -> DVec3 {
    let s = source_name.to_ascii_lowercase();
    if s.ends_with(".obj") || s.starts_with(crate::open::DEMO_ARG) {
        DVec3::Y
    } else {
        DVec3::Z
    }
}

/// A rigid placement: `p ↦ rotation · p + offset_mm`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// A rotation (orthonormal, determinant 1).
    pub rotation: DMat3,
    /// Applied after the rotation, mm.
    pub offset_mm: DVec3,
}

impl Pose {
    /// No change.
    pub const IDENTITY: Pose = Pose {
        rotation: DMat3::IDENTITY,
        offset_mm: DVec3::ZERO,
    };

    /// A move by `offset_mm`.
    pub fn moved(offset_mm: DVec3) -> Pose {
        Pose {
            rotation: DMat3::IDENTITY,
            offset_mm,
        }
    }

    /// This pose followed by `p ↦ rotation · p + offset_mm`.
    pub fn then(self, rotation: DMat3, offset_mm: DVec3) -> Pose {
        Pose {
            rotation: rotation * self.rotation,
            offset_mm: rotation * self.offset_mm + offset_mm,
        }
    }

    /// Where `p` goes.
    pub fn apply(&self, p: DVec3) -> DVec3 {
        self.rotation * p + self.offset_mm
    }
}

/// One mesh in a picture: a part's own mesh and where the picture puts it, so a painter
/// builds its render data once per part for every picture of an export.
#[derive(Clone, Debug)]
pub struct ShotItem {
    /// The mesh, mm.
    pub mesh: Arc<Mesh>,
    /// Its content key (the painter's cache key).
    pub key: MeshKey,
    /// Where it is drawn (print orientation on a plate, exploded in the assembly).
    pub pose: Pose,
    /// Colour, sRGB, opaque.
    pub color: [u8; 4],
}

/// A picture to paint: the items seen from `toward` (the direction the camera looks, not
/// necessarily unit) with `up` up, framed to fit, on [`BACKGROUND`].
#[derive(Clone, Debug)]
pub struct Shot {
    /// What it shows.
    pub items: Vec<ShotItem>,
    /// Width and height, pixels (each ≥ 1).
    pub size_px: [u32; 2],
    /// The viewing direction.
    pub toward: DVec3,
    /// Up on the picture.
    pub up: DVec3,
}

impl Shot {
    /// The three-quarter view a person takes of a model standing on `up`: from the front,
    /// a little to the right and above ([`Shot::from_above`] for things lying on a bed).
    pub fn three_quarter(items: Vec<ShotItem>, size_px: [u32; 2], up: DVec3) -> Shot {
        Shot::looking_down(items, size_px, up, 0.6)
    }

    /// The view of parts on a bed (z up): from the front and well above, so no part hides
    /// another.
    pub fn from_above(items: Vec<ShotItem>, size_px: [u32; 2]) -> Shot {
        Shot::looking_down(items, size_px, DVec3::Z, 3.0)
    }

    /// From the front and a little to the right, raised by `elevation` (the rise per unit
    /// of the horizontal distance to the front).
    fn looking_down(items: Vec<ShotItem>, size_px: [u32; 2], up: DVec3, elevation: f64) -> Shot {
        // "Front" is −Y for Z up and +Z for Y up (the usual conventions of each).
        let (front, right) = if up == DVec3::Y {
            (DVec3::Z, DVec3::X)
        } else {
            (-DVec3::Y, DVec3::X)
        };
        let eye_dir = front * 1.0 + right * 0.55 + up * elevation;
        Shot {
            items,
            size_px,
            toward: -eye_dir,
            up,
        }
    }
}

/// Paints [`Shot`]s into PNG files (bytes). Made on, and used on, one thread.
pub trait Painter {
    /// The PNG of `shot`, exactly `shot.size_px`; an error says why it could not.
    fn paint(&mut self, shot: &Shot) -> Result<Vec<u8>, String>;
}

/// The painter where none could be made: every picture fails with the reason it holds
/// (so the export says why its pictures were skipped).
pub struct Unavailable(pub String);

impl Painter for Unavailable {
    fn paint(&mut self, _: &Shot) -> Result<Vec<u8>, String> {
        Err(self.0.clone())
    }
}

/// Makes a [`Painter`] on the calling thread (a GL context must live on the thread that
/// uses it), or says why there is none.
pub type PainterFactory = Arc<dyn Fn() -> Result<Box<dyn Painter>, String> + Send + Sync>;

/// The parts as a 3MF holds them (print orientation, z up): a 3MF's thumbnail.
pub fn laid_out_shot(items: Vec<ShotItem>) -> Shot {
    Shot::from_above(items, [THUMBNAIL_PX, THUMBNAIL_PX])
}

/// How far an exploded view moves each part away from the model's centre, as a fraction
/// of the part centre's distance from it.
pub const EXPLODE: f64 = 0.35;

/// The whole assembly, exploded: every leaf where it belongs in the model, moved away
/// from the model's centre by [`EXPLODE`] of its distance, in its palette colour.
pub fn assembly_shot(tree: &PartsTree, up: DVec3) -> Shot {
    let leaves = tree.leaves();
    let center = tree.root().map_or(DVec3::ZERO, |r| r.mesh.bbox().center());
    let items = leaves
        .iter()
        .enumerate()
        .map(|(i, p)| ShotItem {
            mesh: p.mesh.clone(),
            key: p.key,
            pose: Pose::moved((p.mesh.bbox().center() - center) * EXPLODE),
            color: palette(i),
        })
        .collect();
    Shot::three_quarter(items, PICTURE_PX, up)
}

/// The step that joins cut `cut`'s two sides: the cut-off side (M1, every leaf under it)
/// in [`HIGHLIGHT`], drawn away from the rest along the section normal by a quarter of the
/// model's size, about to go in; the remainder side in palette colours; every other leaf
/// in [`CONTEXT`] grey. `None` when the tree has no such cut.
pub fn step_shot(tree: &PartsTree, cut: CutId, up: DVec3) -> Option<Shot> {
    let out = tree.cut(cut)?;
    let added = leaves_under(tree, PartId::child(cut, PartRole::CutOff));
    let kept = leaves_under(tree, PartId::child(cut, PartRole::Remainder));
    let size = tree.root().map_or(100.0, |r| r.mesh.bbox().size().length());
    let away = out.info.normal * (0.25 * size);
    let items = tree
        .leaves()
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let (offset, color) = if added.contains(&p.id) {
                (away, HIGHLIGHT)
            } else if kept.contains(&p.id) {
                (DVec3::ZERO, palette(i))
            } else {
                (DVec3::ZERO, CONTEXT)
            };
            ShotItem {
                mesh: p.mesh.clone(),
                key: p.key,
                pose: Pose::moved(offset),
                color,
            }
        })
        .collect();
    Some(Shot::three_quarter(items, PICTURE_PX, up))
}

/// The leaves at or below part `id` (none when the tree has no such part).
pub fn leaves_under(tree: &PartsTree, id: PartId) -> Vec<PartId> {
    let mut out = Vec::new();
    let mut stack = vec![id];
    while let Some(id) = stack.pop() {
        let Some(p) = tree.parts.get(&id) else {
            continue;
        };
        if p.children.is_empty() {
            out.push(id);
        } else {
            stack.extend(p.children.iter().copied());
        }
    }
    out
}

/// Paints an export's pictures with an optional painter, remembering why the first one
/// that failed did (the rest are then skipped too).
pub struct Pictures<'a> {
    painter: Option<&'a mut dyn Painter>,
    /// Why pictures were skipped (`None` while every picture was painted).
    pub skipped: Option<String>,
}

impl<'a> Pictures<'a> {
    /// Pictures by `painter`; with `None` every picture is skipped for `why_none`.
    pub fn new(painter: Option<&'a mut dyn Painter>, why_none: &str) -> Pictures<'a> {
        let skipped = painter.is_none().then(|| why_none.to_string());
        Pictures { painter, skipped }
    }

    /// The PNG of the shot `shot` makes (called only when painting), or `None` when
    /// pictures are being skipped or `shot` gives none.
    pub fn paint(&mut self, shot: impl FnOnce() -> Option<Shot>) -> Option<Vec<u8>> {
        if self.skipped.is_some() {
            return None;
        }
        let painter = self.painter.as_mut()?;
        match painter.paint(&shot()?) {
            Ok(png) => Some(png),
            Err(e) => {
                self.skipped = Some(e);
                None
            }
        }
    }
}
