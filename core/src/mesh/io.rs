//! Reading (OBJ, STL binary/ASCII, PLY ASCII/binary, 3MF) and writing (binary STL, OBJ, 3MF)
//! meshes. Every malformed input becomes one [`Error::Format`] line, never a panic.

use std::io::{Cursor, Write};
use std::path::Path;

use glam::DVec3;

use super::Mesh;
use crate::error::{Error, Result};

/// The most triangles a file may hold (or a 3MF build expand to): 20 million, about
/// 2 GB of mesh and its structures in memory.
pub const MAX_TRIANGLES: usize = 20_000_000;

/// File formats we read or write.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// Wavefront OBJ.
    Obj,
    /// STL, binary or ASCII.
    Stl,
    /// Stanford PLY, ASCII or binary.
    Ply,
    /// 3D Manufacturing Format (core mesh objects, components and build items).
    ThreeMf,
}

impl Format {
    /// The format named by a path's extension, if any.
    pub fn from_path(path: &Path) -> Option<Format> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "obj" => Some(Format::Obj),
            "stl" => Some(Format::Stl),
            "ply" => Some(Format::Ply),
            "3mf" => Some(Format::ThreeMf),
            _ => None,
        }
    }
}

/// Reads a mesh file (format from the extension, or sniffed), welds coincident vertices
/// and checks that indices are in range and coordinates are finite.
pub fn load(path: &Path) -> Result<Mesh> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    load_bytes(&bytes, Format::from_path(path), path)
}

/// Like [`load`] for bytes already in memory; `path` is only used in messages.
pub fn load_bytes(bytes: &[u8], format: Option<Format>, path: &Path) -> Result<Mesh> {
    if bytes.is_empty() {
        return Err(Error::format(
            path,
            "the file is empty; export the model again",
        ));
    }
    let format = match format {
        Some(f) => f,
        None => sniff(bytes).ok_or_else(|| {
            Error::format(path, "unknown mesh format; use a .obj, .stl or .ply file")
        })?,
    };
    // The binary STL reader welds as it parses (`true`).
    let (mut mesh, welded) = match format {
        Format::Obj => (read_obj(bytes, path)?, false),
        Format::Stl => read_stl(bytes, path)?,
        Format::Ply => (read_ply(bytes, path)?, false),
        Format::ThreeMf => (super::threemf::read_3mf(bytes, path)?, false),
    };
    if mesh.triangles.len() > MAX_TRIANGLES {
        return Err(Error::format(
            path,
            format!(
                "the file holds {} triangles; at most {MAX_TRIANGLES} are read (decimate it first)",
                mesh.triangles.len()
            ),
        ));
    }
    check_loaded(&mesh, path)?;
    if !welded {
        mesh.weld_exact();
    }
    if mesh.triangles.is_empty() {
        return Err(Error::format(path, "the file holds no triangles"));
    }
    Ok(mesh)
}

fn sniff(bytes: &[u8]) -> Option<Format> {
    let head = &bytes[..bytes.len().min(512)];
    if head.starts_with(b"ply") {
        return Some(Format::Ply);
    }
    if head.starts_with(b"PK\x03\x04") {
        return Some(Format::ThreeMf);
    }
    if head.starts_with(b"solid") || bytes.len() >= 84 {
        let n = bytes
            .get(80..84)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
        if n.is_some_and(|n| 84 + 50 * n as u64 == bytes.len() as u64) || head.starts_with(b"solid")
        {
            return Some(Format::Stl);
        }
    }
    let text = std::str::from_utf8(head).ok()?;
    if text
        .lines()
        .any(|l| l.starts_with("v ") || l.starts_with("f "))
    {
        return Some(Format::Obj);
    }
    None
}

/// The error for vertex `i`, which has a NaN or infinite coordinate.
fn non_finite(path: &Path, i: usize) -> Error {
    Error::format(
        path,
        format!("vertex {i} has a NaN or infinite coordinate; repair the model in its editor"),
    )
}

