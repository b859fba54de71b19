//! The print-ready parts folder (SPEC §3): one binary STL per part in its print
//! orientation, `assembly.3mf`, `assembly.json` and `ASSEMBLY.md`, written atomically.

use std::fmt::Write as _;
use std::io::Cursor;
use std::path::{Path, PathBuf};

use glam::{DMat3, DVec2, DVec3};
use serde::Serialize;

use crate::connector::ConnectorKind;
use crate::document::{FaceFeature, Part, PartKind, PartsTree, PrinterSettings, Project};
use crate::error::{Error, Result};
use crate::geom::{rotation_between, Aabb};
use crate::ids::{CutId, PartId, PartRole};
use crate::mesh::io::{write_3mf_with, write_stl, ThreeMfModel};
use crate::mesh::report::MeshReport;
use crate::mesh::Mesh;
use crate::picture::{
    assembly_shot, laid_out_shot, palette, step_shot, Painter, Pictures, Pose, Shot, ShotItem,
};
use crate::tolerance::Tolerances;

/// How a part is placed for printing.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PrintPlacement {
    /// Why it is oriented so.
    pub rule: &'static str,
    /// The rotation applied (row-major 3×3) before translating onto the bed.
    pub rotation: [[f64; 3]; 3],
    /// The translation applied after the rotation, mm.
    pub translation_mm: DVec3,
}

/// The orientations a part may print in, preferred first: the rule of SPEC §3 (a stud
/// stands on end, a bolt stands up, else the largest cut face down, else as modelled),
/// then each cut face without a bolt or pin lying on the bed, largest first (for a part
/// whose bolt-up box is larger than the printer).
fn orientations(part: &Part) -> Vec<(DMat3, &'static str)> {
    let mut out = Vec::new();
    if let Some((_, dir)) = part.axis {
        out.push((rotation_between(dir, DVec3::Z), "stud stands on end"));
        return out;
    }
    let bolt = part
        .faces
        .iter()
        .find(|f| matches!(f.feature, FaceFeature::Bolt | FaceFeature::Pin));
    let mut flat: Vec<_> = part
        .faces
        .iter()
        .filter(|f| !matches!(f.feature, FaceFeature::Bolt | FaceFeature::Pin))
        .collect();
    flat.sort_by(|a, b| b.area_mm2.total_cmp(&a.area_mm2));
    match bolt {
        Some(f) => {
            // The bolt sticks out of its face along the face's outward normal: stand it up.
            out.push((
                rotation_between(f.outward, DVec3::Z),
                "bolt up, axis vertical",
            ));
            out.extend(flat.iter().map(|f| {
                (
                    rotation_between(f.outward, -DVec3::Z),
                    "lies on a cut face (bolt up does not fit the printer)",
                )
            }));
        }
        None => {
            out.extend(flat.iter().enumerate().map(|(k, f)| {
                (
                    rotation_between(f.outward, -DVec3::Z),
                    if k == 0 {
                        "lies on its largest cut face"
                    } else {
                        "lies on a cut face (the largest does not fit the printer)"
                    },
                )
            }));
        }
    }
    if out.is_empty() {
        out.push((DMat3::IDENTITY, "as modelled"));
    }
    out
}

/// The least distance from a part to the build volume's walls the export's orientation
/// keeps where it can, mm (the planner's default margin).
pub const ORIENTATION_MARGIN_MM: f64 = crate::plan::DEFAULT_MARGIN_MM;

/// The part's mesh in print orientation for a printer of `build_volume_mm`: the first of
/// [`orientations`] whose box fits the build volume less [`ORIENTATION_MARGIN_MM`] (a
/// quarter turn about z allowed), else the first that fits the build volume, else the
/// preferred one; then centred on the origin in x/y and resting on z = 0.
pub fn print_orientation_for(part: &Part, build_volume_mm: [f64; 3]) -> (Mesh, PrintPlacement) {
    let cands = orientations(part);
    let [w, d, h] = build_volume_mm;
    let m = ORIENTATION_MARGIN_MM;
    let inside = |size: DVec3, v: DVec3| {
        size.z <= v.z && ((size.x <= v.x && size.y <= v.y) || (size.y <= v.x && size.x <= v.y))
    };
    let size_of = |rot: DMat3| {
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for &p in &part.mesh.positions {
            let q = rot * p;
            lo = lo.min(q);
            hi = hi.max(q);
        }
        hi - lo
    };
    let (rot, rule) = if cands.len() == 1 {
        cands[0]
    } else {
        let sizes: Vec<DVec3> = cands.iter().map(|c| size_of(c.0)).collect();
        let pick = |v: DVec3| sizes.iter().position(|&s| inside(s, v));
        let k = pick(DVec3::new(w - 2.0 * m, d - 2.0 * m, h - m))
            .or_else(|| pick(DVec3::new(w, d, h)))
            .unwrap_or(0);
        cands[k]
    };
    oriented(part, rot, rule)
}

/// The part's mesh in the preferred print orientation (SPEC §3), whatever the printer:
/// [`print_orientation_for`] without a printer to fit.
pub fn print_orientation(part: &Part) -> (Mesh, PrintPlacement) {
    let (rot, rule) = orientations(part)[0];
    oriented(part, rot, rule)
}

