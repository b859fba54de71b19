//! The command line (SPEC §6): `info`, `cut`, `run`. Errors are one line on stderr and a
//! non-zero exit code.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use serde_json::json;

use std::collections::BTreeMap;

use screwsplit_core::center::CenterMethod;
use screwsplit_core::collision::CollisionMethod;
use screwsplit_core::connector::{ConnectorKind, ConnectorSpec};
use screwsplit_core::contour::Section;
use screwsplit_core::coupon::CouponSpec;
use screwsplit_core::document::PrinterSettings;
use screwsplit_core::document::{self, Command, Evaluator, Project, Scaling, Session};
use screwsplit_core::export;
use screwsplit_core::ids::CutId;
use screwsplit_core::mesh::report::MeshReport;
use screwsplit_core::optimize::{self, FoundBy, OptimizeSettings, Optimized};
use screwsplit_core::picture::{Painter, Unavailable};
use screwsplit_core::pipeline::{CutParams, SegmentationMethod};
use screwsplit_core::progress::Progress;
use screwsplit_core::tolerance::Tolerances;
use screwsplit_render::picture::ThreadPainter;
use std::cell::RefCell;

use screwsplit_core::{demo, limits, open};

/// screwsplit: split a 3D model too large for your printer into parts that screw together.
#[derive(Parser, Debug)]
#[command(name = "screwsplit", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Option<Cmd>,
}

#[derive(clap::Args, Debug, Clone)]
struct ScaleArgs {
    /// Scale uniformly about the origin so the largest extent is MM millimetres.
    #[arg(
        long,
        value_name = "MM",
        conflicts_with = "scale",
        allow_hyphen_values = true,
        value_parser = ranged(limits::SCALE_TO_MM)
    )]
    scale_to: Option<f64>,
    /// Scale uniformly about the origin by F.
    #[arg(long, value_name = "F", allow_hyphen_values = true, value_parser = ranged(limits::SCALE))]
    scale: Option<f64>,
    /// Also run the repairs that change the shape: fill holes and resolve
    /// self-intersections (the lossless fixes always run).
    #[arg(long)]
    repair: bool,
    /// Rebuild the model as the solid its surface encloses (generalized winding number),
    /// at VOXELS along the longest side (default 128): for triangle soups and overlapping
    /// shells no local repair can close.
    #[arg(
        long,
        value_name = "VOXELS",
        num_args = 0..=1,
        default_missing_value = "128",
        allow_hyphen_values = true,
        value_parser = solidify_voxels
    )]
    solidify: Option<usize>,
}

/// A clap value parser for a number in `range` (the one check of `crate::limits`).
fn ranged(range: limits::Range) -> impl Fn(&str) -> std::result::Result<f64, String> + Clone {
    move |s: &str| {
        let v: f64 = s
            .trim()
            .parse()
            .map_err(|_| format!("{} is not a number", screwsplit_core::error::quote(s)))?;
        range.check(v).map_err(|e| e.to_string())
    }
}

fn voxel_count(
    s: &str,
    range: std::ops::RangeInclusive<usize>,
    what: &str,
) -> std::result::Result<usize, String> {
    let v: i64 = s
        .trim()
        .parse()
        .map_err(|_| format!("{} is not a whole number", screwsplit_core::error::quote(s)))?;
    let v = usize::try_from(v).map_err(|_| {
        format!(
            "{what} {v} is out of range; give {} to {} voxels along the longest side",
            range.start(),
            range.end()
        )
    })?;
    limits::voxels(v, range, what).map_err(|e| e.to_string())
}

fn thread_size(s: &str) -> std::result::Result<f64, String> {
    limits::parse_thread_size(s).map_err(|e| e.to_string())
}

/// A list of clearances, mm (one clap value).
#[derive(Clone, Debug)]
struct Clearances(Vec<f64>);

fn clearances(s: &str) -> std::result::Result<Clearances, String> {
    limits::parse_clearances(s)
        .map(Clearances)
        .map_err(|e| e.to_string())
}

fn paper_voxels(s: &str) -> std::result::Result<usize, String> {
    voxel_count(s, limits::VOXELS, "--voxels")
}

fn solidify_voxels(s: &str) -> std::result::Result<usize, String> {
    voxel_count(s, limits::SOLIDIFY_VOXELS, "--solidify")
}

/// How a cut's parts are joined, and the screwing check (`cut` and `fit`).
#[derive(clap::Args, Debug, Clone)]
struct JointArgs {
    /// Which centre carries the bolt.
    #[arg(long, value_enum, default_value_t = CenterArg::Inscribed)]
    center: CenterArg,
    /// Radial clearance between bolt and hole, mm (0–2).
    #[arg(long, value_name = "MM", allow_hyphen_values = true, value_parser = ranged(limits::CLEARANCE_MM))]
    clearance: Option<f64>,
    /// Bolt radius over inscribed radius (0.2–0.8).
    #[arg(long, value_name = "K", allow_hyphen_values = true, value_parser = ranged(limits::BOLT_RATIO))]
    bolt_ratio: Option<f64>,
    /// Thread pitch, mm (0.5–10; default: ISO coarse, at least 1.5).
    #[arg(long, value_name = "MM", allow_hyphen_values = true, value_parser = ranged(limits::PITCH_MM))]
    pitch: Option<f64>,
    /// Thread engagement length, mm (2–200; default 1.5 × diameter, at most 40).
    #[arg(long, value_name = "MM", allow_hyphen_values = true, value_parser = ranged(limits::LENGTH_MM))]
    length: Option<f64>,
    /// Least wall around the hole, mm (0–20; default 1.2).
    #[arg(long, value_name = "MM", allow_hyphen_values = true, value_parser = ranged(limits::MIN_WALL_MM))]
    min_wall: Option<f64>,
    /// What joins the parts.
    #[arg(long, value_enum, default_value_t = ConnectorArg::Bolt)]
    connector: ConnectorArg,
    /// The screwing collision check: the fast revolve check, the paper's swept volume,
    /// or none.
    #[arg(long, value_enum, default_value_t = CollisionArg::Revolve)]
    collision: CollisionArg,
}