fn check_loaded(mesh: &Mesh, path: &Path) -> Result<()> {
    if let Some(i) = mesh.positions.iter().position(|p| !p.is_finite()) {
        return Err(non_finite(path, i));
    }
    let n = mesh.positions.len() as u32;
    if let Some((t, tri)) = mesh
        .triangles
        .iter()
        .enumerate()
        .find(|(_, t)| t.iter().any(|&i| i >= n))
    {
        return Err(Error::format(
            path,
            format!(
                "face {t} uses vertex {} but there are only {n} vertices; the file is damaged",
                tri.iter().max().copied().unwrap_or(0)
            ),
        ));
    }
    Ok(())
}

/// The UTF-8 byte-order mark some editors put before text.
const BOM: &[u8] = b"\xEF\xBB\xBF";

fn strip_bom(bytes: &[u8]) -> &[u8] {
    bytes.strip_prefix(BOM).unwrap_or(bytes)
}

/// `bytes` with every line ending made `\n` (old Mac files end lines with a lone `\r`).
fn unix_lines(bytes: &[u8]) -> std::borrow::Cow<'_, [u8]> {
    if !bytes.contains(&b'\r') {
        return std::borrow::Cow::Borrowed(bytes);
    }
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        match bytes[i] {
            b'\r' if bytes.get(i + 1) == Some(&b'\n') => {}
            b'\r' => out.push(b'\n'),
            b => out.push(b),
        }
        i += 1;
    }
    std::borrow::Cow::Owned(out)
}

/// OBJ text reduced to what we read, positions and faces: every face corner becomes its
/// position index (`f 1/2/3` → `f 1`) and texture-coordinate and normal lines (`vt`,
/// `vn`, `vp`) are dropped. tobj panics on some out-of-range or missing normal and
/// texture indices (found by fuzzing); without those lines it never looks at them. Lines
/// are split into words as tobj splits them (UTF-8, Unicode whitespace); a line that is
/// not UTF-8 is kept as it is (tobj refuses the file).
fn faces_by_position(text: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(text.len());
    for line in text.split_inclusive(|&c| c == b'\n') {
        let Ok(t) = std::str::from_utf8(line) else {
            out.extend_from_slice(line);
            continue;
        };
        let mut words = t.split_whitespace();
        match words.next() {
            Some("vt" | "vn" | "vp") => out.push(b'\n'),
            Some("f") => {
                out.push(b'f');
                for w in words {
                    out.push(b' ');
                    out.extend_from_slice(w.split('/').next().unwrap_or("").as_bytes());
                }
                out.push(b'\n');
            }
            _ => out.extend_from_slice(line),
        }
    }
    out
}

fn read_obj(bytes: &[u8], path: &Path) -> Result<Mesh> {
    let opts = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
    };
    let text = faces_by_position(&unix_lines(strip_bom(bytes)));
    // Should tobj still panic on some damaged file, that is a damaged file, not a bug of
    // ours, and must not take the caller down (a backstop: `faces_by_position` avoids
    // the panics fuzzing found).
    let parsed = std::panic::catch_unwind(|| {
        let mut reader = std::io::BufReader::new(Cursor::new(&text[..]));
        tobj::load_obj_buf(&mut reader, &opts, |_| Ok((Vec::new(), Default::default())))
    })
    .map_err(|_| {
        Error::format(
            path,
            "not a valid OBJ file (an index is out of range); export it again",
        )
    })?;
    let (models, _) =
        parsed.map_err(|e| Error::format(path, format!("not a valid OBJ file ({e})")))?;
    let mut mesh = Mesh::default();
    for m in models {
        let off = mesh.positions.len() as u32;
        let p = &m.mesh.positions;
        if p.len() % 3 != 0 {
            return Err(Error::format(path, "OBJ vertex list is truncated"));
        }
        mesh.positions
            .extend(p.chunks_exact(3).map(|c| DVec3::new(c[0], c[1], c[2])));
        let idx = &m.mesh.indices;
        if idx.len() % 3 != 0 {
            return Err(Error::format(path, "OBJ face list is truncated"));
        }
        for c in idx.chunks_exact(3) {
            let tri = [
                c[0].checked_add(off),
                c[1].checked_add(off),
                c[2].checked_add(off),
            ];
            match tri {
                [Some(a), Some(b), Some(d)] => mesh.triangles.push([a, b, d]),
                _ => {
                    return Err(Error::format(
                        path,
                        "an OBJ face index is out of range; the file is damaged",
                    ))
                }
            }
        }
    }
    if mesh.positions.is_empty() {
        return Err(Error::format(path, "the OBJ file has no vertices"));
    }
    Ok(mesh)
}