/// `part` rotated by `rot`, centred on the origin in x/y and resting on z = 0.
fn oriented(part: &Part, rot: DMat3, rule: &'static str) -> (Mesh, PrintPlacement) {
    let mut m = (*part.mesh).clone();
    m.transform(rot, DVec3::ZERO);
    let b = m.bbox();
    let t = DVec3::new(-b.center().x, -b.center().y, -b.min.z);
    m.transform(DMat3::IDENTITY, t);
    let r = rot.transpose().to_cols_array_2d();
    (
        m,
        PrintPlacement {
            rule,
            rotation: r,
            translation_mm: t,
        },
    )
}

/// True when a box of `size` fits the build volume (allowing a 90° turn about z).
pub fn fits(size: DVec3, printer: &PrinterSettings) -> bool {
    let [w, d, h] = printer.build_volume_mm;
    size.z <= h && ((size.x <= w && size.y <= d) || (size.y <= w && size.x <= d))
}

/// One exported part.
#[derive(Clone, Debug, Serialize)]
pub struct ExportedPart {
    /// File name inside the folder.
    pub file: String,
    /// Part id.
    pub id: String,
    /// Name.
    pub name: String,
    /// Piece or stud.
    pub kind: PartKind,
    /// Volume, mm³.
    pub volume_mm3: f64,
    /// Triangles.
    pub triangles: usize,
    /// Closed, oriented 2-manifold.
    pub closed: bool,
    /// Bounding box in print orientation, mm.
    pub bbox_mm: Aabb,
    /// Fits the printer.
    pub fits: bool,
    /// Placement.
    pub placement: PrintPlacement,
}

#[derive(Serialize)]
struct TreeNode {
    id: String,
    name: String,
    made_by_cut: Option<String>,
    children: Vec<TreeNode>,
}

#[derive(Serialize)]
struct Mating {
    cut_id: CutId,
    bolt_part: Option<String>,
    hole_part: Option<String>,
    stud_part: Option<String>,
    connector: crate::connector::ConnectorReport,
    section_center_mm: DVec3,
    section_normal: DVec3,
    center_mm: DVec3,
    r_inscribed_mm: f64,
    r_k3m_mm: f64,
    screw_direction: &'static str,
    /// The screwing check, when it ran: does the cut-off piece screw in without hitting?
    #[serde(skip_serializing_if = "Option::is_none")]
    collision: Option<ManifestCollision>,
}

#[derive(Serialize)]
struct ManifestCollision {
    collides: bool,
    volume_mm3: f64,
    method: crate::collision::CollisionMethod,
}

#[derive(Serialize)]
struct Manifest<'a> {
    generator: &'static str,
    project_version: u32,
    source: &'a crate::document::SourceModel,
    printer: &'a PrinterSettings,
    parts: &'a [ExportedPart],
    tree: TreeNode,
    mates: Vec<Mating>,
    plates: Vec<ManifestPlate>,
}

/// One build plate of the export: its 3MF and where each part lies on the bed.
#[derive(Clone, Debug, Serialize)]
struct ManifestPlate {
    file: String,
    parts: Vec<ManifestPlaced>,
}

#[derive(Clone, Debug, Serialize)]
struct ManifestPlaced {
    /// The part's STL.
    part: String,
    /// Its footprint's lower corner on the bed, mm.
    min_mm: DVec2,
    /// Turned a quarter turn about the vertical.
    rotated: bool,
    /// Larger than the bed.
    oversize: bool,
}

/// Summary of an export.
#[derive(Clone, Debug, Serialize)]
pub struct ExportSummary {
    /// The folder written.
    pub folder: PathBuf,
    /// The parts.
    pub parts: Vec<ExportedPart>,
    /// Why the pictures were skipped (`None`: every 3MF has its thumbnail and
    /// `ASSEMBLY.md` its pictures).
    pub pictures_skipped: Option<String>,
}

fn slug(s: &str) -> String {
    let t = crate::document::slug(s);
    if t.is_empty() {
        "part".into()
    } else {
        t
    }
}

/// The manifest's tree below part `id` (`None` when the tree has no such part: a tree
/// made by the evaluator always has every child it names).
fn tree_node(tree: &PartsTree, id: PartId) -> Option<TreeNode> {
    let p = tree.parts.get(&id)?;
    Some(TreeNode {
        id: p.id.to_string(),
        name: p.name.clone(),
        made_by_cut: p.id.cut().map(|c| c.to_string()),
        children: p
            .children
            .iter()
            .filter_map(|c| tree_node(tree, *c))
            .collect(),
    })
}

/// One file of an export: (name inside the folder, bytes).
pub type ExportFile = (String, Vec<u8>);

/// An export in memory.
pub struct Rendered {
    /// The files, in the order written.
    pub files: Vec<ExportFile>,
    /// The parts.
    pub parts: Vec<ExportedPart>,
    /// Why the pictures were skipped (`None`: every picture is there).
    pub pictures_skipped: Option<String>,
}

/// Why an export made without a painter has no pictures.
pub const NO_PAINTER: &str = "this export was made without a renderer";

