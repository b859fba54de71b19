//! Reading 3MF packages (the core spec's mesh objects, components and build items, with
//! their transforms and the model's unit). Materials, colours and extensions are ignored.

use std::collections::HashMap;
use std::io::{Cursor, Read};
use std::path::Path;

use glam::{DMat3, DVec3};

use super::Mesh;
use crate::error::{Error, Result};

/// A 3MF affine transform, stored as x' = L x + t.
#[derive(Clone, Copy, Debug)]
struct Affine {
    l: DMat3,
    t: DVec3,
}

impl Affine {
    const ID: Affine = Affine {
        l: DMat3::IDENTITY,
        t: DVec3::ZERO,
    };
    /// Parses "m00 m01 m02 m10 m11 m12 m20 m21 m22 m30 m31 m32" (row vectors: p' = p M).
    fn parse(s: &str) -> Option<Affine> {
        let v: Vec<f64> = s
            .split_whitespace()
            .filter_map(|x| x.parse().ok())
            .collect();
        if v.len() != 12 || v.iter().any(|x| !x.is_finite()) {
            return None;
        }
        Some(Affine {
            l: DMat3::from_cols(
                DVec3::new(v[0], v[1], v[2]),
                DVec3::new(v[3], v[4], v[5]),
                DVec3::new(v[6], v[7], v[8]),
            ),
            t: DVec3::new(v[9], v[10], v[11]),
        })
    }
    /// self ∘ inner.
    fn then(&self, inner: &Affine) -> Affine {
        Affine {
            l: self.l * inner.l,
            t: self.l * inner.t + self.t,
        }
    }
}

#[derive(Default)]
struct Object {
    mesh: Mesh,
    components: Vec<(String, Affine)>,
}

fn attr<'a>(tag: &'a str, name: &str) -> Option<&'a str> {
    let mut rest = tag;
    while let Some(i) = rest.find(name) {
        let before_ok = i == 0 || rest.as_bytes()[i - 1].is_ascii_whitespace();
        let after = &rest[i + name.len()..];
        let after_t = after.trim_start();
        if before_ok && after_t.starts_with('=') {
            let v = after_t[1..].trim_start();
            let q = v.chars().next()?;
            if q == '"' || q == '\'' {
                let end = v[1..].find(q)?;
                return Some(&v[1..1 + end]);
            }
        }
        rest = after;
    }
    None
}

fn local_name(tag: &str) -> &str {
    let name = tag
        .split(|c: char| c.is_whitespace() || c == '/')
        .next()
        .unwrap_or("");
    name.rsplit(':').next().unwrap_or(name)
}

/// The model part may unpack to at most this many bytes (a 3MF is a zip: a small file can
/// unpack to gigabytes).
pub const MAX_MODEL_XML_BYTES: u64 = 1 << 30;
/// Components may nest at most this deep (the spec sets no limit; real files use a few).
pub const MAX_DEPTH: usize = 64;

/// The transform attribute of `tag`: none is the identity; one that is not twelve finite
/// numbers is an error (never silently the identity).
fn transform(tag: &str) -> std::result::Result<Affine, String> {
    match attr(tag, "transform") {
        None => Ok(Affine::ID),
        Some(v) => Affine::parse(v).ok_or_else(|| {
            format!(
                "a 3MF transform {} is not twelve finite numbers; the file is damaged",
                crate::error::quote(v)
            )
        }),
    }
}