/// True when `bytes` (after a BOM and leading blanks) starts with `solid`, as an ASCII STL
/// does (and as some binary STL headers do too).
fn starts_with_solid(bytes: &[u8]) -> bool {
    let b = strip_bom(bytes);
    let i = b
        .iter()
        .position(|c| !c.is_ascii_whitespace())
        .unwrap_or(b.len());
    b.get(i..i + 5)
        .is_some_and(|w| w.eq_ignore_ascii_case(b"solid"))
}

/// An STL file's mesh, and whether it is welded already (a binary one is).
fn read_stl(bytes: &[u8], path: &Path) -> Result<(Mesh, bool)> {
    let declared = (bytes.len() >= 84)
        .then(|| u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as u64);
    let binary_len_ok = declared.is_some_and(|n| 84 + 50 * n == bytes.len() as u64);
    // Text has no NUL bytes; a binary STL nearly always has some (the attribute words).
    let solid = starts_with_solid(bytes);
    let textual = solid && !bytes[..bytes.len().min(4096)].contains(&0);
    if binary_len_ok && !textual {
        return Ok((read_stl_binary(bytes, path)?, true));
    }
    if solid {
        return match read_stl_ascii(bytes, path) {
            // A binary file whose header says "solid" and whose first records have no NUL.
            Err(_) if binary_len_ok => Ok((read_stl_binary(bytes, path)?, true)),
            r => r.map(|m| (m, false)),
        };
    }
    let Some(n) = declared else {
        return Err(Error::format(
            path,
            format!(
                "the STL file is truncated ({} bytes, a binary STL needs at least 84); export it again",
                bytes.len()
            ),
        ));
    };
    Err(Error::format(
        path,
        format!(
            "the binary STL says {n} triangles ({} bytes) but the file has {} bytes: it is truncated or damaged; export it again",
            84 + 50 * n,
            bytes.len()
        ),
    ))
}

/// Precondition: `bytes.len() == 84 + 50 · count` (checked by the caller), so the count is
/// backed by the bytes before anything is allocated.
///
/// Welds as it parses ([`super::Welder`], the result of [`Mesh::weld_exact`] on the
/// triangle soup), so the soup of three positions per triangle is never held. A NaN or
/// infinite coordinate is refused here, named by its corner in the soup (`3·face + k`), as
/// the check after the other readers names it.
fn read_stl_binary(bytes: &[u8], path: &Path) -> Result<Mesh> {
    let records = bytes.get(84..).unwrap_or_default().chunks_exact(50);
    let n = records.len();
    if n > MAX_TRIANGLES {
        return Err(Error::format(
            path,
            format!("the file holds {n} triangles; at most {MAX_TRIANGLES} are read (decimate it first)"),
        ));
    }
    // A closed mesh has about half as many vertices as triangles.
    let mut welder = super::Welder::new(n / 2 + 1024);
    let mut triangles = Vec::with_capacity(n);
    let f = |b: &[u8], o: usize| f32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]) as f64;
    for (t, rec) in records.enumerate() {
        let mut tri = [0u32; 3];
        for (k, v) in tri.iter_mut().enumerate() {
            let o = 12 + 12 * k;
            let p = DVec3::new(f(rec, o), f(rec, o + 4), f(rec, o + 8));
            if !p.is_finite() {
                return Err(non_finite(path, 3 * t + k));
            }
            *v = welder.vertex(p);
        }
        triangles.push(tri);
    }
    Ok(Mesh {
        positions: welder.into_positions(),
        triangles,
    })
}