/// The files of an export, in memory: (file name, bytes). Deterministic for a given
/// painter. With `painter`, every 3MF carries a thumbnail and `ASSEMBLY.md` shows the
/// assembly and each step ([`crate::picture`]); without one, or when painting fails, the
/// files are the same less the pictures and `ASSEMBLY.md` says why they were skipped.
pub fn render(
    project: &Project,
    tree: &PartsTree,
    painter: Option<&mut dyn Painter>,
) -> Result<Rendered> {
    use rayon::prelude::*;
    let mut pictures = Pictures::new(painter, NO_PAINTER);
    let tol = Tolerances::default();
    let leaves = tree.leaves();
    // Each leaf's print orientation, report and STL, on every core (in leaf order).
    let done: Vec<(ExportFile, ExportedPart, Oriented)> = leaves
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            let (m, placement) = print_orientation_for(p, project.printer.build_volume_mm);
            let pose = Pose {
                rotation: DMat3::from_cols_array_2d(&placement.rotation).transpose(),
                offset_mm: placement.translation_mm,
            };
            let rep = MeshReport::of(&m, false, &tol);
            let file = format!("{:02}-{}.stl", i + 1, slug(&p.name));
            let mut buf = Vec::new();
            write_stl(&m, &mut buf).map_err(|e| Error::io(&file, e))?;
            let bbox = m.bbox();
            let part = ExportedPart {
                file: file.clone(),
                id: p.id.to_string(),
                name: p.name.clone(),
                kind: p.kind,
                volume_mm3: rep.signed_volume_mm3,
                triangles: rep.triangles,
                closed: rep.is_closed_manifold(),
                bbox_mm: bbox,
                fits: fits(bbox.size(), &project.printer),
                placement,
            };
            let oriented = Oriented {
                name: p.name.clone(),
                mesh: m,
                shown: ShotItem {
                    mesh: p.mesh.clone(),
                    key: p.key,
                    pose,
                    color: palette(i),
                },
            };
            Ok(((file, buf), part, oriented))
        })
        .collect::<Result<_>>()?;
    let mut files = Vec::new();
    let mut parts = Vec::new();
    let mut oriented = Vec::new();
    for (f, p, o) in done {
        files.push(f);
        parts.push(p);
        oriented.push(o);
    }
    // The 3MFs wait in `later` (their place in `files` holds no bytes yet) and are written
    // on every core while the last pictures are painted.
    let mut later: Vec<Later3mf> = Vec::new();
    // The 3MF: every part as its own object, laid out in a row with 10 mm gaps.
    let mut x = 0.0;
    let mut laid = Vec::new();
    let mut laid_shown = Vec::new();
    for o in &oriented {
        let mut m = o.mesh.clone();
        let b = m.bbox();
        let shift = DVec3::new(x - b.min.x, 0.0, 0.0);
        m.transform(DMat3::IDENTITY, shift);
        x += b.size().x + 10.0;
        laid.push((o.name.clone(), m));
        laid_shown.push(o.shown_then(DMat3::IDENTITY, shift));
    }
    later.push(Later3mf::new(
        "assembly.3mf",
        laid,
        laid_out_shot(laid_shown),
        &mut files,
    ));
    // Build plates: the parts in print orientation packed onto the bed, one 3MF each, every
    // part placed where it prints (slice with the slicer's arrange off).
    let plates = plates_of(&oriented, &project.printer, &parts, &mut files, &mut later)?;
    drop(oriented);
    // The 3MFs' models are compressed on every core while this thread paints their
    // thumbnails, then the rest of the pictures; then each package is put together.
    let shots: Vec<Option<Shot>> = later.iter_mut().map(|l| l.shot.take()).collect();
    std::thread::scope(|scope| -> Result<()> {
        let compressing = scope.spawn(|| Later3mf::models(&later));
        let thumbnails: Vec<Option<Vec<u8>>> = shots
            .into_iter()
            .map(|shot| pictures.paint(|| shot))
            .collect();
        let painted = rest_of(project, tree, &parts, plates, &mut pictures, &mut files);
        let models = compressing
            .join()
            .map_err(|_| Error::Project("writing the 3MF files failed".into()))??;
        Later3mf::package(&later, &models, &thumbnails, &mut files)?;
        painted
    })?;
    Ok(Rendered {
        files,
        parts,
        pictures_skipped: pictures.skipped,
    })
}

/// A 3MF whose objects and thumbnail's shot are known, to be written later: its bytes go
/// to `files[index]`.
struct Later3mf {
    index: usize,
    file: String,
    objects: Vec<(String, Mesh)>,
    /// The thumbnail's shot, until it is taken to be painted.
    shot: Option<Shot>,
}

impl Later3mf {
    /// Reserves `file`'s place at the end of `files`.
    fn new(
        file: &str,
        objects: Vec<(String, Mesh)>,
        shot: Shot,
        files: &mut Vec<ExportFile>,
    ) -> Later3mf {
        files.push((file.to_string(), Vec::new()));
        Later3mf {
            index: files.len() - 1,
            file: file.to_string(),
            objects,
            shot: Some(shot),
        }
    }

    /// The compressed model of every one of `later`, on every core.
    fn models(later: &[Later3mf]) -> Result<Vec<ThreeMfModel>> {
        use rayon::prelude::*;
        later
            .par_iter()
            .map(|l| {
                let objs: Vec<(String, &Mesh)> =
                    l.objects.iter().map(|(n, m)| (n.clone(), m)).collect();
                ThreeMfModel::new(&objs).map_err(|e| Error::io(&l.file, e))
            })
            .collect()
    }

    /// Each of `later` packaged from its model and thumbnail, into its place in `files`.
    fn package(
        later: &[Later3mf],
        models: &[ThreeMfModel],
        thumbnails: &[Option<Vec<u8>>],
        files: &mut [ExportFile],
    ) -> Result<()> {
        for ((l, model), thumbnail) in later.iter().zip(models).zip(thumbnails) {
            let mut c = Cursor::new(Vec::new());
            write_3mf_with(model, thumbnail.as_deref(), &mut c)
                .map_err(|e| Error::io(&l.file, e))?;
            let slot = files.get_mut(l.index).ok_or_else(|| {
                Error::Project(format!("{}: its place among the files is gone", l.file))
            })?;
            slot.1 = c.into_inner();
        }
        Ok(())
    }
}

