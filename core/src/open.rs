//! Opening models and projects into a [`Session`]: one path for the CLI, the desktop
//! editor, the VR mode and the document host, so all of them read the embedded demo, model
//! files and project files the same way.

use std::path::{Path, PathBuf};

use crate::demo;
use crate::document::{self, Evaluator, Project, Scaling, Session, SourceModel};
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::repair::RepairOptions;
use crate::tolerance::Tolerances;

/// The name that stands for the embedded demo model on the command line.
pub const DEMO_ARG: &str = "@demo";

/// Most subdivisions of the demo (`@demo:3` has 1.8M triangles).
pub const MAX_DEMO_SUBDIVISIONS: u32 = 3;

/// How many times `model` subdivides the demo: `@demo` 0, `@demo:N` N; `None` for a file.
pub fn demo_subdivisions(model: &str) -> Result<Option<u32>> {
    let Some(rest) = model.strip_prefix(DEMO_ARG) else {
        return Ok(None);
    };
    let n = match rest.strip_prefix(':') {
        None if rest.is_empty() => 0,
        Some(k) => k.parse::<u32>().map_err(|_| {
            Error::Project(format!(
                "{model}: write @demo or @demo:N with N from 0 to {MAX_DEMO_SUBDIVISIONS}"
            ))
        })?,
        None => return Ok(None),
    };
    if n > MAX_DEMO_SUBDIVISIONS {
        return Err(Error::Project(format!(
            "{model}: at most @demo:{MAX_DEMO_SUBDIVISIONS} (1.8M triangles)"
        )));
    }
    Ok(Some(n))
}

/// The built-in name of the demo subdivided `n` times (`demo-bear`, `demo-bear:1`, …).
fn demo_builtin(n: u32) -> String {
    if n == 0 {
        demo::NAME.to_string()
    } else {
        format!("{}:{n}", demo::NAME)
    }
}

/// Loads `model` (a file path, or [`DEMO_ARG`], or `@demo:N`: the demo with every triangle
/// split in four N times, for large-model work) scaled by `scaling` (`None`: the demo at
/// [`demo::HEIGHT_MM`], files as they are, in mm). `repair` is recorded in the source.
pub fn load_model(
    model: &str,
    scaling: Option<Scaling>,
    repair: bool,
) -> Result<(Mesh, SourceModel)> {
    let demo_n = demo_subdivisions(model)?;
    let sc = scaling.unwrap_or(if demo_n.is_some() {
        Scaling::MaxExtent(demo::HEIGHT_MM)
    } else {
        Scaling::None
    });
    let (mesh, mut source) = match demo_n {
        Some(n) => {
            let name = demo_builtin(n);
            let (mut m, s) = document::source_from_bytes(
                demo::BEAR_OBJ,
                Path::new("demo-bear.obj"),
                Some(&name),
                sc,
            )?;
            for _ in 0..n {
                m = m.subdivided();
            }
            (m, s)
        }
        None => document::load_source(Path::new(model), sc)?,
    };
    source.repair = repair;
    Ok((mesh, source))
}

/// A new session (no cuts) on `model`: loaded, repaired (the lossless fixes always, the
/// others as `repair` asks), checked and evaluated.
pub fn open_model(model: &str, scaling: Option<Scaling>, repair: RepairOptions) -> Result<Session> {
    let (mesh, mut source) = load_model(model, scaling, repair.repair)?;
    source.solidify_voxels = repair.solidify_voxels;
    let tol = Tolerances::default();
    let (mesh, _rep, fixes) = document::prepare_source(mesh, &source, &tol)?;
    Ok(Session::new(Project::new(source), mesh, Evaluator::default())?.with_repair_report(fixes))
}

/// Opens `project` whose relative model path is relative to `base`: reads its model, checks
/// that the file is the one the project was made on (SHA-256), and evaluates every cut.
pub fn open_project(project: Project, base: &Path) -> Result<Session> {
    let demo_n = project
        .source
        .builtin
        .as_deref()
        .and_then(|b| (0..=MAX_DEMO_SUBDIVISIONS).find(|n| demo_builtin(*n) == b));
    let builtin_name = demo_n.map(demo_builtin);
    let (bytes, name, builtin) = match (&project.source.builtin, &project.source.path) {
        (Some(_), _) if demo_n.is_some() => (
            demo::BEAR_OBJ.to_vec(),
            PathBuf::from("demo-bear.obj"),
            builtin_name.as_deref(),
        ),
        (Some(b), _) => {
            return Err(Error::Project(format!(
                "the project uses a built-in model {b:?} this screwsplit does not have; update screwsplit"
            )))
        }
        (None, Some(p)) => {
            let p = if p.is_absolute() {
                p.clone()
            } else {
                base.join(p)
            };
            let bytes = std::fs::read(&p).map_err(|e| Error::io(&p, e))?;
            (bytes, p, None)
        }
        (None, None) => {
            return Err(Error::Project(
                "the project names no model; it cannot be opened".into(),
            ))
        }
    };
    let (mut mesh, mut source) = document::source_from_bytes(
        &bytes,
        &name,
        builtin,
        Scaling::Factor(project.source.scale),
    )?;
    for _ in 0..demo_n.unwrap_or(0) {
        mesh = mesh.subdivided();
    }
    if source.sha256 != project.source.sha256 {
        return Err(Error::Project(format!(
            "the model file {} changed since the project was saved; open the model and place the cuts again",
            name.display()
        )));
    }
    source.repair = project.source.repair;
    source.solidify_voxels = project.source.solidify_voxels;
    let tol = Tolerances::default();
    let (mesh, _, fixes) = document::prepare_source(mesh, &source, &tol)?;
    Ok(Session::new(project, mesh, Evaluator::default())?.with_repair_report(fixes))
}

/// Opens the project file at `path` (see [`open_project`]).
pub fn open_project_file(path: &Path) -> Result<Session> {
    let project = Project::load(path)?;
    open_project(project, path.parent().unwrap_or(Path::new(".")))
}

/// The model argument a session was opened on: its file, or `@demo` (`@demo:N`).
pub fn model_arg(s: &Session) -> String {
    let src = &s.project().source;
    match (&src.path, &src.builtin) {
        (Some(p), _) => p.display().to_string(),
        (None, Some(b)) => match b.split_once(':') {
            Some((_, n)) => format!("{DEMO_ARG}:{n}"),
            None => DEMO_ARG.into(),
        },
        (None, None) => DEMO_ARG.into(),
    }
}