/// Reads an ASCII STL. The solid's name may hold any bytes (Latin-1 names are common): only
/// the keywords and numbers must be ASCII. Lines may end in `\n`, `\r\n` or `\r`.
fn read_stl_ascii(bytes: &[u8], path: &Path) -> Result<Mesh> {
    let mut mesh = Mesh::default();
    let mut pending: Vec<DVec3> = Vec::new();
    let flush = |pending: &mut Vec<DVec3>, mesh: &mut Mesh, line_no: usize| -> Result<()> {
        if pending.len() < 3 {
            return Err(Error::format(
                path,
                format!("line {}: a facet has fewer than 3 vertices", line_no + 1),
            ));
        }
        let base = mesh.positions.len() as u32;
        mesh.positions.extend_from_slice(pending);
        for k in 1..pending.len() as u32 - 1 {
            mesh.triangles.push([base, base + k, base + k + 1]);
        }
        pending.clear();
        Ok(())
    };
    let text = strip_bom(bytes);
    for (line_no, line) in text.split(|&c| c == b'\n' || c == b'\r').enumerate() {
        let mut w = line
            .split(|c| c.is_ascii_whitespace())
            .filter(|w| !w.is_empty());
        let Some(key) = w.next() else { continue };
        if key.eq_ignore_ascii_case(b"vertex") {
            let mut c = [0.0; 3];
            for x in &mut c {
                *x = w
                    .next()
                    .and_then(|s| std::str::from_utf8(s).ok())
                    .and_then(|s| s.parse::<f64>().ok())
                    .ok_or_else(|| {
                        Error::format(
                            path,
                            format!("line {}: a vertex needs three numbers", line_no + 1),
                        )
                    })?;
            }
            pending.push(DVec3::from_array(c));
        } else if key.eq_ignore_ascii_case(b"endloop")
            || (key.eq_ignore_ascii_case(b"endfacet") && !pending.is_empty())
        {
            flush(&mut pending, &mut mesh, line_no)?;
        }
    }
    if !pending.is_empty() {
        return Err(Error::format(
            path,
            "the ASCII STL ends inside a facet: it is truncated; export it again",
        ));
    }
    if mesh.triangles.is_empty() {
        return Err(Error::format(path, "the ASCII STL holds no facets"));
    }
    Ok(mesh)
}

#[derive(Clone, Copy, PartialEq)]
enum PlyEncoding {
    Ascii,
    Le,
    Be,
}

#[derive(Clone, Copy)]
enum PlyType {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl PlyType {
    fn parse(s: &str) -> Option<PlyType> {
        Some(match s {
            "char" | "int8" => PlyType::I8,
            "uchar" | "uint8" => PlyType::U8,
            "short" | "int16" => PlyType::I16,
            "ushort" | "uint16" => PlyType::U16,
            "int" | "int32" => PlyType::I32,
            "uint" | "uint32" => PlyType::U32,
            "float" | "float32" => PlyType::F32,
            "double" | "float64" => PlyType::F64,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            PlyType::I8 | PlyType::U8 => 1,
            PlyType::I16 | PlyType::U16 => 2,
            PlyType::I32 | PlyType::U32 | PlyType::F32 => 4,
            PlyType::F64 => 8,
        }
    }
}

enum PlyProp {
    Scalar(String, PlyType),
    List(String, PlyType, PlyType),
}

struct PlyElement {
    name: String,
    count: usize,
    props: Vec<PlyProp>,
}

struct PlyReader<'a> {
    data: &'a [u8],
    pos: usize,
    enc: PlyEncoding,
    words: std::str::SplitAsciiWhitespace<'a>,
}

impl PlyReader<'_> {
    fn value(&mut self, t: PlyType) -> Option<f64> {
        if self.enc == PlyEncoding::Ascii {
            return self.words.next()?.parse::<f64>().ok();
        }
        let n = t.size();
        let b = self.data.get(self.pos..self.pos + n)?;
        self.pos += n;
        let mut a = [0u8; 8];
        a[..n].copy_from_slice(b);
        if self.enc == PlyEncoding::Be {
            a[..n].reverse();
        }
        Some(match t {
            PlyType::I8 => a[0] as i8 as f64,
            PlyType::U8 => a[0] as f64,
            PlyType::I16 => i16::from_le_bytes([a[0], a[1]]) as f64,
            PlyType::U16 => u16::from_le_bytes([a[0], a[1]]) as f64,
            PlyType::I32 => i32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            PlyType::U32 => u32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            PlyType::F32 => f32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            PlyType::F64 => f64::from_le_bytes(a),
        })
    }
}