/// Writes `later` now (thumbnails painted first, in order), into its places in `files`.
fn write_later(
    mut later: Vec<Later3mf>,
    pictures: &mut Pictures,
    files: &mut [ExportFile],
) -> Result<()> {
    let thumbnails: Vec<Option<Vec<u8>>> = later
        .iter_mut()
        .map(|l| {
            let shot = l.shot.take();
            pictures.paint(|| shot)
        })
        .collect();
    let models = Later3mf::models(&later)?;
    Later3mf::package(&later, &models, &thumbnails, files)
}

/// The assembly picture, the steps and the manifest: everything of [`render`] after the
/// plates, added to `files`.
fn rest_of(
    project: &Project,
    tree: &PartsTree,
    parts: &[ExportedPart],
    plates: Vec<ManifestPlate>,
    pictures: &mut Pictures,
    files: &mut Vec<ExportFile>,
) -> Result<()> {
    let up = crate::picture::model_up(&source_label(&project.source));
    let assembly_png = pictures.paint(|| Some(assembly_shot(tree, up)));
    // Manifest and steps.
    let file_of = |id: PartId| {
        let id = id.to_string();
        parts.iter().find(|p| p.id == id).map(|p| p.file.clone())
    };
    let mut mates = Vec::new();
    let mut steps = String::new();
    let _ = writeln!(
        steps,
        "# Assembly\n\nParts printed from `{}`.\n",
        crate::document::root_name(&project.source)
    );
    let _ = writeln!(steps, "| file | part | volume (cm³) | size in print orientation (mm) | fits |\n|---|---|---|---|---|");
    for p in parts {
        let s = p.bbox_mm.size();
        let _ = writeln!(
            steps,
            "| {} | {} | {:.1} | {:.0} × {:.0} × {:.0} | {} |",
            p.file,
            p.name,
            p.volume_mm3 / 1000.0,
            s.x,
            s.y,
            s.z,
            if p.fits { "yes" } else { "**no**" }
        );
    }
    if let Some(png) = assembly_png {
        files.push(("assembly.png".into(), png));
        let _ = writeln!(steps, "\n![The parts, exploded](assembly.png)");
    }
    let _ = writeln!(steps, "\n## Steps\n\nJoin the parts in this order (the reverse of the cutting order, smallest pieces last is also fine). In each picture the part that goes on is red.\n");
    for (k, (cut_id, out)) in tree.cuts.iter().enumerate().rev() {
        let rep = &out.info.connector;
        let n = out.info.normal;
        let owner = |positive: bool| tree.face_owner(*cut_id, positive).map(|p| p.id);
        let m1_owner = owner(false); // M1's face points along −n
        let m2_owner = owner(true);
        let (bolt, hole) = match rep.bolt_side {
            crate::connector::BoltSide::M1 => (m1_owner, m2_owner),
            crate::connector::BoltSide::M2 => (m2_owner, m1_owner),
        };
        let stud = tree
            .parts
            .get(&PartId::child(*cut_id, PartRole::Stud))
            .map(|p| p.id);
        let name = |id: &Option<PartId>| id.and_then(file_of).unwrap_or_else(|| "?".into());
        let hand = match rep.handedness {
            crate::thread::Handedness::Right => "clockwise",
            crate::thread::Handedness::Left => "counter-clockwise",
        };
        let step_no = tree.cuts.len() - k;
        match rep.kind {
            ConnectorKind::Bolt => {
                let _ = writeln!(
                    steps,
                    "{step_no}. Screw the {} bolt of **{}** into the threaded hole of **{}**: {:.1} turns {hand}.",
                    crate::connector::thread_label(rep.nominal_diameter_mm, rep.pitch_mm),
                    name(&bolt),
                    name(&hole),
                    rep.turns
                );
            }
            ConnectorKind::Stud => {
                let _ = writeln!(
                    steps,
                    "{step_no}. Screw the stud **{}** ({}) halfway into **{}**, then screw **{}** onto it: {:.1} turns {hand} each.",
                    name(&stud),
                    crate::connector::thread_label(rep.nominal_diameter_mm, rep.pitch_mm),
                    name(&m2_owner),
                    name(&m1_owner),
                    rep.turns
                );
            }
            ConnectorKind::Dowel => {
                let _ = writeln!(
                    steps,
                    "{step_no}. Push the {:.1} mm pin of **{}** into the hole of **{}** (glue it if you want it permanent).",
                    rep.nominal_diameter_mm,
                    name(&bolt),
                    name(&hole)
                );
            }
        }
        if let Some(png) = pictures.paint(|| step_shot(tree, *cut_id, up)) {
            let file = format!("step-{step_no:02}.png");
            let _ = writeln!(steps, "\n   ![Step {step_no}]({file})\n");
            files.push((file, png));
        }
        if let Some(c) = out.info.collision.as_ref().filter(|c| c.collides) {
            let _ = writeln!(
                steps,
                "   Warning: while it turns, **{}** runs into **{}** ({:.0} mm³ overlap); it was exported anyway. Re-cut with `--optimize` if it does not go in.",
                name(&m1_owner),
                name(&m2_owner),
                c.volume_mm3
            );
        }
        mates.push(Mating {
            cut_id: *cut_id,
            bolt_part: if rep.kind == ConnectorKind::Stud {
                None
            } else {
                bolt.and_then(file_of)
            },
            hole_part: if rep.kind == ConnectorKind::Stud {
                None
            } else {
                hole.and_then(file_of)
            },
            stud_part: stud.and_then(file_of),
            connector: rep.clone(),
            section_center_mm: project
                .cuts
                .iter()
                .find(|c| c.id == *cut_id)
                .map_or(out.info.center_mm, |c| c.params.section.center_mm),
            section_normal: n,
            center_mm: out.info.center_mm,
            r_inscribed_mm: out.info.r_inscribed_mm,
            r_k3m_mm: out.info.r_k3m_mm,
            screw_direction: hand,
            collision: out.info.collision.as_ref().map(|c| ManifestCollision {
                collides: c.collides,
                volume_mm3: c.volume_mm3,
                method: c.method,
            }),
        });
    }
    mates.reverse();
    let manifest = Manifest {
        generator: concat!("screwsplit ", env!("CARGO_PKG_VERSION")),
        project_version: project.version,
        source: &project.source,
        printer: &project.printer,
        parts,
        tree: tree_node(tree, PartId::Root).ok_or_else(|| {
            Error::Project("the parts tree has no root; open the model again".into())
        })?,
        mates,
        plates: plates.clone(),
    };
    plates_and_pictures_md(&mut steps, &plates, pictures);
    let json = serde_json::to_string_pretty(&manifest)
        .map_err(|e| Error::Project(format!("cannot write assembly.json: {e}")))?;
    files.push(("assembly.json".into(), json.into_bytes()));
    files.push(("ASSEMBLY.md".into(), steps.into_bytes()));
    Ok(())
}

