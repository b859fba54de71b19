//! The editor's file bookkeeping: the project file, what was last saved, recent files, and
//! where the recovery file lives (the host writes it; the editor offers it at start).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use screwsplit_core::document::{self, Project};

const RECOVERY_FILE: &str = "recovery.screwsplit";
const RECENT_FILE: &str = "recent.json";
const MAX_RECENT: usize = 8;

/// The default folder for the recovery and recent files: `$SCREWSPLIT_DATA_DIR`, else
/// `$XDG_DATA_HOME/screwsplit`, else `~/.local/share/screwsplit`.
pub fn default_data_dir() -> Option<PathBuf> {
    if let Some(d) = std::env::var_os("SCREWSPLIT_DATA_DIR") {
        return Some(PathBuf::from(d));
    }
    if let Some(d) = std::env::var_os("XDG_DATA_HOME") {
        return Some(PathBuf::from(d).join("screwsplit"));
    }
    std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".local/share/screwsplit"))
}

/// Files of one editor session.
#[derive(Debug, Default)]
pub struct Files {
    /// The project file, once saved or opened.
    pub project_path: Option<PathBuf>,
    /// The project as last saved or opened (`None`: saved nowhere, e.g. recovered).
    pub saved: Option<Arc<Project>>,
    /// Where the recovery file and recent files live (`None`: no recovery).
    pub data_dir: Option<PathBuf>,
    /// Recently opened files, newest first.
    pub recent: Vec<PathBuf>,
    /// A project recovered from a crash, waiting for the user's answer.
    pub pending_restore: Option<Project>,
}

impl Files {
    /// The bookkeeping in `data_dir`: reads the recent files and a recovery file left by a
    /// run that did not quit cleanly. Returns it and a note about an unreadable recovery
    /// file, if there was one.
    pub fn open(data_dir: Option<PathBuf>) -> (Files, Option<String>) {
        let mut f = Files {
            data_dir,
            ..Files::default()
        };
        let mut note = None;
        if let Some(dir) = f.data_dir.clone() {
            if let Ok(text) = std::fs::read_to_string(dir.join(RECOVERY_FILE)) {
                match Project::from_json(&text) {
                    Ok(p) => f.pending_restore = Some(p),
                    Err(err) => note = Some(format!("ignored an unreadable recovery file: {err}")),
                }
            }
            if let Ok(text) = std::fs::read_to_string(dir.join(RECENT_FILE)) {
                f.recent = serde_json::from_str(&text).unwrap_or_default();
            }
        }
        (f, note)
    }

    /// Path of the recovery file.
    pub fn recovery_path(&self) -> Option<PathBuf> {
        self.data_dir.as_ref().map(|d| d.join(RECOVERY_FILE))
    }

    /// True when `project` differs from the one last saved or opened.
    pub fn dirty(&self, project: &Project) -> bool {
        self.saved.as_deref() != Some(project)
    }

    /// Saves `project` to `path`. A model path relative to the working folder is made
    /// absolute in the file (it would break when the project moves). On failure the file
    /// at `path` is as it was.
    pub fn save(&mut self, project: &Arc<Project>, path: &Path) -> screwsplit_core::Result<()> {
        let mut p = (**project).clone();
        if let Some(m) = &p.source.path {
            if m.is_relative() {
                if let Ok(abs) = std::fs::canonicalize(m) {
                    p.source.path = Some(abs);
                }
            }
        }
        p.save(path)?;
        self.saved = Some(project.clone());
        self.project_path = Some(path.to_path_buf());
        self.add_recent(path.to_path_buf());
        Ok(())
    }

    /// Puts `p` first in the recent files (and writes the list).
    pub fn add_recent(&mut self, p: PathBuf) {
        let p = std::fs::canonicalize(&p).unwrap_or(p);
        self.recent.retain(|x| *x != p);
        self.recent.insert(0, p);
        self.recent.truncate(MAX_RECENT);
        if let Some(dir) = &self.data_dir {
            let _ = std::fs::create_dir_all(dir);
            let _ = document::save_json(&dir.join(RECENT_FILE), &self.recent);
        }
    }
}