/// The longest PLY face (vertices) we read.
const MAX_PLY_FACE: usize = 1 << 20;

impl PlyElement {
    /// The fewest bytes (binary) or whitespace-separated words (ASCII) one record takes:
    /// every scalar and every list's count, with empty lists.
    fn min_record(&self, enc: PlyEncoding) -> usize {
        self.props
            .iter()
            .map(|p| match (p, enc) {
                (_, PlyEncoding::Ascii) => 1,
                (PlyProp::Scalar(_, t), _) => t.size(),
                (PlyProp::List(_, ct, _), _) => ct.size(),
            })
            .sum()
    }
    fn has(&self, name: &str) -> bool {
        self.props.iter().any(|p| match p {
            PlyProp::Scalar(n, _) | PlyProp::List(n, _, _) => n == name,
        })
    }
}

fn read_ply(bytes: &[u8], path: &Path) -> Result<Mesh> {
    let bad = |m: &str| Error::format(path, m.to_string());
    let end = bytes
        .windows(10)
        .position(|w| w == b"end_header")
        .ok_or_else(|| bad("the PLY header has no end_header line; the file is damaged"))?;
    let header = String::from_utf8_lossy(&bytes[..end]);
    let mut body = end + 10;
    while body < bytes.len() && (bytes[body] == b'\r' || bytes[body] == b'\n') {
        body += 1;
        if bytes[body - 1] == b'\n' {
            break;
        }
    }
    let mut enc = None;
    let mut elements: Vec<PlyElement> = Vec::new();
    for line in header.split(['\n', '\r']) {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w.as_slice() {
            ["format", "ascii", ..] => enc = Some(PlyEncoding::Ascii),
            ["format", "binary_little_endian", ..] => enc = Some(PlyEncoding::Le),
            ["format", "binary_big_endian", ..] => enc = Some(PlyEncoding::Be),
            ["element", name, count] => elements.push(PlyElement {
                name: name.to_string(),
                count: count
                    .parse()
                    .map_err(|_| bad("a PLY element count is not a whole number"))?,
                props: Vec::new(),
            }),
            ["property", "list", ct, it, name] => {
                let e = elements
                    .last_mut()
                    .ok_or_else(|| bad("a PLY property comes before any element"))?;
                let ct = PlyType::parse(ct).ok_or_else(|| bad("unknown PLY list count type"))?;
                let it = PlyType::parse(it).ok_or_else(|| bad("unknown PLY list item type"))?;
                e.props.push(PlyProp::List(name.to_string(), ct, it));
            }
            ["property", t, name] => {
                let e = elements
                    .last_mut()
                    .ok_or_else(|| bad("a PLY property comes before any element"))?;
                let t = PlyType::parse(t).ok_or_else(|| bad("unknown PLY property type"))?;
                e.props.push(PlyProp::Scalar(name.to_string(), t));
            }
            _ => {}
        }
    }
    let enc = enc.ok_or_else(|| bad("the PLY header has no format line"))?;
    let body_bytes = bytes.get(body..).unwrap_or_default();
    let text_body = if enc == PlyEncoding::Ascii {
        std::str::from_utf8(body_bytes).map_err(|_| bad("the ASCII PLY body is not text"))?
    } else {
        ""
    };
    let truncated = || {
        Error::format(
            path,
            "the PLY file ends before all its elements are read: it is truncated; export it again",
        )
    };
    // Every count is checked against what the body can hold before anything is read or
    // allocated: a record takes at least `min_record` bytes (binary) or words (ASCII, and a
    // word takes at least two bytes with its separator).
    let capacity = match enc {
        PlyEncoding::Ascii => body_bytes.len() / 2 + 1,
        _ => body_bytes.len(),
    };
    let mut need = 0usize;
    for e in &elements {
        if e.name == "vertex" && e.count > 0 && !(e.has("x") && e.has("y") && e.has("z")) {
            return Err(bad(
                "the PLY vertex element has no x, y and z properties; export the mesh again",
            ));
        }
        if e.name == "face" && e.count > 0 && !(e.has("vertex_indices") || e.has("vertex_index")) {
            return Err(bad(
                "the PLY face element has no vertex_indices list; export the mesh again",
            ));
        }
        need = e
            .count
            .checked_mul(e.min_record(enc))
            .and_then(|n| n.checked_add(need))
            .filter(|&n| n <= capacity)
            .ok_or_else(truncated)?;
    }
    let mut r = PlyReader {
        data: bytes,
        pos: body,
        enc,
        words: text_body.split_ascii_whitespace(),
    };
    let mut mesh = Mesh::default();
    for e in &elements {
        if e.props.is_empty() {
            continue;
        }
        if e.name == "vertex" {
            mesh.positions.reserve(e.count);
        }
        for _ in 0..e.count {
            let mut xyz = [0.0f64; 3];
            let mut face: Vec<u32> = Vec::new();
            for p in &e.props {
                match p {
                    PlyProp::Scalar(name, t) => {
                        let v = r.value(*t).ok_or_else(truncated)?;
                        match name.as_str() {
                            "x" => xyz[0] = v,
                            "y" => xyz[1] = v,
                            "z" => xyz[2] = v,
                            _ => {}
                        }
                    }
                    PlyProp::List(name, ct, it) => {
                        let n = r.value(*ct).ok_or_else(truncated)?;
                        if !(0.0..=MAX_PLY_FACE as f64).contains(&n) || n.fract() != 0.0 {
                            return Err(bad(
                                "a PLY list has an impossible length; the file is damaged",
                            ));
                        }
                        let n = n as usize;
                        let left = match enc {
                            PlyEncoding::Ascii => capacity,
                            _ => bytes.len().saturating_sub(r.pos) / it.size(),
                        };
                        if n > left {
                            return Err(truncated());
                        }
                        let is_index = name == "vertex_indices" || name == "vertex_index";
                        if is_index {
                            face.reserve(n);
                        }
                        for _ in 0..n {
                            let v = r.value(*it).ok_or_else(truncated)?;
                            if is_index {
                                if !(0.0..=u32::MAX as f64).contains(&v) || v.fract() != 0.0 {
                                    return Err(bad(
                                        "a PLY face has a vertex index that is not a whole number from 0; the file is damaged",
                                    ));
                                }
                                face.push(v as u32);
                            }
                        }
                    }
                }
            }
            if e.name == "vertex" {
                mesh.positions.push(DVec3::from_array(xyz));
            } else if e.name == "face" && face.len() >= 3 {
                for k in 1..face.len() - 1 {
                    mesh.triangles.push([face[0], face[k], face[k + 1]]);
                }
            }
        }
    }
    Ok(mesh)
}