/// Packs the oriented parts onto plates of `printer`'s bed ([`crate::arrange`]) and, for
/// each plate, reserves `plate-NN.3mf`'s place in `files` and adds it to `later` (written
/// by [`Later3mf`]), each part moved to its place on the bed (turned a
/// quarter turn about z where the packing turned it, exactly: the turn swaps x and y).
fn plates_of(
    oriented: &[Oriented],
    printer: &PrinterSettings,
    parts: &[ExportedPart],
    files: &mut Vec<ExportFile>,
    later: &mut Vec<Later3mf>,
) -> Result<Vec<ManifestPlate>> {
    use crate::arrange::{arrange, PLATE_EDGE_MM, PLATE_SPACING_MM};
    let [bw, bd, _] = printer.build_volume_mm;
    let footprints: Vec<DVec2> = oriented
        .iter()
        .map(|o| {
            let s = o.mesh.bbox().size();
            DVec2::new(s.x, s.y)
        })
        .collect();
    let quarter = DMat3::from_cols(DVec3::Y, -DVec3::X, DVec3::Z);
    let mut out = Vec::new();
    for (k, plate) in arrange(
        &footprints,
        DVec2::new(bw, bd),
        PLATE_SPACING_MM,
        PLATE_EDGE_MM,
    )
    .iter()
    .enumerate()
    {
        let file = format!("plate-{:02}.3mf", k + 1);
        let mut placed = Vec::new();
        let mut shown = Vec::new();
        let mut list = Vec::new();
        for it in &plate.items {
            let o = &oriented[it.item];
            let mut m = o.mesh.clone();
            let turn = if it.rotated { quarter } else { DMat3::IDENTITY };
            m.transform(turn, DVec3::ZERO);
            let b = m.bbox();
            let shift = DVec3::new(it.min_mm.x - b.min.x, it.min_mm.y - b.min.y, -b.min.z);
            m.transform(DMat3::IDENTITY, shift);
            placed.push((o.name.clone(), m));
            shown.push(o.shown_then(turn, shift));
            list.push(ManifestPlaced {
                part: parts[it.item].file.clone(),
                min_mm: it.min_mm,
                rotated: it.rotated,
                oversize: it.oversize,
            });
        }
        later.push(Later3mf::new(&file, placed, laid_out_shot(shown), files));
        out.push(ManifestPlate { file, parts: list });
    }
    Ok(out)
}

/// The "## Plates" list of a folder's Markdown (each plate's file and parts, an oversize
/// part flagged), then why the pictures were skipped, if they were.
fn plates_and_pictures_md(md: &mut String, plates: &[ManifestPlate], pictures: &Pictures) {
    let _ = writeln!(md, "\n## Plates\n");
    for (k, p) in plates.iter().enumerate() {
        let names: Vec<&str> = p.parts.iter().map(|x| x.part.as_str()).collect();
        let _ = writeln!(
            md,
            "{}. `{}`: {}{}",
            k + 1,
            p.file,
            names.join(", "),
            if p.parts.iter().any(|x| x.oversize) {
                " (larger than the bed: cut it further)"
            } else {
                ""
            }
        );
    }
    if let Some(why) = &pictures.skipped {
        let _ = writeln!(md, "\nPictures were skipped: {why}.");
    }
}

/// A leaf in print orientation: its name, the oriented mesh the files get, and how the
/// pictures show it (its own mesh and the orientation's pose).
struct Oriented {
    name: String,
    mesh: Mesh,
    shown: ShotItem,
}

impl Oriented {
    /// How a picture shows the part moved further by `p ↦ rotation · p + offset_mm`.
    fn shown_then(&self, rotation: DMat3, offset_mm: DVec3) -> ShotItem {
        ShotItem {
            pose: self.shown.pose.then(rotation, offset_mm),
            ..self.shown.clone()
        }
    }
}

