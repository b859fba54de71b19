//! Opening models and projects into a [`Session`]: one path for the CLI, the desktop
//! editor, the VR mode and the document host, so all of them read the embedded demo, model
//! files and project files the same way.

use std::path::{Path, PathBuf};
use std::sync::Arc;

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
    let load = loader(&source, Path::new(""))?;
    Ok(
        Session::new(Project::new(source), mesh, Evaluator::default())?
            .with_repair_report(fixes)
            .with_resize(load),
    )
}

/// Opens `project` whose relative model path is relative to `base`: reads its model, checks
/// that the file is the one the project was made on (SHA-256), and evaluates every cut.
pub fn open_project(project: Project, base: &Path) -> Result<Session> {
    let load = loader(&project.source, base)?;
    let (mesh, fixes) = load(project.source.scale)?;
    Ok(Session::new(project, mesh, Evaluator::default())?
        .with_repair_report(fixes)
        .with_resize(load))
}

/// Loads a source's model at a scale: its bytes read once, then at each call scaled,
/// subdivided (`@demo:N`), checked against the source's SHA-256 and repaired as the source
/// says, exactly as opening a project at that scale does.
pub type Loader = document::SourceLoader;

/// The [`Loader`] of `source`, whose relative path is relative to `base`. Errors when the
/// model cannot be read or is a built-in model this build does not have.
pub fn loader(source: &SourceModel, base: &Path) -> Result<Loader> {
    let demo_n = source
        .builtin
        .as_deref()
        .and_then(|b| (0..=MAX_DEMO_SUBDIVISIONS).find(|n| demo_builtin(*n) == b));
    let builtin_name = demo_n.map(demo_builtin);
    let (bytes, name): (Arc<[u8]>, PathBuf) = match (&source.builtin, &source.path) {
        (Some(_), _) if demo_n.is_some() => {
            (Arc::from(demo::BEAR_OBJ), PathBuf::from("demo-bear.obj"))
        }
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
            (Arc::from(bytes), p)
        }
        (None, None) => {
            return Err(Error::Project(
                "the project names no model; it cannot be opened".into(),
            ))
        }
    };
    let want = source.clone();
    Ok(Arc::new(move |scale: f64| {
        let (mut mesh, mut got) = document::source_from_bytes(
            &bytes,
            &name,
            builtin_name.as_deref(),
            Scaling::Factor(scale),
        )?;
        for _ in 0..demo_n.unwrap_or(0) {
            mesh = mesh.subdivided();
        }
        if got.sha256 != want.sha256 {
            return Err(Error::Project(format!(
                "the model file {} changed since the project was saved; open the model and place the cuts again",
                name.display()
            )));
        }
        got.repair = want.repair;
        got.solidify_voxels = want.solidify_voxels;
        let tol = Tolerances::default();
        let (mesh, _, fixes) = document::prepare_source(mesh, &got, &tol)?;
        Ok((mesh, fixes))
    }))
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