/// Writes a binary STL (f32 coordinates, mm) to `out`.
pub fn write_stl(mesh: &Mesh, out: &mut impl Write) -> std::io::Result<()> {
    let mut header = [0u8; 80];
    let tag = b"screwsplit binary STL, units mm";
    header[..tag.len()].copy_from_slice(tag);
    out.write_all(&header)?;
    out.write_all(&(mesh.triangles.len() as u32).to_le_bytes())?;
    let mut rec = [0u8; 50];
    for t in 0..mesh.triangles.len() {
        let [a, b, c] = mesh.corners(t);
        let n = (b - a).cross(c - a).normalize_or_zero();
        for (k, v) in [n, a, b, c].iter().enumerate() {
            for j in 0..3 {
                let o = 12 * k + 4 * j;
                rec[o..o + 4].copy_from_slice(&(v[j] as f32).to_le_bytes());
            }
        }
        out.write_all(&rec)?;
    }
    Ok(())
}

/// Writes a Wavefront OBJ (full f64 precision, mm) to `out`.
pub fn write_obj(mesh: &Mesh, out: &mut impl Write) -> std::io::Result<()> {
    writeln!(out, "# screwsplit OBJ, units mm")?;
    for p in &mesh.positions {
        writeln!(out, "v {} {} {}", p.x, p.y, p.z)?;
    }
    for t in &mesh.triangles {
        writeln!(out, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1)?;
    }
    Ok(())
}