/// The source as [`crate::picture::model_up`] reads it: the demo's argument or the file's
/// path.
fn source_label(source: &crate::document::SourceModel) -> String {
    match (&source.builtin, &source.path) {
        (Some(_), _) => crate::open::DEMO_ARG.to_string(),
        (None, Some(p)) => p.display().to_string(),
        (None, None) => String::new(),
    }
}

/// The file every export folder holds: the names of the files that export wrote (JSON),
/// so a later export knows which files it may replace.
pub const MARKER: &str = ".screwsplit-export";

/// What an export must not touch, and whether it may write beside files it did not write.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ExportGuard {
    /// Files the folder must not be or hold (the source model, the project being run,
    /// the project being saved): the export is refused.
    pub protect: Vec<PathBuf>,
    /// Write into a folder that holds files an export did not write: they are kept, and
    /// files with the export's names are replaced (`--force`). Without it such a folder
    /// is refused and nothing in it is touched.
    pub force: bool,
}

#[derive(Serialize, serde::Deserialize, Default)]
struct Marker {
    files: Vec<String>,
}

/// The files the marker in `out` says an export wrote (empty without a marker).
fn marked_files(out: &Path) -> Vec<String> {
    std::fs::read(out.join(MARKER))
        .ok()
        .and_then(|b| serde_json::from_slice::<Marker>(&b).ok())
        .map(|m| m.files)
        .unwrap_or_default()
}

/// The entries of `out` an earlier export did not write (by its marker); none when `out`
/// does not exist.
fn foreign_entries(out: &Path) -> Result<Vec<String>> {
    let Ok(entries) = std::fs::read_dir(out) else {
        return Ok(Vec::new());
    };
    let ours = marked_files(out);
    let mut foreign = Vec::new();
    for e in entries {
        let e = e.map_err(|err| Error::io(out, err))?;
        let name = e.file_name().to_string_lossy().into_owned();
        let is_file = e.file_type().map(|t| t.is_file()).unwrap_or(false);
        if !is_file || (name != MARKER && !ours.contains(&name)) {
            foreign.push(name);
        }
    }
    foreign.sort();
    Ok(foreign)
}

/// `p` made absolute and canonical as far as it exists (a file about to be written, or a
/// folder about to be made, has no canonical path of its own).
fn resolved(p: &Path) -> Option<PathBuf> {
    let abs = std::path::absolute(p).ok()?;
    let mut existing = abs.as_path();
    let mut rest = Vec::new();
    loop {
        if let Ok(c) = existing.canonicalize() {
            return Some(rest.iter().rev().fold(c, |acc, part| acc.join(part)));
        }
        rest.push(existing.file_name()?.to_os_string());
        existing = existing.parent()?;
    }
}

/// Refuses an output folder that is, or holds, a protected file.
fn refuse_protected(out: &Path, protect: &[PathBuf]) -> Result<()> {
    let Some(dir) = resolved(out) else {
        return Ok(());
    };
    for p in protect {
        if resolved(p).is_some_and(|c| c.starts_with(&dir)) {
            return Err(Error::Project(format!(
                "the output folder {} holds {}, which the export would replace or delete; choose another folder",
                crate::error::short_path(out),
                crate::error::short_path(p)
            )));
        }
    }
    Ok(())
}

/// Checks that `out` may receive an export under `guard` (see [`export_folder`]) without
/// writing anything: the CLI asks before it computes. Returns the entries of `out` an
/// export did not write (non-empty only with `guard.force`).
pub fn check_folder(out: &Path, guard: &ExportGuard) -> Result<Vec<String>> {
    if out.exists() && !out.is_dir() {
        return Err(Error::Project(format!(
            "{} exists and is not a folder; give a folder for the parts",
            crate::error::short_path(out)
        )));
    }
    refuse_protected(out, &guard.protect)?;
    let foreign = foreign_entries(out)?;
    if !foreign.is_empty() && !guard.force {
        return Err(Error::Project(format!(
            "the output folder {} holds {}{}, which screwsplit did not write; export to a new or empty folder, or add --force to write the parts beside them (nothing there is deleted)",
            crate::error::short_path(out),
            crate::error::quote(&foreign[0]),
            if foreign.len() > 1 {
                format!(" and {} more", foreign.len() - 1)
            } else {
                String::new()
            }
        )));
    }
    Ok(foreign)
}

/// Writes the export folder `out`. A new or empty folder, or one only an earlier export
/// wrote (by its [`MARKER`]), is written atomically: everything goes to a sibling temp
/// folder that then replaces `out`. A folder holding anything else is refused unless
/// `guard.force`, which writes the export's files into it one by one (each atomically),
/// keeping everything else. A folder that is or holds a protected file is always refused.
/// `painter` paints the pictures ([`render`]).
pub fn export_folder(
    project: &Project,
    tree: &PartsTree,
    out: &Path,
    guard: &ExportGuard,
    painter: Option<&mut dyn Painter>,
) -> Result<ExportSummary> {
    check_folder(out, guard)?;
    let Rendered {
        files,
        parts,
        pictures_skipped,
    } = render(project, tree, painter)?;
    write_files(out, guard, files)?;
    Ok(ExportSummary {
        folder: out.to_path_buf(),
        parts,
        pictures_skipped,
    })
}