impl JointArgs {
    /// The connector asked for.
    fn spec(&self) -> ConnectorSpec {
        let mut spec = ConnectorSpec::default();
        if let Some(c) = self.clearance {
            spec.clearance_mm = c;
        }
        if let Some(k) = self.bolt_ratio {
            spec.bolt_ratio = k;
        }
        if let Some(w) = self.min_wall {
            spec.min_wall_mm = w;
        }
        spec.pitch_mm = self.pitch;
        spec.length_mm = self.length;
        spec.kind = match self.connector {
            ConnectorArg::Bolt => ConnectorKind::Bolt,
            ConnectorArg::Stud => ConnectorKind::Stud,
            ConnectorArg::Dowel => ConnectorKind::Dowel,
        };
        spec
    }
    fn center(&self) -> CenterMethod {
        match self.center {
            CenterArg::Inscribed => CenterMethod::Inscribed,
            CenterArg::K3m => CenterMethod::K3m,
        }
    }
    fn collision(&self) -> CollisionMethod {
        match self.collision {
            CollisionArg::Revolve => CollisionMethod::Revolve,
            CollisionArg::Swept => CollisionMethod::Swept,
            CollisionArg::Off => CollisionMethod::Off,
        }
    }
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// Print a mesh report: counts, defects, genus, volume, bounding box.
    Info {
        /// The model (OBJ, STL, PLY), or @demo for the embedded bear.
        model: String,
        #[command(flatten)]
        scale: ScaleArgs,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Cut a model with one or more sections and export a parts folder.
    Cut {
        /// The model (OBJ, STL, PLY), or @demo for the embedded bear.
        model: String,
        /// CX,CY,CZ,NX,NY,NZ[,RADIUS] in mm after scaling; the normal points into the piece
        /// to cut off. Repeat for several cuts, applied in order.
        #[arg(
            long = "section",
            value_name = "C,N[,R]",
            required = true,
            allow_hyphen_values = true
        )]
        sections: Vec<String>,
        #[command(flatten)]
        scale: ScaleArgs,
        #[command(flatten)]
        joint: JointArgs,
        /// How to split: our exact cut, or the paper's voxel bounding volume + Booleans.
        #[arg(long, value_enum, default_value_t = MethodArg::Exact)]
        method: MethodArg,
        /// Voxels along the longest side for --method paper (8–256, default 96).
        #[arg(long, value_name = "N", allow_hyphen_values = true, value_parser = paper_voxels)]
        voxels: Option<usize>,
        /// Replace each section that collides by the nearest collision-free one (the
        /// paper's rotation steps, then a search around it).
        #[arg(long)]
        optimize: bool,
        #[command(flatten)]
        folder: FolderArgs,
        /// Also save the project here (.screwsplit): a new file or an earlier project,
        /// never the model or a file inside --out.
        #[arg(long, value_name = "FILE")]
        save: Option<PathBuf>,
        /// Print one JSON object on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Split to fit: plan the cuts that make every part fit the printer, each joined by a
    /// thread (a dowel only where none fits) and screwing out freely, and export the parts.
    Fit {
        /// The model (OBJ, STL, PLY), or @demo for the embedded bear.
        model: String,
        /// The build volume, WxDxH mm (x and y on the bed, z up).
        #[arg(long, value_name = "WxDxH", default_value = "220x220x250")]
        printer: String,
        /// The most parts the plan may have (1–200; default: twice the model's box divided
        /// into printer-sized blocks, at least 24).
        #[arg(long, value_name = "N")]
        max_parts: Option<usize>,
        /// The least distance from a part to the build volume's walls, mm (0–10).
        #[arg(long, value_name = "MM", default_value_t = screwsplit_core::plan::DEFAULT_MARGIN_MM)]
        margin: f64,
        #[command(flatten)]
        scale: ScaleArgs,
        #[command(flatten)]
        joint: JointArgs,
        #[command(flatten)]
        folder: FolderArgs,
        /// Also save the project here (.screwsplit): a new file or an earlier project,
        /// never the model or a file inside --out.
        #[arg(long, value_name = "FILE")]
        save: Option<PathBuf>,
        /// Print one JSON object on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Time every stage of a cut by the paper's method and by ours, beside the paper's
    /// Table 1 (median of N runs).
    Bench {
        /// Models: @demo, @demo:N (the demo subdivided N times, 4^N × 27.6k triangles), or
        /// a file (give --section). Default: @demo and @demo:2 (442k triangles) for the
        /// stage table, and @demo:1 (110k) and @demo:2 for click placement.
        models: Vec<String>,
        /// The section for file models (CX,CY,CZ,NX,NY,NZ[,R]); the demo uses its arm.
        #[arg(long, value_name = "C,N[,R]", allow_hyphen_values = true)]
        section: Option<String>,
        /// Runs per stage.
        #[arg(long, default_value_t = 5)]
        runs: usize,
        /// Voxels along the longest side for the paper's bounding volume (8–256).
        #[arg(long, default_value_t = screwsplit_core::paper::DEFAULT_RESOLUTION, value_parser = paper_voxels)]
        voxels: usize,
        /// Also plan split to fit on each model up to 200k triangles, into 220×220×250 and
        /// 180×180×180 mm, beside the planes-only (Chopper-style) search (one run each:
        /// seconds to a minute per model).
        #[arg(long)]
        fit: bool,
        /// Print one JSON object instead of the table.
        #[arg(long)]
        json: bool,
    },
    /// Write a fit-test coupon: for each clearance a short bolt on a plate and its
    /// threaded hole in a block, marked by notches (1 for the first clearance, 2 for the
    /// next, …). Print it first and set the clearance that screws smoothly as --clearance.
    Coupon {
        /// The thread size.
        #[arg(long, value_name = "M", default_value = "M12", value_parser = thread_size)]
        size: f64,
        /// The clearances to try, mm, comma-separated (1–8 of them, each 0–2).
        #[arg(long, value_name = "LIST", default_value = "0.1,0.2,0.3,0.4", value_parser = clearances)]
        clearances: Clearances,
        /// Smallest pitch the printer prints, mm.
        #[arg(long, value_name = "MM", value_parser = ranged(limits::MIN_PITCH_MM))]
        min_pitch: Option<f64>,
        /// The build volume, WxDxH mm (the plates are packed onto its bed).
        #[arg(long, value_name = "WxDxH", default_value = "220x220x250")]
        printer: String,
        #[command(flatten)]
        folder: FolderArgs,
        /// Print one JSON object on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Recompute a saved project and export its parts folder.
    Run {
        /// The project file.
        project: PathBuf,
        #[command(flatten)]
        folder: FolderArgs,
        /// Print one JSON object on stdout.
        #[arg(long)]
        json: bool,
    },
}

#[derive(ValueEnum, Clone, Copy, Debug)]
enum CenterArg {
    Inscribed,
    K3m,
}

#[derive(ValueEnum, Clone, Copy, Debug)]
enum MethodArg {
    Exact,
    Paper,
}

#[derive(ValueEnum, Clone, Copy, Debug)]
enum CollisionArg {
    Revolve,
    Swept,
    Off,
}

#[derive(ValueEnum, Clone, Copy, Debug)]
enum ConnectorArg {
    Bolt,
    Stud,
    Dowel,
}

/// Runs the command line with `args` (including the program name); returns the exit code.
pub fn run(args: &[String], out: &mut dyn Write, err: &mut dyn Write) -> i32 {
    let cli = match Cli::try_parse_from(args) {
        Ok(c) => c,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) {
                let _ = write!(out, "{e}");
                return 0;
            }
            // clap's message spans lines; keep the first, and the next when the first
            // ends in a colon (it names what is missing).
            let text = e.to_string();
            let mut lines = text.lines().map(str::trim).filter(|l| !l.is_empty());
            let mut first = lines
                .next()
                .unwrap_or("bad arguments")
                .trim_start_matches("error: ")
                .to_string();
            if first.ends_with(':') {
                first = format!("{first} {}", lines.next().unwrap_or(""));
            }
            let _ = writeln!(err, "screwsplit: {first}; see screwsplit --help");
            return 2;
        }
    };
    let result = match cli.command {
        None => {
            let _ = writeln!(
                out,
                "Run screwsplit with no arguments (or with a model or project file) to open the editor, or use a subcommand:\n  screwsplit info MODEL\n  screwsplit cut MODEL --section CX,CY,CZ,NX,NY,NZ[,R] --out DIR\n  screwsplit fit MODEL [--printer 220x220x250] --out DIR\n  screwsplit run PROJECT.screwsplit --out DIR\nTry: screwsplit cut @demo --section 85,45,5,1,0,0 --out bear-parts"
            );
            Ok(())
        }
        Some(Cmd::Info { model, scale, json }) => info(&model, &scale, json, out, err),
        Some(Cmd::Cut {
            model,
            sections,
            scale,
            joint,
            method,
            voxels,
            optimize,
            folder,
            save,
            json,
        }) => {
            let settings = CutSettings {
                center: joint.center(),
                spec: joint.spec(),
                method: match method {
                    MethodArg::Exact => SegmentationMethod::Exact,
                    MethodArg::Paper => SegmentationMethod::Paper,
                },
                voxels,
                collision: joint.collision(),
                optimize,
            };
            let outputs = folder.outputs(save);
            cut(
                &model, &sections, &scale, &settings, &outputs, json, out, err,
            )
        }
        Some(Cmd::Fit {
            model,
            printer,
            max_parts,
            margin,
            scale,
            joint,
            folder,
            save,
            json,
        }) => {
            let outputs = folder.outputs(save);
            let ask = FitAsk {
                printer: &printer,
                max_parts,
                margin_mm: margin,
            };
            fit(&model, &scale, &joint, ask, &outputs, json, out, err)
        }
        Some(Cmd::Bench {
            models,
            section,
            runs,
            voxels,
            fit,
            json,
        }) => bench(&models, section.as_deref(), runs, voxels, fit, json, out),
        Some(Cmd::Coupon {
            size,
            clearances,
            min_pitch,
            printer,
            folder,
            json,
        }) => {
            let outputs = folder.outputs(None);
            let spec = CouponSpec {
                nominal_diameter_mm: size,
                clearances_mm: clearances.0,
                min_pitch_mm: min_pitch.unwrap_or(CouponSpec::default().min_pitch_mm),
                ..CouponSpec::default()
            };
            coupon(&spec, &printer, &outputs, json, out, err)
        }
        Some(Cmd::Run {
            project,
            folder,
            json,
        }) => {
            let outputs = folder.outputs(None);
            run_project(&project, &outputs, json, out, err)
        }
    };
    match result {
        Ok(()) => 0,
        Err(e) => {
            let msg = format!("{e:#}").replace('\n', " ");
            let _ = writeln!(err, "screwsplit: {msg}");
            1
        }
    }
}