/// Writes a 3MF package with one object per `(name, mesh)` (unit mm), each a build item,
/// and `thumbnail` (PNG bytes) as `Metadata/thumbnail.png` where given, related to the
/// package as PrusaSlicer relates its thumbnail.
pub fn write_3mf(
    objects: &[(String, &Mesh)],
    thumbnail: Option<&[u8]>,
    out: &mut (impl Write + std::io::Seek),
) -> std::io::Result<()> {
    write_3mf_with(&ThreeMfModel::new(objects)?, thumbnail, out)
}

/// The 3MF options of every part: Deflate at its fastest level (level 6 took half of a
/// whole `cut` at 110k triangles, 0.77 s → 0.44 s, for a file 27% smaller) and no time
/// stamp, so a package is a function of its content.
fn zip_options() -> zip::write::SimpleFileOptions {
    zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated)
        .compression_level(Some(1))
        .last_modified_time(zip::DateTime::default())
}

fn zip_to_io(e: zip::result::ZipError) -> std::io::Error {
    std::io::Error::other(e.to_string())
}

/// The model part of a 3MF package (`3D/3dmodel.model`), compressed, on its own: most of
/// the work of writing a package, done before its thumbnail is known.
pub struct ThreeMfModel {
    /// A zip archive holding only the model part.
    archive: Vec<u8>,
}

impl ThreeMfModel {
    /// The model part of one object per `(name, mesh)` (unit mm), each a build item.
    pub fn new(objects: &[(String, &Mesh)]) -> std::io::Result<ThreeMfModel> {
        let mut zip = zip::ZipWriter::new(Cursor::new(Vec::new()));
        zip.start_file("3D/3dmodel.model", zip_options())
            .map_err(zip_to_io)?;
        write_model_xml(objects, &mut zip)?;
        Ok(ThreeMfModel {
            archive: zip.finish().map_err(zip_to_io)?.into_inner(),
        })
    }
}