/// Writes `files` and the [`MARKER`] that lists them into the export folder `out`, by the
/// rules of [`export_folder`] (atomic replacement of a folder of our own; `guard.force`
/// writes beside other files; a protected file is never touched).
pub fn write_files(out: &Path, guard: &ExportGuard, mut files: Vec<ExportFile>) -> Result<()> {
    let foreign = check_folder(out, guard)?;
    let marker = Marker {
        files: files.iter().map(|(f, _)| f.clone()).collect(),
    };
    let marker = serde_json::to_vec_pretty(&marker)
        .map_err(|e| Error::Project(format!("cannot write {MARKER}: {e}")))?;
    files.push((MARKER.into(), marker));
    if foreign.is_empty() {
        replace_folder(out, &files)
    } else {
        write_beside(out, &files)
    }
}

/// Writes the fit-test coupon's folder (SPEC's parts folder, for a coupon): one STL per
/// part in print orientation (the bolt standing up on its plate, the hole opening up),
/// the parts packed onto `printer`'s bed as `plate-NN.3mf` (thumbnails by `painter`),
/// `coupon.json` and `COUPON.md`, which says which notches mean which clearance and how
/// to use it. The folder rules are [`export_folder`]'s.
pub fn export_coupon(
    coupon: &crate::coupon::Coupon,
    printer: &PrinterSettings,
    out: &Path,
    guard: &ExportGuard,
    painter: Option<&mut dyn Painter>,
) -> Result<ExportSummary> {
    check_folder(out, guard)?;
    let mut pictures = Pictures::new(painter, NO_PAINTER);
    let tol = Tolerances::default();
    let mut files = Vec::new();
    let mut parts = Vec::new();
    let mut oriented = Vec::new();
    for (i, p) in coupon.parts.iter().enumerate() {
        let flip = match p.role {
            crate::coupon::CouponRole::Bolt => DMat3::from_rotation_x(std::f64::consts::PI),
            crate::coupon::CouponRole::Hole => DMat3::IDENTITY,
        };
        let mut m = p.mesh.clone();
        m.transform(flip, DVec3::ZERO);
        let b = m.bbox();
        let t = DVec3::new(-b.center().x, -b.center().y, -b.min.z);
        m.transform(DMat3::IDENTITY, t);
        let rep = MeshReport::of(&m, false, &tol);
        let file = format!("{:02}-{}.stl", i + 1, p.name);
        let mut buf = Vec::new();
        write_stl(&m, &mut buf).map_err(|e| Error::io(&file, e))?;
        files.push((file.clone(), buf));
        let bbox = m.bbox();
        parts.push(ExportedPart {
            file,
            id: p.name.clone(),
            name: p.name.clone(),
            kind: PartKind::Piece,
            volume_mm3: rep.signed_volume_mm3,
            triangles: rep.triangles,
            closed: rep.is_closed_manifold(),
            bbox_mm: bbox,
            fits: fits(bbox.size(), printer),
            placement: PrintPlacement {
                rule: match p.role {
                    crate::coupon::CouponRole::Bolt => "bolt up, axis vertical",
                    crate::coupon::CouponRole::Hole => "hole up, axis vertical",
                },
                rotation: flip.transpose().to_cols_array_2d(),
                translation_mm: t,
            },
        });
        let mesh = std::sync::Arc::new(p.mesh.clone());
        oriented.push(Oriented {
            name: p.name.clone(),
            mesh: m,
            shown: ShotItem {
                key: mesh.key(),
                mesh,
                pose: Pose {
                    rotation: flip,
                    offset_mm: t,
                },
                color: palette(p.pair),
            },
        });
    }
    let mut later = Vec::new();
    let plates = plates_of(&oriented, printer, &parts, &mut files, &mut later)?;
    write_later(later, &mut pictures, &mut files)?;
    let mut md = String::new();
    let d = coupon
        .pairs
        .first()
        .map_or(0.0, |p| p.connector.nominal_diameter_mm);
    let pitch = coupon.pairs.first().map_or(0.0, |p| p.connector.pitch_mm);
    let _ = writeln!(
        md,
        "# Fit-test coupon, {}\n\nPrint this before a big model, with the settings you will print it with. Screw each bolt into the hole with the same number of notches. Take the smallest clearance that screws in smoothly by hand, all the way, and set it as the project's default clearance (`--clearance`, or Printer → Default clearance in the editor).\n",
        crate::connector::thread_label(d, pitch)
    );
    let _ = writeln!(
        md,
        "| notches | clearance (mm) | bolt | hole | thread length (mm) |\n|---|---|---|---|---|"
    );
    for (k, pair) in coupon.pairs.iter().enumerate() {
        let file = |role| {
            coupon
                .parts
                .iter()
                .zip(&parts)
                .find(|(c, _)| c.pair == k && c.role == role)
                .map_or("?", |(_, e)| e.file.as_str())
        };
        let _ = writeln!(
            md,
            "| {} | {:.2} | {} | {} | {:.1} |",
            pair.notches,
            pair.clearance_mm,
            file(crate::coupon::CouponRole::Bolt),
            file(crate::coupon::CouponRole::Hole),
            pair.connector.length_mm
        );
    }
    plates_and_pictures_md(&mut md, &plates, &pictures);
    #[derive(Serialize)]
    struct CouponManifest<'a> {
        generator: &'static str,
        printer: &'a PrinterSettings,
        pairs: &'a [crate::coupon::CouponPair],
        parts: &'a [ExportedPart],
        plates: &'a [ManifestPlate],
    }
    let json = serde_json::to_string_pretty(&CouponManifest {
        generator: concat!("screwsplit ", env!("CARGO_PKG_VERSION")),
        printer,
        pairs: &coupon.pairs,
        parts: &parts,
        plates: &plates,
    })
    .map_err(|e| Error::Project(format!("cannot write coupon.json: {e}")))?;
    files.push(("coupon.json".into(), json.into_bytes()));
    files.push(("COUPON.md".into(), md.into_bytes()));
    write_files(out, guard, files)?;
    Ok(ExportSummary {
        folder: out.to_path_buf(),
        parts,
        pictures_skipped: pictures.skipped,
    })
}

