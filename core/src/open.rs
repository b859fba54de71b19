//! Opening models and projects into a [`Session`]: one path for the CLI, the desktop
//! editor, the VR mode and the document host, so all of them read the embedded demo, model
//! files and project files the same way.

use std::path::{Path, PathBuf};

use crate::demo;
use crate::document::{self, Evaluator, Project, Scaling, Session, SourceModel};
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::tolerance::Tolerances;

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
    Session::new(Project::new(source), mesh, Evaluator::default())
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
    let (mesh, mut source) = document::source_from_bytes(
        &bytes,
        &name,
        builtin,
        Scaling::Factor(project.source.scale),
    )?;
    if source.sha256 != project.source.sha256 {
        return Err(Error::Project(format!(
            "the model file {} changed since the project was saved; open the model and place the cuts again",
            name.display()
        )));
    }
    source.repair = project.source.repair;
    let tol = Tolerances::default();
    let (mesh, _) = document::prepare_source(mesh, &source, &tol)?;
    Session::new(project, mesh, Evaluator::default())
}

/// Opens the project file at `path` (see [`open_project`]).
pub fn open_project_file(path: &Path) -> Result<Session> {
    let project = Project::load(path)?;
    open_project(project, path.parent().unwrap_or(Path::new(".")))
}

/// The model argument a session was opened on: its file, or [`DEMO_ARG`].
pub fn model_arg(s: &Session) -> String {
    s.project()
        .source
        .path
        .as_ref()
        .map(|x| x.display().to_string())
        .unwrap_or_else(|| DEMO_ARG.into())
}