/// [`write_3mf`] of a model part made beforehand: the package's other parts are written,
/// and the model's compressed bytes copied after them as they are.
pub fn write_3mf_with(
    model: &ThreeMfModel,
    thumbnail: Option<&[u8]>,
    out: &mut (impl Write + std::io::Seek),
) -> std::io::Result<()> {
    let opts = zip_options();
    let mut zip = zip::ZipWriter::new(out);
    zip.start_file("[Content_Types].xml", opts)
        .map_err(zip_to_io)?;
    zip.write_all(
        br#"<?xml version="1.0" encoding="UTF-8"?>
<Types xmlns="http://schemas.openxmlformats.org/package/2006/content-types">
 <Default Extension="rels" ContentType="application/vnd.openxmlformats-package.relationships+xml"/>
 <Default Extension="model" ContentType="application/vnd.ms-package.3dmanufacturing-3dmodel+xml"/>
 <Default Extension="png" ContentType="image/png"/>
</Types>
"#,
    )?;
    zip.start_file("_rels/.rels", opts).map_err(zip_to_io)?;
    zip.write_all(br#"<?xml version="1.0" encoding="UTF-8"?>
<Relationships xmlns="http://schemas.openxmlformats.org/package/2006/relationships">
 <Relationship Target="/3D/3dmodel.model" Id="rel0" Type="http://schemas.microsoft.com/3dmanufacturing/2013/01/3dmodel"/>
"#)?;
    if thumbnail.is_some() {
        zip.write_all(br#" <Relationship Target="/Metadata/thumbnail.png" Id="rel1" Type="http://schemas.openxmlformats.org/package/2006/relationships/metadata/thumbnail"/>
"#)?;
    }
    zip.write_all(b"</Relationships>\n")?;
    if let Some(png) = thumbnail {
        zip.start_file("Metadata/thumbnail.png", opts)
            .map_err(zip_to_io)?;
        zip.write_all(png)?;
    }
    let part = zip::ZipArchive::new(Cursor::new(model.archive.as_slice())).map_err(zip_to_io)?;
    zip.merge_archive(part).map_err(zip_to_io)?;
    zip.finish().map_err(zip_to_io)?;
    Ok(())
}

/// Vertices or triangles per chunk of [`write_model_xml`].
const XML_CHUNK: usize = 1 << 14;

/// Chunks [`write_model_xml`] formats at once (on every core) before writing them: it
/// bounds the text held in memory (about 12 MB) whatever the mesh's size.
const XML_BATCH: usize = 16;

/// Writes the 3MF model part (`3D/3dmodel.model`) of `objects` to `out`, formatted in
/// chunks on every core. Coordinates are written as f32 in the shortest form that reads
/// back to the same f32 (`zmij`: `12.5`, `1e-7`); indices as integers (`itoa`). The vertex
/// and triangle lines are not indented: a tenth less text to compress.
fn write_model_xml(objects: &[(String, &Mesh)], out: &mut impl Write) -> std::io::Result<()> {
    use rayon::prelude::*;
    fn batched<T: Sync>(
        items: &[T],
        out: &mut impl Write,
        line: impl Fn(&mut Vec<u8>, &T) + Sync,
    ) -> std::io::Result<()> {
        for batch in items.chunks(XML_CHUNK * XML_BATCH) {
            let text: Vec<Vec<u8>> = batch
                .par_chunks(XML_CHUNK)
                .map(|chunk| {
                    let mut b = Vec::with_capacity(chunk.len() * 48);
                    for it in chunk {
                        line(&mut b, it);
                    }
                    b
                })
                .collect();
            for t in text {
                out.write_all(&t)?;
            }
        }
        Ok(())
    }
    out.write_all(b"<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<model unit=\"millimeter\" xml:lang=\"en-US\" xmlns=\"http://schemas.microsoft.com/3dmanufacturing/core/2015/02\">\n <metadata name=\"Application\">screwsplit</metadata>\n <resources>\n")?;
    for (i, (name, mesh)) in objects.iter().enumerate() {
        out.write_all(
            format!(
                "  <object id=\"{}\" type=\"model\" name=\"{}\">\n   <mesh>\n    <vertices>\n",
                i + 1,
                xml_escape(name)
            )
            .as_bytes(),
        )?;
        batched(&mesh.positions, out, |b, p| {
            let mut f = zmij::Buffer::new();
            b.extend_from_slice(b"<vertex x=\"");
            b.extend_from_slice(f.format(p.x as f32).as_bytes());
            b.extend_from_slice(b"\" y=\"");
            b.extend_from_slice(f.format(p.y as f32).as_bytes());
            b.extend_from_slice(b"\" z=\"");
            b.extend_from_slice(f.format(p.z as f32).as_bytes());
            b.extend_from_slice(b"\"/>\n");
        })?;
        out.write_all(b"    </vertices>\n    <triangles>\n")?;
        batched(&mesh.triangles, out, |b, t| {
            let mut f = itoa::Buffer::new();
            b.extend_from_slice(b"<triangle v1=\"");
            b.extend_from_slice(f.format(t[0]).as_bytes());
            b.extend_from_slice(b"\" v2=\"");
            b.extend_from_slice(f.format(t[1]).as_bytes());
            b.extend_from_slice(b"\" v3=\"");
            b.extend_from_slice(f.format(t[2]).as_bytes());
            b.extend_from_slice(b"\"/>\n");
        })?;
        out.write_all(b"    </triangles>\n   </mesh>\n  </object>\n")?;
    }
    out.write_all(b" </resources>\n <build>\n")?;
    for i in 0..objects.len() {
        out.write_all(format!("  <item objectid=\"{}\"/>\n", i + 1).as_bytes())?;
    }
    out.write_all(b" </build>\n</model>\n")
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Writes `mesh` to `path` in the format its extension names (STL, OBJ or 3MF).
pub fn save(mesh: &Mesh, path: &Path) -> Result<()> {
    let mut buf = Vec::new();
    match Format::from_path(path) {
        Some(Format::Stl) => write_stl(mesh, &mut buf),
        Some(Format::Obj) => write_obj(mesh, &mut buf),
        Some(Format::ThreeMf) => {
            let mut c = Cursor::new(Vec::new());
            let name = path
                .file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or("part")
                .to_string();
            let r = write_3mf(&[(name, mesh)], None, &mut c);
            buf = c.into_inner();
            r
        }
        _ => {
            return Err(Error::format(
                path,
                "unknown output format; use .stl, .obj or .3mf",
            ))
        }
    }
    .map_err(|e| Error::io(path, e))?;
    std::fs::write(path, buf).map_err(|e| Error::io(path, e))
}