/// True when `arg` names a command-line subcommand (else `screwsplit ARG` opens the editor
/// on the model or project ARG).
pub fn is_subcommand(arg: &str) -> bool {
    SUBCOMMANDS.contains(&arg)
}

/// What `screwsplit WORD` says when WORD is neither a file nor a subcommand (most likely
/// a mistyped subcommand); `None` when WORD opens in the editor.
pub fn unknown_word(word: &str) -> Option<String> {
    if word.starts_with('@')
        || word.starts_with('-')
        || is_subcommand(word)
        || Path::new(word).exists()
    {
        return None;
    }
    Some(format!(
        "{}: no such file or subcommand; the subcommands are {} (see screwsplit --help)",
        screwsplit_core::error::quote(word),
        SUBCOMMANDS.join(", ")
    ))
}

/// The command line's subcommands.
pub const SUBCOMMANDS: [&str; 7] = ["info", "cut", "fit", "coupon", "run", "bench", "help"];

fn scaling(s: &ScaleArgs, is_demo: bool) -> Result<Scaling> {
    Ok(match (s.scale_to, s.scale) {
        (Some(mm), _) if mm > 0.0 && mm.is_finite() => Scaling::MaxExtent(mm),
        (Some(mm), _) => bail!("--scale-to {mm} is not a positive size in mm"),
        (None, Some(f)) if f > 0.0 && f.is_finite() => Scaling::Factor(f),
        (None, Some(f)) => bail!("--scale {f} is not a positive factor"),
        (None, None) if is_demo => Scaling::MaxExtent(demo::HEIGHT_MM),
        (None, None) => Scaling::None,
    })
}

