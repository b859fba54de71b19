//! Typed identities of the document: cuts ([`CutId`]) and parts ([`PartId`]).
//!
//! A part id names where a part sits in the derived parts tree: the root (the source model)
//! or one child of one cut. Its text form — `root`, `<cut>a` (the cut-off piece M1),
//! `<cut>b` (the remainder M2), `<cut>s` (a separate stud) — is what project files store,
//! so files written before these types existed read unchanged. Nothing outside this module
//! looks at the text.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// A cut's stable id: handed out in increasing order and never reused within a project.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(transparent)]
pub struct CutId(pub u32);

impl fmt::Display for CutId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// Which child of a cut a part is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum PartRole {
    /// M1: the cut-off piece, on the side the section normal points to.
    CutOff,
    /// M2: the remainder, which keeps its parent's name.
    Remainder,
    /// The separate threaded stud of a stud connector.
    Stud,
}

impl PartRole {
    fn suffix(self) -> char {
        match self {
            PartRole::CutOff => 'a',
            PartRole::Remainder => 'b',
            PartRole::Stud => 's',
        }
    }
}

/// A stable part id (see the module docs for its text form).
///
/// Invariant: the same project always gives the same ids to the same parts; an id names
/// a position in the tree, not a mesh, so a part keeps its id (and its user name) when an
/// earlier cut is edited.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum PartId {
    /// The source model.
    Root,
    /// A child of a cut.
    Child {
        /// The cut that made it.
        cut: CutId,
        /// Which child.
        role: PartRole,
    },
}

impl PartId {
    /// The part `role` of cut `cut`.
    pub fn child(cut: CutId, role: PartRole) -> PartId {
        PartId::Child { cut, role }
    }
    /// The cut that made this part (`None` for the root).
    pub fn cut(self) -> Option<CutId> {
        match self {
            PartId::Root => None,
            PartId::Child { cut, .. } => Some(cut),
        }
    }
    /// Which child of its cut this part is (`None` for the root).
    pub fn role(self) -> Option<PartRole> {
        match self {
            PartId::Root => None,
            PartId::Child { role, .. } => Some(role),
        }
    }
}

impl fmt::Display for PartId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PartId::Root => f.write_str("root"),
            PartId::Child { cut, role } => write!(f, "{}{}", cut.0, role.suffix()),
        }
    }
}

impl FromStr for PartId {
    type Err = Error;
    fn from_str(s: &str) -> Result<PartId> {
        if s == "root" {
            return Ok(PartId::Root);
        }
        let bad = || {
            let shown: String = s.chars().take(24).collect();
            let more = if shown.len() < s.len() { "…" } else { "" };
            Error::Project(format!(
                "{shown:?}{more} is not a part id; part ids are root, or a cut number followed by a (cut-off piece), b (remainder) or s (stud), such as 1a"
            ))
        };
        let (num, role) = if let Some(n) = s.strip_suffix('a') {
            (n, PartRole::CutOff)
        } else if let Some(n) = s.strip_suffix('b') {
            (n, PartRole::Remainder)
        } else if let Some(n) = s.strip_suffix('s') {
            (n, PartRole::Stud)
        } else {
            return Err(bad());
        };
        if num.is_empty() || !num.bytes().all(|b| b.is_ascii_digit()) {
            return Err(bad());
        }
        let cut = num.parse::<u32>().map_err(|_| bad())?;
        Ok(PartId::Child {
            cut: CutId(cut),
            role,
        })
    }
}

impl TryFrom<String> for PartId {
    type Error = Error;
    fn try_from(s: String) -> Result<PartId> {
        s.parse()
    }
}

impl From<PartId> for String {
    fn from(p: PartId) -> String {
        p.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_form_round_trips_and_rejects_nonsense() {
        for s in ["root", "1a", "12b", "3s"] {
            let p: PartId = s.parse().unwrap();
            assert_eq!(p.to_string(), s);
        }
        assert_eq!(
            "7b".parse::<PartId>().unwrap(),
            PartId::child(CutId(7), PartRole::Remainder)
        );
        for s in [
            "",
            "a",
            "1",
            "1x",
            "-1a",
            "+1a",
            "1ab",
            "99999999999a",
            "ROOT",
        ] {
            assert!(s.parse::<PartId>().is_err(), "{s:?} parsed");
        }
    }

    #[test]
    fn serde_uses_the_text_form_also_as_a_map_key() {
        let mut m = std::collections::BTreeMap::new();
        m.insert(PartId::child(CutId(2), PartRole::CutOff), "arm".to_string());
        m.insert(PartId::Root, "bear".to_string());
        let j = serde_json::to_string(&m).unwrap();
        assert_eq!(j, r#"{"root":"bear","2a":"arm"}"#);
        let back: std::collections::BTreeMap<PartId, String> = serde_json::from_str(&j).unwrap();
        assert_eq!(back, m);
    }
}