/// The triangles the build expands to, with every component resolved, checked before
/// anything is copied: a cycle, nesting deeper than [`MAX_DEPTH`], a missing object, or
/// more than [`super::io::MAX_TRIANGLES`] triangles in all (components that repeat an
/// object multiply its triangles) is an error.
fn expanded_triangles(
    objects: &HashMap<String, Object>,
    items: &[(String, Affine)],
) -> std::result::Result<usize, String> {
    /// Triangles under `id`, memoized; `None` in `memo` marks an object being visited.
    fn count(
        objects: &HashMap<String, Object>,
        id: &str,
        depth: usize,
        memo: &mut HashMap<String, Option<u64>>,
    ) -> std::result::Result<u64, String> {
        match memo.get(id) {
            Some(Some(n)) => return Ok(*n),
            Some(None) => {
                return Err(format!(
                    "3MF object {} contains itself through its components; the file is damaged",
                    crate::error::quote(id)
                ))
            }
            None => {}
        }
        if depth > MAX_DEPTH {
            return Err(format!(
                "3MF components nest more than {MAX_DEPTH} levels deep; flatten the model in its editor"
            ));
        }
        let o = objects.get(id).ok_or_else(|| {
            format!(
                "the 3MF file names object {}, which is not there",
                crate::error::quote(id)
            )
        })?;
        memo.insert(id.to_string(), None);
        let mut n = o.mesh.triangles.len() as u64;
        for (cid, _) in &o.components {
            n = n.saturating_add(count(objects, cid, depth + 1, memo)?);
        }
        memo.insert(id.to_string(), Some(n));
        Ok(n)
    }
    let mut memo = HashMap::new();
    let mut total = 0u64;
    for (id, _) in items {
        total = total.saturating_add(count(objects, id, 0, &mut memo)?);
    }
    if total > super::io::MAX_TRIANGLES as u64 {
        return Err(format!(
            "the 3MF build expands to {total} triangles (its components repeat objects); at most {} are read",
            super::io::MAX_TRIANGLES
        ));
    }
    Ok(total as usize)
}

