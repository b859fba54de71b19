//! What is selected and the section being placed or edited, with the last preview of it
//! that came back from the preview worker.

use screwsplit_core::document::{CutId, PartId};
use screwsplit_core::mesh::KeyedMesh;
use screwsplit_core::pipeline::{CutParams, CutPreview};

/// What is selected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Selection {
    /// Nothing.
    None,
    /// A part of the tree.
    Part(PartId),
    /// A cut: the inspector edits its parameters.
    Cut(CutId),
}

/// Which section the inspector and the viewport handles edit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EditTarget {
    /// A new section, committed by Cut (a new `AddCut`).
    New,
    /// An existing cut: changes become one `EditCut` each, once a drag ends.
    Cut(CutId),
}

/// The section being placed or edited and its live preview.
///
/// Invariant: `preview`, `part` and `swept` are the answer for `shown` (which lags
/// `params` while a newer preview is being computed); `asked` is what was last asked for.
#[derive(Clone, Debug)]
pub struct SectionEdit {
    /// What it edits.
    pub target: EditTarget,
    /// The parameters as edited now.
    pub params: CutParams,
    /// The preview of `shown`, or why that section is invalid (in words).
    pub preview: Result<CutPreview, String>,
    /// The part the section applies to (when found).
    pub part: Option<PartId>,
    /// The parameters `preview` is of (`None`: no answer yet).
    pub shown: Option<CutParams>,
    /// The parameters and document revision last sent to the preview worker.
    pub(super) asked: Option<(CutParams, u64)>,
    /// For a cut: its parameters in the project when this edit last took them. A change
    /// of the project's (undo, another front end) replaces the edit's; edits in progress
    /// stay while the project's stand.
    pub(super) base: Option<CutParams>,
    /// Cut was pressed before the preview of `params` came back: cut when it does.
    pub(super) commit_when_ready: bool,
}

impl SectionEdit {
    /// An edit of `target` at `params`, not previewed yet.
    pub fn new(target: EditTarget, params: CutParams) -> SectionEdit {
        SectionEdit {
            target,
            params,
            preview: Err("previewing…".into()),
            part: None,
            shown: None,
            asked: None,
            base: matches!(target, EditTarget::Cut(_)).then_some(params),
            commit_when_ready: false,
        }
    }

    /// True when the preview shown is of the parameters as they are now.
    pub fn current(&self) -> bool {
        self.shown == Some(self.params)
    }

    /// The preview's swept envelope S, if it has one.
    pub fn swept(&self) -> Option<&KeyedMesh> {
        self.preview.as_ref().ok().and_then(|p| p.swept.as_ref())
    }
}
