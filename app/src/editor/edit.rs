//! What is selected and the section being placed or edited, with the last preview of it
//! that came back from the preview worker.

use screwsplit_core::document::{CutId, PartId};
use screwsplit_core::mesh::KeyedMesh;
use screwsplit_core::pipeline::{CutParams, CutPreview, PreviewDetail};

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

/// One question to the preview worker: the parameters, the document revision they were
/// asked on, and the worker's sequence number.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Asked {
    /// The parameters previewed.
    pub params: CutParams,
    /// The snapshot revision the preview was computed on (0: unknown, older).
    pub revision: u64,
    /// The worker's sequence number of the question.
    pub seq: u64,
    /// How closely it checks the screwing: `Drag` while a pointer drags the section,
    /// `Full` once it is let go and for typed edits.
    pub detail: PreviewDetail,
}

/// The section being placed or edited and its live preview.
///
/// Invariant: `preview` and `part` are the answer to `shown` (which lags `asked` while a
/// newer preview is being computed); `asked` is the newest question. Answers older than
/// `shown` or than this edit's first question are ignored, so a preview never goes back
/// in time.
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
    /// The question `preview` answers (`None`: no answer yet).
    pub shown: Option<Asked>,
    /// The newest question sent to the preview worker.
    pub(super) asked: Option<Asked>,
    /// The sequence number of this edit's first question.
    pub(super) first_seq: u64,
    /// For a cut: its parameters in the project when this edit last took them. A change
    /// of the project's (undo, another front end) replaces the edit's; edits in progress
    /// stay while the project's stand.
    pub(super) base: Option<CutParams>,
    /// For a cut: the parameters last sent as an `EditCut` (never sent twice).
    pub(super) sent: Option<CutParams>,
    /// Cut was pressed on these parameters before their preview came back: cut when it
    /// does, if they are still the edit's.
    pub(super) commit_when_ready: Option<CutParams>,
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
            first_seq: 0,
            base: matches!(target, EditTarget::Cut(_)).then_some(params),
            sent: None,
            commit_when_ready: None,
        }
    }

    /// True when the preview shown answers the newest question, and that question is
    /// about the parameters as they are now.
    pub fn current(&self) -> bool {
        self.shown.is_some()
            && self.shown == self.asked
            && self.asked.map(|a| a.params) == Some(self.params)
    }

    /// The newest question sent to the preview worker.
    pub fn asked(&self) -> Option<Asked> {
        self.asked
    }

    /// The preview's swept envelope S, if it has one.
    pub fn swept(&self) -> Option<&KeyedMesh> {
        self.preview.as_ref().ok().and_then(|p| p.swept.as_ref())
    }
}