/// Writes `files` into a sibling temp folder that then replaces `out` (which holds only
/// an earlier export's files, if it exists).
fn replace_folder(out: &Path, files: &[(String, Vec<u8>)]) -> Result<()> {
    let parent = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
    let name = out
        .file_name()
        .and_then(|s| s.to_str())
        .unwrap_or("parts")
        .to_string();
    let tmp = parent.join(format!(".{name}.tmp-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir(&tmp).map_err(|e| Error::io(&tmp, e))?;
    let write_all = || -> Result<()> {
        for (f, bytes) in files {
            let p = tmp.join(f);
            std::fs::write(&p, bytes).map_err(|e| Error::io(&p, e))?;
        }
        Ok(())
    };
    if let Err(e) = write_all() {
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e);
    }
    if out.exists() {
        let old = parent.join(format!(".{name}.old-{}", std::process::id()));
        std::fs::rename(out, &old).map_err(|e| Error::io(out, e))?;
        if let Err(e) = std::fs::rename(&tmp, out) {
            let _ = std::fs::rename(&old, out);
            let _ = std::fs::remove_dir_all(&tmp);
            return Err(Error::io(out, e));
        }
        let _ = std::fs::remove_dir_all(&old);
    } else {
        std::fs::rename(&tmp, out).map_err(|e| Error::io(out, e))?;
    }
    Ok(())
}

/// Writes `files` into `out` beside what is there (`--force`): each file atomically, then
/// the files the previous marker lists that this export no longer writes (an earlier
/// export's parts) are removed. Nothing else is deleted.
fn write_beside(out: &Path, files: &[(String, Vec<u8>)]) -> Result<()> {
    let before = marked_files(out);
    for (f, bytes) in files {
        crate::document::write_atomic(&out.join(f), bytes)?;
    }
    for old in before {
        let still = files.iter().any(|(f, _)| *f == old);
        // Only plain names an export writes (never a path out of the folder).
        if !still && !old.contains(['/', '\\']) && old != ".." {
            let _ = std::fs::remove_file(out.join(&old));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tree::CutFace;

    /// A box `size` with its min corner at the origin, outward-oriented.
    fn cuboid(size: DVec3) -> Mesh {
        let positions = (0..8)
            .map(|i| {
                DVec3::new(
                    if i & 1 == 0 { 0.0 } else { size.x },
                    if i & 2 == 0 { 0.0 } else { size.y },
                    if i & 4 == 0 { 0.0 } else { size.z },
                )
            })
            .collect();
        let triangles = vec![
            [0, 2, 1],
            [1, 2, 3],
            [4, 5, 6],
            [5, 7, 6],
            [0, 1, 4],
            [1, 5, 4],
            [2, 6, 3],
            [3, 6, 7],
            [0, 4, 2],
            [2, 4, 6],
            [1, 3, 5],
            [3, 7, 5],
        ];
        Mesh {
            positions,
            triangles,
        }
    }

    fn face(outward: DVec3, area_mm2: f64, feature: FaceFeature) -> CutFace {
        CutFace {
            cut_id: CutId(1),
            outward,
            center_mm: DVec3::ZERO,
            probe_mm: DVec3::ZERO,
            area_mm2,
            feature,
        }
    }

    #[test]
    fn a_bolt_part_too_wide_standing_up_lies_on_its_other_cut_face() {
        // 225 × 139 × 217 mm, the bolt on top: standing bolt up it is 225 mm wide, more
        // than a 220 mm bed; lying on its hole face (+x) it is 217 × 139 × 225.
        let mesh = cuboid(DVec3::new(225.0, 139.0, 217.0));
        assert!(
            crate::mesh::report::MeshReport::of(&mesh, false, &Tolerances::default())
                .is_closed_manifold()
        );
        let part = Part {
            id: PartId::Root,
            name: "middle".into(),
            key: mesh.key(),
            mesh: std::sync::Arc::new(mesh),
            parent: None,
            children: Vec::new(),
            kind: PartKind::Piece,
            faces: vec![
                face(DVec3::Z, 225.0 * 139.0, FaceFeature::Bolt),
                face(DVec3::X, 139.0 * 217.0, FaceFeature::ThreadedHole),
            ],
            axis: None,
        };
        let (m, p) = print_orientation(&part);
        assert_eq!(p.rule, "bolt up, axis vertical");
        assert!(!fits(m.bbox().size(), &PrinterSettings::default()));
        let (m, p) = print_orientation_for(&part, [220.0, 220.0, 250.0]);
        assert_eq!(
            p.rule,
            "lies on a cut face (bolt up does not fit the printer)"
        );
        let s = m.bbox().size();
        assert!(
            (s.z - 225.0).abs() < 1e-9 && m.bbox().min.z.abs() < 1e-9,
            "{s}"
        );
        assert!(fits(s, &PrinterSettings::default()));
        // A printer where bolt up fits keeps bolt up.
        let (_, p) = print_orientation_for(&part, [300.0, 300.0, 300.0]);
        assert_eq!(p.rule, "bolt up, axis vertical");
    }
}