fn load_model(
    model: &str,
    s: &ScaleArgs,
) -> Result<(screwsplit_core::Mesh, document::SourceModel)> {
    let sc = scaling(s, open::demo_subdivisions(model)?.is_some())?;
    let (mesh, mut source) = open::load_model(model, Some(sc), s.repair)?;
    source.solidify_voxels = s.solidify;
    Ok((mesh, source))
}

fn info(
    model: &str,
    s: &ScaleArgs,
    json: bool,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<()> {
    let (mesh, source) = load_model(model, s)?;
    let tol = Tolerances::default();
    // The report of the model as loaded, what the repair on load (as asked) does, and
    // whether the result can be cut.
    let (loaded, prepared) = document::prepare_source_reporting(&mesh, &source, &tol);
    let rep = loaded.unwrap_or_else(|| MeshReport::of(&mesh, true, &tol));
    drop(mesh);
    if json {
        let mut v = serde_json::to_value(&rep)?;
        if let (Some(o), Ok((_, after, fixes))) = (v.as_object_mut(), &prepared) {
            o.insert("repair".into(), serde_json::to_value(&fixes.fixes)?);
            o.insert("repaired".into(), serde_json::to_value(after)?);
        }
        writeln!(out, "{v}")?;
    } else {
        let b = rep.bbox_mm;
        let size = b.size();
        writeln!(out, "triangles            {}", rep.triangles)?;
        writeln!(out, "vertices             {}", rep.vertices)?;
        writeln!(out, "components           {}", rep.components)?;
        writeln!(out, "boundary edges       {}", rep.boundary_edges)?;
        writeln!(out, "non-manifold edges   {}", rep.non_manifold_edges)?;
        writeln!(out, "inconsistent edges   {}", rep.inconsistent_edges)?;
        writeln!(out, "degenerate faces     {}", rep.degenerate_faces)?;
        writeln!(
            out,
            "genus                {}",
            rep.genus
                .map_or("n/a (not a closed manifold)".to_string(), |g| g.to_string())
        )?;
        writeln!(
            out,
            "self-intersections   {} triangle pairs",
            rep.self_intersecting_pairs
        )?;
        writeln!(out, "signed volume        {:.3} mm³", rep.signed_volume_mm3)?;
        writeln!(
            out,
            "bounding box         {:.2} × {:.2} × {:.2} mm, from ({:.2}, {:.2}, {:.2}) to ({:.2}, {:.2}, {:.2})",
            size.x, size.y, size.z, b.min.x, b.min.y, b.min.z, b.max.x, b.max.y, b.max.z
        )?;
        if let Ok((_, after, fixes)) = &prepared {
            writeln!(out, "repair on load       {fixes}")?;
            if !fixes.is_empty() {
                writeln!(
                    out,
                    "after repair         {} triangles, genus {}, volume {:.3} mm³",
                    after.triangles,
                    after.genus.map_or("n/a".to_string(), |g| g.to_string()),
                    after.signed_volume_mm3
                )?;
            }
        }
    }
    let (_, after, _) = prepared?;
    for w in after.warnings() {
        writeln!(err, "screwsplit: warning: {w}")?;
    }
    Ok(())
}

fn parse_section(s: &str) -> Result<Section> {
    Section::parse(s).map_err(|e| anyhow!("--section: {e}"))
}

/// What `cut` applies to every section.
struct CutSettings {
    center: CenterMethod,
    spec: ConnectorSpec,
    method: SegmentationMethod,
    voxels: Option<usize>,
    collision: CollisionMethod,
    optimize: bool,
}

/// The output folder's arguments of every command that writes one.
#[derive(clap::Args, Debug, Clone)]
struct FolderArgs {
    /// The output folder: new, empty, or one an earlier export wrote (replaced
    /// atomically).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Write into an --out folder that holds other files (they are kept).
    #[arg(long)]
    force: bool,
    /// Leave out the pictures (3MF thumbnails, the assembly and step pictures).
    #[arg(long)]
    no_pictures: bool,
}

impl FolderArgs {
    /// Where the command writes, with `save` as its project file; the painter starts now,
    /// so its context is ready by the export.
    fn outputs(self, save: Option<PathBuf>) -> Outputs {
        Outputs {
            dir: self.out,
            save,
            force: self.force,
            pictures: (!self.no_pictures).then(|| RefCell::new(ThreadPainter::spawn())),
        }
    }
}

/// Where a command writes: the parts folder, the project file, and `--force`.
struct Outputs {
    dir: PathBuf,
    save: Option<PathBuf>,
    force: bool,
    /// Paints the export's pictures, started with the command so its GL context is ready
    /// by the export (`None`: `--no-pictures`).
    pictures: Option<RefCell<ThreadPainter>>,
}

impl Outputs {
    /// Runs `export` with the command's painter (or one that says `--no-pictures`), and
    /// reports on `err` why the pictures were skipped, unless the user asked for none.
    fn painted(
        &self,
        err: &mut dyn Write,
        export: impl FnOnce(&mut dyn Painter) -> screwsplit_core::error::Result<export::ExportSummary>,
    ) -> Result<export::ExportSummary> {
        let mut no_pictures = Unavailable("--no-pictures".into());
        let summary = match &self.pictures {
            Some(p) => export(&mut *p.borrow_mut())?,
            None => export(&mut no_pictures)?,
        };
        if let Some(why) = summary
            .pictures_skipped
            .as_ref()
            .filter(|_| self.pictures.is_some())
        {
            writeln!(err, "screwsplit: the export has no pictures: {why}")?;
        }
        Ok(summary)
    }
    /// The export's guard: it must not replace or delete `inputs` (the model, the
    /// project being run) or the project being saved.
    fn guard(&self, inputs: &[PathBuf]) -> export::ExportGuard {
        export::ExportGuard {
            protect: inputs.iter().chain(self.save.as_ref()).cloned().collect(),
            force: self.force,
        }
    }
    /// Refuses, before anything is computed or written, outputs that would overwrite or
    /// delete an input, each other, or a file screwsplit did not write.
    fn check(&self, inputs: &[PathBuf]) -> Result<()> {
        export::check_folder(&self.dir, &self.guard(inputs))?;
        let Some(save) = &self.save else {
            return Ok(());
        };
        let shown = screwsplit_core::error::short_path(save);
        let same = |a: &Path, b: &Path| match (a.canonicalize(), b.canonicalize()) {
            (Ok(x), Ok(y)) => x == y,
            _ => a == b,
        };
        for i in inputs {
            if same(save, i) {
                bail!("--save {shown} is the model or project being read; save the project to another file");
            }
        }
        if save.is_dir() {
            bail!("--save {shown} is a folder; give a file name such as bear.screwsplit");
        }
        if save.exists() && Project::load(save).is_err() {
            bail!("--save {shown} exists and is not a screwsplit project, so it is not overwritten; choose another file");
        }
        Ok(())
    }
}

/// The file behind a model argument (none for `@demo`).
fn model_file(model: &str) -> Vec<PathBuf> {
    model_path(model).into_iter().collect()
}

#[allow(clippy::too_many_arguments)]
fn cut(
    model: &str,
    sections: &[String],
    s: &ScaleArgs,
    settings: &CutSettings,
    outputs: &Outputs,
    json: bool,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<()> {
    let sections: Vec<Section> = sections
        .iter()
        .map(|s| parse_section(s))
        .collect::<Result<_>>()?;
    let inputs = model_file(model);
    outputs.check(&inputs)?;
    let (mesh, source) = load_model(model, s)?;
    let tol = Tolerances::default();
    let (mesh, _rep, fixes) = document::prepare_source(mesh, &source, &tol)?;
    if !fixes.is_empty() {
        writeln!(err, "screwsplit: repaired the model: {fixes}")?;
    }
    let mut session =
        Session::new(Project::new(source), mesh, Evaluator::default())?.with_repair_report(fixes);
    let mut optimized = BTreeMap::new();
    for (i, section) in sections.iter().enumerate() {
        let mut params = CutParams {
            section: *section,
            center_method: settings.center,
            method: settings.method,
            connector: settings.spec,
            voxel_resolution: settings.voxels,
            collision: settings.collision,
        };
        if settings.optimize {
            let target = document::resolve_target(session.tree(), section, &tol)
                .with_context(|| format!("section {}", i + 1))?;
            let part = session
                .tree()
                .parts
                .get(&target)
                .ok_or_else(|| anyhow!("section {}: part {target} vanished", i + 1))?;
            let o = optimize::optimize(
                &part.mesh,
                &params,
                &tol,
                &OptimizeSettings::default(),
                &Progress::new(),
            )
            .with_context(|| format!("section {}", i + 1))?;
            if !o.collision_free {
                writeln!(
                    err,
                    "screwsplit: section {}: no collision-free section found near it after {} rotation steps and {} candidates; cutting it as given",
                    i + 1,
                    o.steps.len(),
                    o.searched
                )?;
            } else if o.found_by != FoundBy::None {
                params.section = o.section;
            }
            optimized.insert(CutId(session.project().next_cut_id), o);
        }
        session
            .apply(Command::AddCut {
                params,
                target: None,
            })
            .with_context(|| format!("section {}", i + 1))?;
    }
    finish(&session, outputs, &inputs, json, &optimized, out, err)?;
    if let Some(p) = &outputs.save {
        session.project().save(p)?;
    }
    Ok(())
}

/// What `fit` was asked for, besides the model and the joint.
struct FitAsk<'a> {
    printer: &'a str,
    max_parts: Option<usize>,
    margin_mm: f64,
}

/// `screwsplit fit`: plan the cuts (core::plan), apply them as one undo step of ordinary
/// cuts, export as `cut` does, and say what the plan is.
#[allow(clippy::too_many_arguments)]
fn fit(
    model: &str,
    s: &ScaleArgs,
    joint: &JointArgs,
    ask: FitAsk,
    outputs: &Outputs,
    json: bool,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<()> {
    use screwsplit_core::plan::{self, FitSettings};
    let build = limits::parse_build_volume(ask.printer)?;
    let inputs = model_file(model);
    outputs.check(&inputs)?;
    let (mesh, source) = load_model(model, s)?;
    let tol = Tolerances::default();
    let (mesh, _rep, fixes) = document::prepare_source(mesh, &source, &tol)?;
    if !fixes.is_empty() {
        writeln!(err, "screwsplit: repaired the model: {fixes}")?;
    }
    let mut session =
        Session::new(Project::new(source), mesh, Evaluator::default())?.with_repair_report(fixes);
    let mut printer = session.project().printer;
    printer.build_volume_mm = build;
    let template = CutParams {
        section: Section::new(glam::DVec3::ZERO, glam::DVec3::Z, 1.0)?,
        center_method: joint.center(),
        method: SegmentationMethod::Exact,
        connector: joint.spec(),
        voxel_resolution: None,
        collision: joint.collision(),
    };
    let settings = FitSettings {
        build_volume_mm: build,
        margin_mm: ask.margin_mm,
        max_parts: ask.max_parts,
        template,
        necks: true,
    };
    let t = std::time::Instant::now();
    let plan = plan::plan(
        session.project(),
        session.source(),
        &settings,
        &Progress::new(),
    )?;
    let seconds = t.elapsed().as_secs_f64();
    // One undo step: the printer and every planned cut.
    let key = document::MergeKey::fresh();
    session.apply_merging(Command::SetPrinter(printer), Some(key))?;
    for (i, c) in plan.cuts.iter().enumerate() {
        session
            .apply_merging(
                Command::AddCut {
                    params: c.params,
                    target: Some(c.target),
                },
                Some(key),
            )
            .with_context(|| format!("planned cut {}", i + 1))?;
    }
    for why in &plan.unmet {
        writeln!(err, "screwsplit: warning: {why}")?;
    }
    let summary = format!(
        "planned {} cut{} in {seconds:.1} s: {} parts (at least {} by volume), {} threaded, {} dowel{}{}{}",
        plan.cuts.len(),
        if plan.cuts.len() == 1 { "" } else { "s" },
        plan.parts,
        plan.lower_bound,
        plan.threads,
        plan.dowels,
        if plan.dowels == 1 { "" } else { "s" },
        plan.found_by.summary_suffix(),
        if plan.complete { "" } else { "; not every part fits" },
    );
    if let Some(why) = &plan.searched_at_print_detail {
        writeln!(
            err,
            "screwsplit: the plan found on draft connectors did not hold with the printed ones ({why}); searched again on those"
        )?;
    }
    let extra = json!({
        "plan": {
            "cuts": plan.cuts.len(), "parts": plan.parts, "lower_bound": plan.lower_bound,
            "threads": plan.threads, "dowels": plan.dowels, "cut_area_mm2": plan.cut_area_mm2,
            "complete": plan.complete, "unmet": plan.unmet, "screened": plan.screened,
            "evaluated": plan.evaluated, "seconds": seconds, "printer_mm": build,
            "margin_mm": ask.margin_mm,
            "searched_at_print_detail": plan.searched_at_print_detail,
            "found_by": plan.found_by,
        }
    });
    if !json {
        writeln!(out, "{summary}")?;
    }
    finish_with(
        &session,
        outputs,
        &inputs,
        json,
        &BTreeMap::new(),
        Some(extra),
        out,
        err,
    )?;
    if let Some(p) = &outputs.save {
        session.project().save(p)?;
    }
    Ok(())
}

/// A benchmark model: `@demo`, `@demo:N` or a file (with `section`).
fn bench_mesh(name: &str, section: Option<&str>) -> Result<(screwsplit_core::Mesh, Section)> {
    use screwsplit_core::bench;
    let tol = Tolerances::default();
    let is_demo = open::demo_subdivisions(name)?.is_some();
    let (m, src) = open::load_model(name, None, false)?;
    let (m, _, _) = document::prepare_source(m, &src, &tol)?;
    let sec = match (section, is_demo) {
        (Some(s), _) => parse_section(s)?,
        (None, true) => bench::demo_section(),
        (None, false) => bail!("{name}: give --section CX,CY,CZ,NX,NY,NZ for a model file"),
    };
    Ok((m, sec))
}

fn bench(
    models: &[String],
    section: Option<&str>,
    runs: usize,
    voxels: usize,
    fit: bool,
    json: bool,
    out: &mut dyn Write,
) -> Result<()> {
    use screwsplit_core::bench;
    let (models, click_models): (Vec<String>, Vec<String>) = if models.is_empty() {
        (
            vec!["@demo".into(), "@demo:2".into()],
            vec!["@demo:1".into(), "@demo:2".into()],
        )
    } else {
        (models.to_vec(), models.to_vec())
    };
    let mut results = Vec::new();
    for name in &models {
        let (mesh, sec) = bench_mesh(name, section)?;
        let label = format!("{name} ({}k triangles)", mesh.triangle_count() / 1000);
        results.push(bench::bench_model(&label, &mesh, sec, runs, voxels)?);
    }
    let mut clicks = Vec::new();
    for name in &click_models {
        let (mesh, sec) = bench_mesh(name, section)?;
        let label = format!("{name} ({}k triangles)", mesh.triangle_count() / 1000);
        clicks.push(bench::bench_click(&label, &mesh, sec, runs)?);
    }
    // Split to fit, ours and the planes-only baseline, on the models up to 200k triangles.
    let mut fits = Vec::new();
    for name in models.iter().filter(|_| fit) {
        let (m, src) = open::load_model(name, None, false)?;
        let (m, _, _) = document::prepare_source(m, &src, &Tolerances::default())?;
        if m.triangle_count() > screwsplit_core::bench::FIT_BENCH_MAX_TRIANGLES {
            continue;
        }
        let label = format!("{name} ({}k triangles)", m.triangle_count() / 1000);
        let project = Project::new(src);
        let source = std::sync::Arc::new(m);
        for printer in screwsplit_core::bench::FIT_BENCH_PRINTERS {
            fits.push(screwsplit_core::bench::bench_fit(
                &label, &project, &source, printer,
            )?);
        }
    }
    // The frame after a rename, on the largest click model (skipped without off-screen GL).
    let frame = match click_models.last() {
        Some(name) => {
            let (mesh, sec) = bench_mesh(name, section)?;
            let (_, src) = open::load_model(open::DEMO_ARG, None, false)?;
            crate::frame_bench::rename_frame(mesh, src, sec, runs).map_err(|e| format!("{e:#}"))
        }
        None => Err("no model".into()),
    };
    if json {
        let frame = match &frame {
            Ok(f) => json!(f),
            Err(why) => json!({ "skipped": why }),
        };
        writeln!(
            out,
            "{}",
            serde_json::to_string(&json!({
                "runs": runs, "voxels": voxels, "models": results, "click": clicks,
                "rename_frame": frame, "fit": fits,
            }))?
        )?;
        return Ok(());
    }
    print_bench(out, runs, &results, &clicks)?;
    print_fit_bench(out, &fits)?;
    match frame {
        Ok(f) => print_rename_frame(out, &f),
        Err(why) => Ok(writeln!(out, "\nframe after a rename: skipped ({why})")?),
    }
}

fn print_rename_frame(out: &mut dyn Write, f: &crate::frame_bench::RenameFrame) -> Result<()> {
    writeln!(
        out,
        "\nframe after a rename ({}k triangles, {} parts, {}×{} off-screen frame, ms)",
        f.triangles / 1000,
        f.parts,
        f.frame_px[0],
        f.frame_px[1]
    )?;
    writeln!(
        out,
        "  apply {:.1} + old evaluation's re-hash and copies {:.1} + render meshes rebuilt {:.1} + frame re-uploading {:.1} = before {:.1}",
        f.apply_ms, f.old_evaluation_extra_ms, f.rebuild_ms, f.upload_frame_ms, f.before_ms
    )?;
    writeln!(
        out,
        "  apply {:.1} + frame from the caches {:.1} = now {:.1}  ({:.1}× less)",
        f.apply_ms,
        f.cached_frame_ms,
        f.after_ms,
        f.before_ms / f.after_ms.max(1e-9)
    )?;
    Ok(())
}

/// The benchmark as tables: every stage beside the paper's Table 1, then click placement.
fn print_fit_bench(out: &mut dyn Write, fits: &[screwsplit_core::bench::FitBench]) -> Result<()> {
    if fits.is_empty() {
        return Ok(());
    }
    writeln!(
        out,
        "\nsplit to fit (one run each; ours: necks + planes beside planes only, the better plan; baseline: planes only, Chopper-style)"
    )?;
    writeln!(
        out,
        "  {:<26} {:>13} {:>6} {:>10} {:>7} {:>11} {:>13} {:>7}",
        "model", "printer mm", "bound", "ours s", "parts", "dowels", "planes-only s", "parts"
    )?;
    for f in fits {
        let [w, d, h] = f.printer_mm;
        let parts = |r: &screwsplit_core::bench::FitRun| {
            format!("{}{}", r.parts, if r.complete { "" } else { "*" })
        };
        writeln!(
            out,
            "  {:<26} {:>13} {:>6} {:>10.1} {:>7} {:>11} {:>13.1} {:>7}",
            f.model,
            format!("{w:.0}×{d:.0}×{h:.0}"),
            f.lower_bound,
            f.ours.ms / 1e3,
            parts(&f.ours),
            f.ours.dowels,
            f.planes_only.ms / 1e3,
            parts(&f.planes_only),
        )?;
    }
    writeln!(out, "  (* not every part fits)")?;
    Ok(())
}

fn print_bench(
    out: &mut dyn Write,
    runs: usize,
    results: &[screwsplit_core::bench::ModelBench],
    clicks: &[screwsplit_core::bench::ClickBench],
) -> Result<()> {
    use screwsplit_core::bench::Stage;
    writeln!(
        out,
        "screwsplit bench: median of {runs} runs per stage, this machine; the paper's Table 1 ran on an i7-6700K"
    )?;
    for r in results {
        let s = r.section;
        writeln!(
            out,
            "\n{}  section ({:.1}, {:.1}, {:.1}) normal ({:.2}, {:.2}, {:.2})",
            r.model,
            s.center_mm.x,
            s.center_mm.y,
            s.center_mm.z,
            s.normal.x,
            s.normal.y,
            s.normal.z
        )?;
        writeln!(
            out,
            "  {:<34} {:>10}  {:>15}  {:>10}",
            "stage", "here ms", "Table 1 s", "Table1/here"
        )?;
        for st in &r.stages {
            let (paper, ratio) = match st.paper_s {
                Some((a, b)) => (
                    format!("{a:.2}–{b:.2}"),
                    format!("{:.0}×", a * 1e3 / st.median_ms.max(1e-9)),
                ),
                None => ("—".to_string(), String::new()),
            };
            writeln!(
                out,
                "  {:<34} {:>10.1}  {:>15}  {:>10}",
                st.stage.label(),
                st.median_ms,
                paper,
                ratio
            )?;
        }
        let get = |s: Stage| {
            r.stages
                .iter()
                .find(|x| x.stage == s)
                .map_or(0.0, |x| x.median_ms)
        };
        writeln!(
            out,
            "  paper's method (BBG+BS+SR+BP): {:.0} ms, {:.1}× faster than Table 1's fastest (14.55 s)",
            r.paper_pipeline_ms, r.speedup_vs_table1
        )?;
        writeln!(
            out,
            "  ours (exact cut + revolve + BP): {:.0} ms; exact cut {:.0}× faster than BBG+BS here; revolve {:.0}× faster than swept here",
            r.our_pipeline_ms,
            r.exact_vs_paper_segmentation,
            get(Stage::SweptCollision) / get(Stage::RevolveCheck).max(1e-9)
        )?;
        writeln!(
            out,
            "  M1 volume, paper vs exact: {:.1e} relative",
            r.m1_volume_rel_diff
        )?;
        writeln!(
            out,
            "  connector by construction {:.0}× faster than by Booleans here; part volumes agree to {:.1e}",
            r.construction_vs_boolean, r.connector_volume_rel_diff
        )?;
    }
    writeln!(
        out,
        "\nclick placement (what a click or a VR aim ray costs; median of {runs} runs, BVH built ahead)"
    )?;
    writeln!(
        out,
        "  {:<26} {:>12} {:>16} {:>18} {:>10}",
        "model", "placement ms", "click→preview ms", "full-contour ms", "speed-up"
    )?;
    for c in clicks {
        writeln!(
            out,
            "  {:<26} {:>12.1} {:>16.1} {:>18.1} {:>9.1}×{}",
            c.model,
            c.placement_ms,
            c.click_to_preview_ms,
            c.baseline_placement_ms,
            c.baseline_placement_ms / c.placement_ms.max(1e-9),
            if c.same_section {
                ""
            } else {
                "  (placed differently)"
            }
        )?;
    }
    Ok(())
}

fn model_path(model: &str) -> Option<PathBuf> {
    (!model.starts_with(open::DEMO_ARG)).then(|| PathBuf::from(model))
}

fn coupon(
    spec: &CouponSpec,
    printer: &str,
    outputs: &Outputs,
    json: bool,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<()> {
    let printer = PrinterSettings {
        build_volume_mm: limits::parse_build_volume(printer)?,
        ..PrinterSettings::default()
    };
    outputs.check(&[])?;
    let made = screwsplit_core::coupon::make(spec)?;
    let summary = outputs.painted(err, |painter| {
        export::export_coupon(
            &made,
            &printer,
            &outputs.dir,
            &outputs.guard(&[]),
            Some(painter),
        )
    })?;
    if json {
        let pairs: Vec<_> = made
            .pairs
            .iter()
            .map(|p| {
                json!({
                    "clearance_mm": p.clearance_mm, "notches": p.notches,
                    "nominal_diameter_mm": p.connector.nominal_diameter_mm,
                    "pitch_mm": p.connector.pitch_mm, "length_mm": p.connector.length_mm,
                    "connector_built_by": p.connector.built_by,
                })
            })
            .collect();
        let parts: Vec<_> = summary
            .parts
            .iter()
            .map(|p| {
                json!({
                    "file": p.file, "volume_mm3": p.volume_mm3, "triangles": p.triangles,
                    "closed": p.closed, "bbox_mm": p.bbox_mm, "fits": p.fits,
                })
            })
            .collect();
        writeln!(
            out,
            "{}",
            json!({ "folder": summary.folder, "pairs": pairs, "parts": parts,
                    "pictures_skipped": summary.pictures_skipped })
        )?;
    } else {
        writeln!(
            out,
            "wrote the {} coupon ({} pairs) to {}",
            export_label(&made),
            made.pairs.len(),
            summary.folder.display()
        )?;
        for p in &made.pairs {
            writeln!(
                out,
                "  {} notch{}: clearance {:.2} mm",
                p.notches,
                if p.notches == 1 { "" } else { "es" },
                p.clearance_mm
            )?;
        }
    }
    Ok(())
}

fn export_label(c: &screwsplit_core::coupon::Coupon) -> String {
    c.pairs.first().map_or_else(String::new, |p| {
        screwsplit_core::connector::thread_label(
            p.connector.nominal_diameter_mm,
            p.connector.pitch_mm,
        )
    })
}

fn run_project(
    path: &Path,
    outputs: &Outputs,
    json: bool,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<()> {
    let project = Project::load(path)?;
    let base = path.parent().unwrap_or(Path::new("."));
    let mut inputs = vec![path.to_path_buf()];
    if project.source.builtin.is_none() {
        if let Some(p) = &project.source.path {
            inputs.push(if p.is_absolute() {
                p.clone()
            } else {
                base.join(p)
            });
        }
    }
    outputs.check(&inputs)?;
    let session = open::open_project(project, base)?;
    let fixes = session.repair_report();
    if !fixes.is_empty() {
        writeln!(err, "screwsplit: repaired the model: {fixes}")?;
    }
    finish(&session, outputs, &inputs, json, &BTreeMap::new(), out, err)
}

fn finish(
    session: &Session,
    outputs: &Outputs,
    inputs: &[PathBuf],
    json: bool,
    optimized: &BTreeMap<CutId, Optimized>,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<()> {
    finish_with(session, outputs, inputs, json, optimized, None, out, err)
}

/// [`finish`], with `extra`'s fields added to the JSON object.
#[allow(clippy::too_many_arguments)]
fn finish_with(
    session: &Session,
    outputs: &Outputs,
    inputs: &[PathBuf],
    json: bool,
    optimized: &BTreeMap<CutId, Optimized>,
    extra: Option<serde_json::Value>,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<()> {
    let tree = session.tree();
    let summary = outputs.painted(err, |painter| {
        export::export_folder(
            session.project(),
            tree,
            &outputs.dir,
            &outputs.guard(inputs),
            Some(painter),
        )
    })?;
    for (id, o) in &tree.cuts {
        for w in &o.info.connector.warnings {
            writeln!(err, "screwsplit: cut {id}: {w}")?;
        }
        for w in o.info.paper.iter().flat_map(|p| &p.warnings) {
            writeln!(err, "screwsplit: cut {id}: warning: {w}")?;
        }
        if let Some(c) = o.info.collision.as_ref().filter(|c| c.collides) {
            writeln!(
                err,
                "screwsplit: cut {id}: warning: {c}; exported anyway: try --optimize or move the section"
            )?;
        }
    }
    for p in &summary.parts {
        if !p.fits {
            let s = p.bbox_mm.size();
            let [w, d, h] = session.project().printer.build_volume_mm;
            writeln!(
                err,
                "screwsplit: warning: {} ({:.0} × {:.0} × {:.0} mm) does not fit the {w:.0} × {d:.0} × {h:.0} mm printer; cut it further",
                p.file, s.x, s.y, s.z
            )?;
        }
    }
    if json {
        let parts: Vec<_> = summary
            .parts
            .iter()
            .map(|p| {
                json!({
                    "file": p.file, "id": p.id, "name": p.name, "volume_mm3": p.volume_mm3,
                    "triangles": p.triangles, "closed": p.closed, "bbox_mm": p.bbox_mm, "fits": p.fits,
                })
            })
            .collect();
        let cuts: Vec<_> = tree
            .cuts
            .iter()
            .map(|(id, o)| {
                let i = &o.info;
                let c = &i.connector;
                json!({
                    "id": id, "center_mm": i.center_mm, "normal": i.normal,
                    "r_inscribed_mm": i.r_inscribed_mm, "r_k3m_mm": i.r_k3m_mm,
                    "connector": c.kind, "fallback": c.fallback, "nominal_diameter_mm": c.nominal_diameter_mm,
                    "pitch_mm": c.pitch_mm, "length_mm": c.length_mm, "clearance_mm": c.clearance_mm,
                    "turns": c.turns, "warnings": c.warnings, "timings_ms": i.timings_ms,
                    "connector_built_by": c.built_by, "connector_boolean_because": c.boolean_because,
                    "method": i.method, "paper": i.paper,
                    "collision": i.collision.as_ref().map(|k| json!({
                        "collides": k.collides, "volume_mm3": k.volume_mm3, "method": k.method,
                        "points_mm": k.points_mm, "first_contact_mm": k.first_contact_mm,
                        "turns": k.turns, "ms": k.ms,
                    })),
                    "optimized_section": optimized.get(id).map(|o| json!({
                        "center_mm": o.section.center_mm, "normal": o.section.normal,
                        "radius_mm": o.section.radius_mm, "collision_free": o.collision_free,
                        "found_by": o.found_by, "searched": o.searched,
                    })),
                    "optimize_steps": optimized.get(id).map(|o| &o.steps),
                })
            })
            .collect();
        let mut obj = json!({
            "folder": summary.folder, "parts": parts, "cuts": cuts,
            "pictures_skipped": summary.pictures_skipped,
        });
        if let (Some(o), Some(serde_json::Value::Object(e))) = (obj.as_object_mut(), extra) {
            o.extend(e);
        }
        writeln!(out, "{obj}")?;
    } else {
        writeln!(
            out,
            "wrote {} parts to {}",
            summary.parts.len(),
            summary.folder.display()
        )?;
        for p in &summary.parts {
            let s = p.bbox_mm.size();
            writeln!(
                out,
                "  {:<28} {:>10.1} cm³ {:>7} triangles  {:.0} × {:.0} × {:.0} mm{}",
                p.file,
                p.volume_mm3 / 1000.0,
                p.triangles,
                s.x,
                s.y,
                s.z,
                if p.fits { "" } else { "  (does not fit)" }
            )?;
        }
    }
    Ok(())
}