/// Reads the 3MF package in `bytes` (`path` for messages) into one mesh in mm: every build
/// item, with components resolved and transforms applied.
pub fn read_3mf(bytes: &[u8], path: &Path) -> Result<Mesh> {
    let bad = |why: String| Error::format(path, why);
    let mut zip = zip::ZipArchive::new(Cursor::new(bytes)).map_err(|e| {
        bad(format!(
            "not a 3MF package (zip: {e}); export the model again"
        ))
    })?;
    let name = (0..zip.len())
        .filter_map(|i| zip.by_index(i).ok().map(|f| f.name().to_string()))
        .find(|n| n.to_ascii_lowercase().ends_with(".model"))
        .ok_or_else(|| bad("the 3MF package has no 3D model part (3D/3dmodel.model)".into()))?;
    let shown = crate::error::quote(&name);
    let mut raw = Vec::new();
    zip.by_name(&name)
        .map_err(|e| bad(format!("cannot read {shown}: {e}")))?
        .take(MAX_MODEL_XML_BYTES + 1)
        .read_to_end(&mut raw)
        .map_err(|e| bad(format!("cannot read {shown}: {e}")))?;
    if raw.len() as u64 > MAX_MODEL_XML_BYTES {
        return Err(bad(format!(
            "the 3MF model part {shown} unpacks to more than {} MiB; split the model into smaller files",
            MAX_MODEL_XML_BYTES >> 20
        )));
    }
    let xml = String::from_utf8(raw).map_err(|e| bad(format!("{shown} is not UTF-8 XML: {e}")))?;

    let mut unit = 1.0;
    let mut objects: HashMap<String, Object> = HashMap::new();
    let mut items: Vec<(String, Affine)> = Vec::new();
    let mut cur: Option<(String, Object)> = None;
    let mut in_build = false;
    let mut rest = xml.as_str();
    while let Some(start) = rest.find('<') {
        let Some(len) = rest[start..].find('>') else {
            return Err(bad(format!("{name} is truncated")));
        };
        let tag = &rest[start + 1..start + len];
        rest = &rest[start + len + 1..];
        if tag.starts_with('?') || tag.starts_with('!') {
            continue;
        }
        let closing = tag.starts_with('/');
        let t = tag.trim_start_matches('/');
        let ln = local_name(t);
        match (ln, closing) {
            ("model", false) => {
                unit = match attr(t, "unit").unwrap_or("millimeter") {
                    "micron" => 0.001,
                    "millimeter" => 1.0,
                    "centimeter" => 10.0,
                    "inch" => 25.4,
                    "foot" => 304.8,
                    "meter" => 1000.0,
                    u => {
                        return Err(bad(format!(
                    "unknown 3MF unit {}; use micron, millimeter, centimeter, inch, foot or meter",
                    crate::error::quote(u)
                )))
                    }
                }
            }
            ("object", false) => {
                let id = attr(t, "id").unwrap_or("").to_string();
                cur = Some((id, Object::default()));
                if t.ends_with('/') {
                    if let Some((id, o)) = cur.take() {
                        objects.insert(id, o);
                    }
                }
            }
            ("object", true) => {
                if let Some((id, o)) = cur.take() {
                    objects.insert(id, o);
                }
            }
            ("vertex", false) => {
                let Some((_, o)) = &mut cur else { continue };
                let c = |k| attr(t, k).and_then(|v| v.parse::<f64>().ok());
                match (c("x"), c("y"), c("z")) {
                    (Some(x), Some(y), Some(z)) => o.mesh.positions.push(DVec3::new(x, y, z)),
                    _ => return Err(bad("a 3MF vertex lacks a number in x, y or z".into())),
                }
            }
            ("triangle", false) => {
                let Some((_, o)) = &mut cur else { continue };
                let c = |k| attr(t, k).and_then(|v| v.parse::<u32>().ok());
                match (c("v1"), c("v2"), c("v3")) {
                    (Some(a), Some(b), Some(d)) => o.mesh.triangles.push([a, b, d]),
                    _ => return Err(bad("a 3MF triangle lacks an index in v1, v2 or v3".into())),
                }
            }
            ("component", false) => {
                let Some((_, o)) = &mut cur else { continue };
                let id = attr(t, "objectid").unwrap_or("").to_string();
                let tr = transform(t).map_err(bad)?;
                o.components.push((id, tr));
            }
            ("build", c) => in_build = !c,
            ("item", false) if in_build => {
                let id = attr(t, "objectid").unwrap_or("").to_string();
                let tr = transform(t).map_err(bad)?;
                items.push((id, tr));
            }
            _ => {}
        }
    }
    if items.is_empty() {
        // No build section: take every object that is not a component of another.
        let used: Vec<&String> = objects
            .values()
            .flat_map(|o| o.components.iter().map(|c| &c.0))
            .collect();
        let mut ids: Vec<&String> = objects.keys().filter(|k| !used.contains(k)).collect();
        ids.sort();
        items = ids.into_iter().map(|k| (k.clone(), Affine::ID)).collect();
    }
    let total = expanded_triangles(&objects, &items).map_err(bad)?;
    let mut out = Mesh::default();
    out.triangles.reserve(total);
    fn emit(
        objects: &HashMap<String, Object>,
        id: &str,
        tr: Affine,
        out: &mut Mesh,
    ) -> std::result::Result<(), String> {
        // Acyclic and at most MAX_DEPTH deep: `expanded_triangles` checked it.
        let Some(o) = objects.get(id) else {
            return Ok(());
        };
        let base = out.positions.len() as u32;
        let n = o.mesh.positions.len() as u32;
        for p in &o.mesh.positions {
            out.positions.push(tr.l * *p + tr.t);
        }
        for t in &o.mesh.triangles {
            if t.iter().any(|&i| i >= n) {
                return Err(format!(
                    "a triangle of 3MF object {} indexes a missing vertex",
                    crate::error::quote(id)
                ));
            }
            out.triangles.push([t[0] + base, t[1] + base, t[2] + base]);
        }
        for (cid, ctr) in &o.components {
            emit(objects, cid, tr.then(ctr), out)?;
        }
        Ok(())
    }
    for (id, tr) in &items {
        emit(&objects, id, *tr, &mut out).map_err(bad)?;
    }
    if unit != 1.0 {
        out.scale(unit);
    }
    Ok(out)
}
