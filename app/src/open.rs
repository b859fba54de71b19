//! Opening models and projects into a [`Session`]: one path for the CLI and the editor, so
//! both read the embedded demo, model files and project files the same way.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

use screwsplit_core::document::{self, Evaluator, Project, Scaling, Session, SourceModel};
use screwsplit_core::tolerance::Tolerances;
use screwsplit_core::Mesh;

use crate::demo;

/// The name that stands for the embedded demo model on the command line.
pub const DEMO_ARG: &str = "@demo";

/// Loads `model` (a file path, or [`DEMO_ARG`]) scaled by `scaling` (`None`: the demo at
/// [`demo::HEIGHT_MM`], files as they are, in mm). `repair` is recorded in the source.
pub fn load_model(
    model: &str,
    scaling: Option<Scaling>,
    repair: bool,
) -> Result<(Mesh, SourceModel)> {
    let is_demo = model == DEMO_ARG;
    let sc = scaling.unwrap_or(if is_demo {
        Scaling::MaxExtent(demo::HEIGHT_MM)
    } else {
        Scaling::None
    });
    let (mesh, mut source) = if is_demo {
        document::source_from_bytes(
            demo::BEAR_OBJ,
            Path::new("demo-bear.obj"),
            Some(demo::NAME),
            sc,
        )?
    } else {
        document::load_source(Path::new(model), sc)?
    };
    source.repair = repair;
    Ok((mesh, source))
}

/// A new session (no cuts) on `model`: loaded, checked (and repaired if asked) and evaluated.
pub fn open_model(model: &str, scaling: Option<Scaling>, repair: bool) -> Result<Session> {
    let (mesh, source) = load_model(model, scaling, repair)?;
    let tol = Tolerances::default();
    let (mesh, _rep) = document::prepare_source(mesh, &source, &tol)?;
    Ok(Session::new(
        Project::new(source),
        mesh,
        Evaluator::default(),
    )?)
}

/// Opens `project` whose relative model path is relative to `base`: reads its model, checks
/// that the file is the one the project was made on (SHA-256), and evaluates every cut.
pub fn open_project(project: Project, base: &Path) -> Result<Session> {
    let (bytes, name, builtin) = match (&project.source.builtin, &project.source.path) {
        (Some(b), _) if b == demo::NAME => (
            demo::BEAR_OBJ.to_vec(),
            PathBuf::from("demo-bear.obj"),
            Some(demo::NAME),
        ),
        (Some(b), _) => {
            bail!("the project uses a built-in model {b:?} this screwsplit does not have")
        }
        (None, Some(p)) => {
            let p = if p.is_absolute() {
                p.clone()
            } else {
                base.join(p)
            };
            let bytes = std::fs::read(&p)
                .with_context(|| format!("the project's model {}", p.display()))?;
            (bytes, p, None)
        }
        (None, None) => bail!("the project names no model"),
    };
    let (mesh, mut source) = document::source_from_bytes(
        &bytes,
        &name,
        builtin,
        Scaling::Factor(project.source.scale),
    )?;
    if source.sha256 != project.source.sha256 {
        bail!(
            "the model file {} changed since the project was saved; open the model and place the cuts again",
            name.display()
        );
    }
    source.repair = project.source.repair;
    let tol = Tolerances::default();
    let (mesh, _) = document::prepare_source(mesh, &source, &tol)?;
    Ok(Session::new(project, mesh, Evaluator::default())?)
}

/// Opens the project file at `path` (see [`open_project`]).
pub fn open_project_file(path: &Path) -> Result<Session> {
    let project = Project::load(path)?;
    open_project(project, path.parent().unwrap_or(Path::new(".")))
}
