//! Hostile input, built by our own generators: files that lie about their counts, nest or
//! fan out without end, hold NaN or truncated data, valid-but-unusual files, nonsense
//! parameters on the command line and in project files, and outputs that would overwrite
//! their inputs. Each runs the real CLI in a child process under `prlimit --as` and a time
//! limit, and must end in a one-line error (or a correct result): never an abort, a hang,
//! or a changed file.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::support::*;

/// Address space a CLI child may use (the test binary itself maps a few hundred MB).
const MEMORY_LIMIT_BYTES: u64 = 3 << 30;
/// Wall time a CLI child may take before the test calls it a hang.
const TIME_LIMIT: Duration = Duration::from_secs(60);

#[test]
#[ignore = "run by the hostile-input tests in a child process"]
fn cli_child() {
    let args: Vec<String> = serde_json::from_str(
        &std::env::var("SCREWSPLIT_CLI_ARGS").expect("the hostile-input tests run this"),
    )
    .expect("arguments as JSON");
    let code = screwsplit_app::cli::run(&args, &mut std::io::stdout(), &mut std::io::stderr());
    std::process::exit(code);
}

/// How a CLI child ended.
#[derive(Debug)]
struct Ended {
    code: Option<i32>,
    stderr: String,
    seconds: f64,
}

/// Runs `screwsplit ARGS` in a child process with bounded memory and time.
fn limited(args: &[&str]) -> Ended {
    let mut all = vec!["screwsplit".to_string()];
    all.extend(args.iter().map(|s| s.to_string()));
    let t = Instant::now();
    let mut child = Command::new("prlimit")
        .arg(format!("--as={MEMORY_LIMIT_BYTES}"))
        .arg("--")
        .arg(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "hostile::cli_child",
            "--ignored",
            "--nocapture",
            "--test-threads=1",
        ])
        .env("SCREWSPLIT_CLI_ARGS", serde_json::to_string(&all).unwrap())
        .env("RAYON_NUM_THREADS", "2")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("prlimit (util-linux) runs");
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t.elapsed() > TIME_LIMIT {
            let _ = child.kill();
            panic!("screwsplit {args:?} ran past {TIME_LIMIT:?}: a hang");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut stderr = String::new();
    use std::io::Read as _;
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut stderr)
        .unwrap();
    Ended {
        code: status.code(),
        stderr,
        seconds: t.elapsed().as_secs_f64(),
    }
}

/// Our lines on stderr (the test harness adds none there; a panic or abort would).
fn lines(e: &Ended) -> Vec<&str> {
    e.stderr.lines().filter(|l| !l.trim().is_empty()).collect()
}

/// Asserts the child failed cleanly: exit code 1 or 2, one `screwsplit:` line (plus
/// `warning:` lines) holding `words`, short.
fn refused(args: &[&str], words: &str) -> String {
    let e = limited(args);
    assert!(
        matches!(e.code, Some(1) | Some(2)),
        "screwsplit {args:?} did not fail cleanly: {e:?}"
    );
    let errors: Vec<&str> = lines(&e)
        .into_iter()
        .filter(|l| !l.contains("warning:") && !l.contains("repaired the model"))
        .collect();
    assert_eq!(errors.len(), 1, "one error line: {e:?}");
    let msg = errors[0];
    assert!(msg.starts_with("screwsplit: "), "{msg}");
    assert!(
        msg.to_lowercase().contains(&words.to_lowercase()),
        "{args:?}: {msg:?} lacks {words:?}"
    );
    assert!(msg.chars().count() < 400, "long message: {msg}");
    assert!(e.seconds < 30.0, "{args:?} took {} s", e.seconds);
    msg.to_string()
}

/// Asserts the child succeeded.
fn accepted(args: &[&str]) -> Ended {
    let e = limited(args);
    assert_eq!(e.code, Some(0), "screwsplit {args:?} failed: {e:?}");
    e
}

fn dir(name: &str) -> Scratch {
    Scratch::dir(&format!("hostile-{name}"))
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn write(d: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = d.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

/// A closed unit-ish cube (mm), 12 triangles, outward.
fn cube(size: f64, at: [f64; 3]) -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
    let mut v = Vec::new();
    for i in 0..8 {
        v.push([
            at[0] + size * (i & 1) as f64,
            at[1] + size * ((i >> 1) & 1) as f64,
            at[2] + size * ((i >> 2) & 1) as f64,
        ]);
    }
    let f = vec![
        [0, 2, 1],
        [1, 2, 3],
        [4, 5, 6],
        [5, 7, 6],
        [0, 1, 4],
        [1, 5, 4],
        [2, 6, 3],
        [3, 6, 7],
        [0, 4, 2],
        [2, 4, 6],
        [1, 3, 5],
        [3, 7, 5],
    ];
    (v, f)
}

fn stl_ascii(v: &[[f64; 3]], f: &[[u32; 3]], name: &[u8]) -> Vec<u8> {
    let mut out = b"solid ".to_vec();
    out.extend_from_slice(name);
    out.push(b'\n');
    for t in f {
        out.extend_from_slice(b" facet normal 0 0 0\n  outer loop\n");
        for &i in t {
            let p = v[i as usize];
            writeln!(out, "   vertex {} {} {}", p[0], p[1], p[2]).unwrap();
        }
        out.extend_from_slice(b"  endloop\n endfacet\n");
    }
    out.extend_from_slice(b"endsolid\n");
    out
}

fn stl_binary(v: &[[f64; 3]], f: &[[u32; 3]], header: &[u8]) -> Vec<u8> {
    let mut out = vec![b' '; 80];
    out[..header.len()].copy_from_slice(header);
    out.extend_from_slice(&(f.len() as u32).to_le_bytes());
    for t in f {
        out.extend_from_slice(&[0u8; 12]);
        for &i in t {
            for c in v[i as usize] {
                out.extend_from_slice(&(c as f32).to_le_bytes());
            }
        }
        out.extend_from_slice(&[0u8; 2]);
    }
    out
}

fn obj(v: &[[f64; 3]], faces: &[Vec<u32>], eol: &str) -> Vec<u8> {
    let mut out = String::new();
    for p in v {
        out += &format!("v {} {} {}{eol}", p[0], p[1], p[2]);
    }
    for f in faces {
        out += "f";
        for i in f {
            out += &format!(" {}", i + 1);
        }
        out += eol;
    }
    out.into_bytes()
}

fn ply_ascii(v: &[[f64; 3]], faces: &[Vec<u32>]) -> Vec<u8> {
    let mut out = format!(
        "ply\nformat ascii 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nelement face {}\nproperty list uint int vertex_indices\nend_header\n",
        v.len(),
        faces.len()
    );
    for p in v {
        out += &format!("{} {} {}\n", p[0], p[1], p[2]);
    }
    for f in faces {
        out += &f.len().to_string();
        for i in f {
            out += &format!(" {i}");
        }
        out += "\n";
    }
    out.into_bytes()
}

/// A 3MF package holding `model` (the XML of 3D/3dmodel.model).
fn threemf(model: &str) -> Vec<u8> {
    let mut buf = std::io::Cursor::new(Vec::new());
    {
        let mut z = zip::ZipWriter::new(&mut buf);
        let o = zip::write::SimpleFileOptions::default();
        z.start_file("[Content_Types].xml", o).unwrap();
        z.write_all(br#"<?xml version="1.0" encoding="UTF-8"?><Types xmlns="http://schemas.openxmlformats.org/package/2006/content-types"><Default Extension="model" ContentType="application/vnd.ms-package.3dmanufacturing-3dmodel+xml"/></Types>"#).unwrap();
        z.start_file("3D/3dmodel.model", o).unwrap();
        z.write_all(model.as_bytes()).unwrap();
        z.finish().unwrap();
    }
    buf.into_inner()
}

fn mesh_xml(id: u32, v: &[[f64; 3]], f: &[[u32; 3]]) -> String {
    let mut x = format!("<object id=\"{id}\" type=\"model\"><mesh><vertices>");
    for p in v {
        x += &format!("<vertex x=\"{}\" y=\"{}\" z=\"{}\"/>", p[0], p[1], p[2]);
    }
    x += "</vertices><triangles>";
    for t in f {
        x += &format!(
            "<triangle v1=\"{}\" v2=\"{}\" v3=\"{}\"/>",
            t[0], t[1], t[2]
        );
    }
    x + "</triangles></mesh></object>"
}

fn model_xml(resources: &str, build: &str) -> String {
    format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?><model unit=\"millimeter\" xmlns=\"http://schemas.microsoft.com/3dmanufacturing/core/2015/02\"><resources>{resources}</resources><build>{build}</build></model>"
    )
}

/// Objects 2..=levels+1, each holding `fan` components of the next; the last is a cube.
fn nested_3mf(levels: u32, fan: u32) -> Vec<u8> {
    let (v, f) = cube(10.0, [0.0; 3]);
    let last = levels + 1;
    let mut res = mesh_xml(last, &v, &f);
    for id in (1..last).rev() {
        res += &format!("<object id=\"{id}\" type=\"model\"><components>");
        for k in 0..fan {
            res += &format!(
                "<component objectid=\"{}\" transform=\"1 0 0 0 1 0 0 0 1 {} 0 0\"/>",
                id + 1,
                11 * k
            );
        }
        res += "</components></object>";
    }
    threemf(&model_xml(&res, "<item objectid=\"1\"/>"))
}

#[test]
fn files_that_lie_about_their_counts_are_refused_before_anything_is_allocated() {
    let d = dir("counts");
    let tetra_v = [
        [0.0, 0.0, 0.0],
        [10.0, 0.0, 0.0],
        [0.0, 10.0, 0.0],
        [0.0, 0.0, 10.0],
    ];
    let tetra_f = vec![vec![0, 2, 1], vec![0, 1, 3], vec![0, 3, 2], vec![1, 2, 3]];
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        (
            "huge-vertex-count.ply",
            b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n".to_vec(),
            "truncated",
        ),
        (
            "huge-ascii-count.ply",
            b"ply\nformat ascii 1.0\nelement vertex 1000000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n".to_vec(),
            "truncated",
        ),
        (
            "count-overflow.ply",
            b"ply\nformat binary_little_endian 1.0\nelement vertex 18446744073709551615\nproperty double x\nproperty double y\nproperty double z\nend_header\n".to_vec(),
            "truncated",
        ),
        (
            "huge-list.ply",
            b"ply\nformat binary_little_endian 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uint uint vertex_indices\nend_header\n\xff\xff\xff\x00".to_vec(),
            "PLY",
        ),
        (
            "vertex-without-xyz.ply",
            b"ply\nformat ascii 1.0\nelement vertex 1000000000000000000\nend_header\n".to_vec(),
            "no x, y and z",
        ),
        (
            "float-face-index.ply",
            {
                let mut t = String::from_utf8(ply_ascii(&tetra_v, &tetra_f)).unwrap();
                t = t.replace("property list uint int", "property list uint float");
                t = t.replace("\n3 0 2 1\n", "\n3 0 2.7 1\n");
                t.into_bytes()
            },
            "whole number",
        ),
        (
            "truncated.stl",
            stl_binary(&tetra_v, &[[0, 2, 1], [0, 1, 3]], b"binary")
                .into_iter()
                .take(100)
                .collect(),
            "truncated",
        ),
        (
            "lying-count.stl",
            {
                let mut b = stl_binary(&tetra_v, &[[0, 2, 1]], b"binary");
                b[80..84].copy_from_slice(&u32::MAX.to_le_bytes());
                b
            },
            "4294967295 triangles",
        ),
        ("empty.obj", Vec::new(), "empty"),
        ("empty.3mf", Vec::new(), "empty"),
        ("nan.obj", b"v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".to_vec(), "NaN"),
        (
            "fan-out.3mf",
            nested_3mf(16, 10),
            "expands to",
        ),
        (
            "cycle.3mf",
            threemf(&model_xml(
                "<object id=\"1\"><components><component objectid=\"2\"/></components></object><object id=\"2\"><components><component objectid=\"1\"/></components></object>",
                "<item objectid=\"1\"/>",
            )),
            "contains itself",
        ),
        (
            "nan-transform.3mf",
            {
                let (v, f) = cube(10.0, [0.0; 3]);
                threemf(&model_xml(
                    &mesh_xml(1, &v, &f),
                    "<item objectid=\"1\" transform=\"1 0 0 0 1 0 0 0 1 NaN 0 0\"/>",
                ))
            },
            "twelve finite numbers",
        ),
        (
            "not-a-zip.3mf",
            b"PK\x03\x04 this is no zip".to_vec(),
            "3MF",
        ),
    ];
    for (name, bytes, words) in &cases {
        let p = write(&d, name, bytes);
        refused(&["info", s(&p)], words);
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn valid_but_unusual_files_are_read() {
    let d = dir("unusual");
    let (v, f) = cube(20.0, [0.0; 3]);
    let faces: Vec<Vec<u32>> = f.iter().map(|t| t.to_vec()).collect();
    let mut bom = b"\xEF\xBB\xBF".to_vec();
    bom.extend(stl_ascii(&v, &f, b"cube"));
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("bom.stl", bom),
        ("solid-header.stl", stl_binary(&v, &f, b"solid but binary")),
        ("latin1-name.stl", stl_ascii(&v, &f, b"caf\xe9 cr\xe8me")),
        ("cr-only.obj", obj(&v, &faces, "\r")),
        ("crlf.obj", obj(&v, &faces, "\r\n")),
        ("nested-17-levels.3mf", nested_3mf(17, 1)),
        ("junk-element.ply", {
            let t = String::from_utf8(ply_ascii(&v, &faces))
                .unwrap()
                .replace("end_header", "element junk 1000000000000000000\nend_header");
            t.into_bytes()
        }),
    ];
    for (name, bytes) in &cases {
        let p = write(&d, name, bytes);
        let e = accepted(&["info", s(&p), "--json"]);
        assert!(e.seconds < 30.0, "{name}: {} s", e.seconds);
    }
    // The same through the library, to check what was read.
    for (name, _) in &cases {
        let m = screwsplit_core::mesh::io::load(&d.join(name)).unwrap();
        assert_eq!(m.triangles.len(), 12, "{name}");
        let want = if name.ends_with(".3mf") {
            1000.0
        } else {
            8000.0
        };
        assert!(
            (m.signed_volume() - want).abs() < 1e-6,
            "{name}: {}",
            m.signed_volume()
        );
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// A prism whose two caps are each one `n`-gon face (triangulated as a fan by the reader)
/// and whose sides are `n` quads: long thin triangles everywhere.
fn prism(n: usize) -> (Vec<[f64; 3]>, Vec<Vec<u32>>) {
    let mut v = Vec::new();
    for z in [0.0, 30.0] {
        for i in 0..n {
            let a = std::f64::consts::TAU * i as f64 / n as f64;
            v.push([50.0 * a.cos(), 50.0 * a.sin(), z]);
        }
    }
    let n32 = n as u32;
    let bottom: Vec<u32> = (0..n32).rev().collect();
    let top: Vec<u32> = (n32..2 * n32).collect();
    let mut faces = vec![bottom, top];
    for i in 0..n32 {
        let j = (i + 1) % n32;
        faces.push(vec![i, j, n32 + j, n32 + i]);
    }
    (v, faces)
}

#[test]
fn a_hundred_thousand_sided_face_is_read_and_checked_in_seconds() {
    let d = dir("fan");
    let (v, faces) = prism(100_000);
    let obj_path = write(&d, "prism.obj", &obj(&v, &faces, "\n"));
    let ply_path = write(&d, "prism.ply", &ply_ascii(&v, &faces));
    for p in [&obj_path, &ply_path] {
        let e = accepted(&["info", s(p), "--json"]);
        assert!(e.seconds < 20.0, "{}: {} s", p.display(), e.seconds);
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn nonsense_parameters_are_refused_with_their_range() {
    let d = dir("params");
    let out = d.join("parts");
    let o = s(&out);
    let sec = "85,45,5,1,0,0";
    for (flag, value, words) in [
        ("--pitch", "0", "thread pitch"),
        ("--pitch", "NaN", "thread pitch NaN"),
        ("--pitch", "-1", "thread pitch -1"),
        ("--pitch", "1e-6", "give 0.5 to 10 mm"),
        ("--pitch", "1e-3", "thread pitch"),
        ("--clearance", "-0.2", "clearance"),
        ("--bolt-ratio", "5", "bolt ratio"),
        ("--min-wall", "-1", "minimum wall"),
        ("--length", "1e9", "thread length"),
        ("--voxels", "100000", "--voxels"),
        ("--voxels", "-3", "--voxels"),
        ("--scale", "0", "scale factor"),
        ("--scale-to", "-5", "scaled size"),
        ("--solidify", "100000", "--solidify"),
    ] {
        refused(
            &["cut", "@demo", "--section", sec, flag, value, "--out", o],
            words,
        );
        // The `--flag=value` spelling reaches the same check.
        refused(
            &[
                "cut",
                "@demo",
                "--section",
                sec,
                &format!("{flag}={value}"),
                "--out",
                o,
            ],
            words,
        );
    }
    refused(
        &[
            "cut",
            "@demo",
            "--section",
            sec,
            "--connector",
            "stud",
            "--pitch",
            "1e-4",
            "--out",
            o,
        ],
        "thread pitch",
    );
    refused(
        &["cut", "@demo", "--section", "0,0,0,0,0,0", "--out", o],
        "normal",
    );
    refused(
        &["cut", "@demo", "--section", "nan,0,0,1,0,0", "--out", o],
        "section",
    );
    assert!(!out.exists(), "nothing was written");
    let _ = std::fs::remove_dir_all(&d);
}

/// A project file for the demo with `edit` applied to its JSON.
fn project_with(d: &Path, name: &str, edit: impl Fn(&mut serde_json::Value)) -> PathBuf {
    let p = d.join(name);
    let (code, _, err) = {
        let mut a = vec!["screwsplit".to_string()];
        for x in ["cut", "@demo", "--section", "85,45,5,1,0,0", "--out"] {
            a.push(x.into());
        }
        a.push(s(&d.join(format!("{name}-parts"))).into());
        a.push("--save".into());
        a.push(s(&p).into());
        let mut out = Vec::new();
        let mut err = Vec::new();
        let code = screwsplit_app::cli::run(&a, &mut out, &mut err);
        (code, out, String::from_utf8(err).unwrap())
    };
    assert_eq!(code, 0, "{err}");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    edit(&mut v);
    std::fs::write(&p, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    p
}

#[test]
fn nonsense_in_a_project_file_is_refused_and_a_long_normal_is_normalised() {
    let d = dir("project");
    type Edit = Box<dyn Fn(&mut serde_json::Value)>;
    let cases: Vec<(&str, Edit, &str)> = vec![
        (
            "pitch",
            Box::new(|v| v["cuts"][0]["params"]["connector"]["pitch_mm"] = 1e-6.into()),
            "thread pitch",
        ),
        (
            "printer",
            Box::new(|v| v["printer"]["build_volume_mm"][1] = 0.0.into()),
            "build volume",
        ),
        (
            "version",
            Box::new(|v| v["version"] = 0.into()),
            "version 0",
        ),
        (
            "ratio",
            Box::new(|v| v["cuts"][0]["params"]["connector"]["bolt_ratio"] = (-1.0).into()),
            "bolt ratio",
        ),
        (
            "voxels",
            Box::new(|v| v["cuts"][0]["params"]["voxel_resolution"] = 100000.into()),
            "voxels",
        ),
        (
            "clearance",
            Box::new(|v| v["cuts"][0]["params"]["connector"]["clearance_mm"] = (-0.5).into()),
            "clearance",
        ),
        (
            "zero-normal",
            Box::new(|v| {
                v["cuts"][0]["params"]["section"]["normal"] = serde_json::json!([0, 0, 0])
            }),
            "normal",
        ),
    ];
    for (name, edit, words) in &cases {
        let p = project_with(&d, &format!("{name}.screwsplit"), edit);
        let before = std::fs::read(&p).unwrap();
        refused(
            &["run", s(&p), "--out", s(&d.join(format!("{name}-out")))],
            words,
        );
        assert_eq!(
            std::fs::read(&p).unwrap(),
            before,
            "{name}: the project is untouched"
        );
        assert!(!d.join(format!("{name}-out")).exists());
    }
    // A normal of length 1000 is a direction: it is made unit length, and the cut is the
    // same as with the unit normal.
    let p = project_with(&d, "long-normal.screwsplit", |v| {
        v["cuts"][0]["params"]["section"]["normal"] = serde_json::json!([1000.0, 0.0, 0.0])
    });
    let project = screwsplit_core::document::Project::load(&p).unwrap();
    assert_eq!(project.cuts[0].params.section.normal, glam::DVec3::X);
    accepted(&["run", s(&p), "--out", s(&d.join("long-normal-out"))]);
    let _ = std::fs::remove_dir_all(&d);
}

fn bytes_of(d: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap())
        .filter(|e| e.file_type().unwrap().is_file())
        .map(|e| {
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

#[test]
fn outputs_that_would_overwrite_or_delete_an_input_are_refused_and_nothing_changes() {
    let d = dir("loss");
    let model = d.join("bear.obj");
    std::fs::copy(demo_path(), &model).unwrap();
    let sec = "85,45,5,1,0,0";
    let parts = d.join("parts");
    // --save onto the model.
    let before = bytes_of(&d);
    refused(
        &[
            "cut",
            s(&model),
            "--section",
            sec,
            "--scale-to",
            "300",
            "--out",
            s(&parts),
            "--save",
            s(&model),
        ],
        "model or project being read",
    );
    assert_eq!(bytes_of(&d), before);
    // --out onto the model file, and onto the folder holding the model.
    refused(
        &[
            "cut",
            s(&model),
            "--section",
            sec,
            "--scale-to",
            "300",
            "--out",
            s(&model),
        ],
        "not a folder",
    );
    refused(
        &[
            "cut",
            s(&model),
            "--section",
            sec,
            "--scale-to",
            "300",
            "--out",
            s(&d),
        ],
        "holds",
    );
    assert_eq!(bytes_of(&d), before);
    // --save inside the --out folder (the export would replace it).
    refused(
        &[
            "cut",
            "@demo",
            "--section",
            sec,
            "--out",
            s(&parts),
            "--save",
            s(&parts.join("p.screwsplit")),
        ],
        "holds",
    );
    assert!(!parts.exists());
    // --save onto a file that is not a project.
    let notes = write(&d, "notes.txt", b"my notes");
    refused(
        &[
            "cut",
            "@demo",
            "--section",
            sec,
            "--out",
            s(&parts),
            "--save",
            s(&notes),
        ],
        "not a screwsplit project",
    );
    assert!(!parts.exists());
    // A project run into the folder that holds it.
    let proj = d.join("bear.screwsplit");
    accepted(&[
        "cut",
        s(&model),
        "--section",
        sec,
        "--scale-to",
        "300",
        "--out",
        s(&parts),
        "--save",
        s(&proj),
    ]);
    let before = bytes_of(&d);
    refused(&["run", s(&proj), "--out", s(&d)], "holds");
    assert_eq!(bytes_of(&d), before);
    // A folder of someone else's files: refused, then --force writes beside them.
    let theirs = d.join("theirs");
    std::fs::create_dir(&theirs).unwrap();
    write(&theirs, "01-keep.stl", b"not ours");
    write(&theirs, "readme.txt", b"keep me");
    let mine = bytes_of(&theirs);
    refused(&["run", s(&proj), "--out", s(&theirs)], "did not write");
    assert_eq!(bytes_of(&theirs), mine);
    accepted(&["run", s(&proj), "--out", s(&theirs), "--force"]);
    let after = bytes_of(&theirs);
    for f in &mine {
        assert!(after.contains(f), "{} was kept byte for byte", f.0);
    }
    // An earlier export is replaced without --force.
    accepted(&["run", s(&proj), "--out", s(&parts)]);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn messages_stay_on_one_short_line_whatever_the_input() {
    let long = format!("/tmp/{}.stl", "x".repeat(5000));
    let msg = refused(&["info", &long], "xxx");
    assert!(msg.chars().count() < 200, "{msg}");
    assert!(msg.matches("too long").count() <= 1, "said twice: {msg}");
    let msg = refused(
        &[
            "cut",
            "@demo",
            "--section",
            &"1,".repeat(3000),
            "--out",
            "/tmp/x",
        ],
        "section",
    );
    assert!(msg.chars().count() < 300, "{msg}");
    let missing = refused(&["info", "/nonexistent/model.stl"], "no such file");
    assert_eq!(missing.matches("No such file").count(), 1, "{missing}");
    // A mistyped subcommand is not taken for a model.
    let why = screwsplit_app::cli::unknown_word("fitt").expect("fitt is no file");
    assert!(
        why.contains("no such file or subcommand") && why.contains("cut"),
        "{why}"
    );
    assert!(screwsplit_app::cli::unknown_word("@demo").is_none());
    assert!(screwsplit_app::cli::unknown_word("cut").is_none());
    assert!(screwsplit_app::cli::unknown_word("fit").is_none());
}

/// Random bytes and random damage (truncation, flipped bytes) of valid files in every
/// format: a clean error or a mesh, never a crash (in-process: a panic fails the test).
#[test]
fn damaged_files_give_an_error_or_a_mesh() {
    use screwsplit_core::mesh::io::{load_bytes, Format};
    let (v, f) = cube(20.0, [0.0; 3]);
    let faces: Vec<Vec<u32>> = f.iter().map(|t| t.to_vec()).collect();
    let valid: Vec<(Format, Vec<u8>)> = vec![
        (Format::Stl, stl_ascii(&v, &f, b"c")),
        (Format::Stl, stl_binary(&v, &f, b"b")),
        (Format::Obj, obj(&v, &faces, "\n")),
        (Format::Ply, ply_ascii(&v, &faces)),
        (Format::ThreeMf, nested_3mf(2, 2)),
    ];
    let mut rng = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng
    };
    let mut meshes = 0;
    for (fmt, bytes) in &valid {
        for _ in 0..200 {
            let mut b = bytes.clone();
            match next() % 3 {
                0 => b.truncate((next() as usize) % b.len().max(1)),
                1 => {
                    for _ in 0..1 + next() % 8 {
                        let i = (next() as usize) % b.len();
                        b[i] = next() as u8;
                    }
                }
                _ => b = (0..next() % 512).map(|_| next() as u8).collect(),
            }
            if let Ok(m) = load_bytes(&b, Some(*fmt), Path::new("damaged")) {
                assert!(m.positions.iter().all(|p| p.is_finite()));
                let n = m.positions.len() as u32;
                assert!(m.triangles.iter().flatten().all(|&i| i < n));
                meshes += 1;
            }
        }
    }
    // Some damage (a changed digit) still reads: the loop did reach the readers' end.
    assert!(meshes > 0);
}

/// The demo with `n` of its edges split at one end (a new vertex on top of the end): after
/// the loader merges coincident vertices, each split leaves two faces with a repeated
/// vertex — what scanners and some exporters write.
fn with_degenerate_faces(n: usize) -> Vec<u8> {
    let m = screwsplit_core::mesh::io::load(&demo_path()).unwrap();
    let mut tris = m.triangles.clone();
    let mut pos: Vec<[f64; 3]> = m.positions.iter().map(|p| p.to_array()).collect();
    let mut used = std::collections::HashSet::new();
    let mut done = 0;
    let mut t = 0;
    while done < n / 2 && t < tris.len() {
        let [a, b, c] = tris[t];
        // The other face on edge (a, b) uses it as (b, a).
        let other = (0..tris.len()).find(|&u| {
            u != t && {
                let [x, y, z] = tris[u];
                [(x, y), (y, z), (z, x)].contains(&(b, a))
            }
        });
        let fresh = [a, b, c].iter().all(|v| !used.contains(v));
        if let (Some(u), true) = (other, fresh) {
            let d = *tris[u].iter().find(|&&v| v != a && v != b).unwrap();
            if !used.contains(&d) {
                let mid = pos.len() as u32;
                pos.push(pos[a as usize]);
                tris[t] = [a, mid, c];
                tris.push([mid, b, c]);
                tris[u] = [b, mid, d];
                tris.push([mid, a, d]);
                used.extend([a, b, c, d]);
                done += 1;
            }
        }
        t += 7;
    }
    assert_eq!(done * 2, n);
    stl_binary(&pos, &tris, b"degenerate")
}

#[test]
fn a_model_with_108_index_degenerate_faces_cuts_without_repair() {
    let d = dir("degenerate");
    let p = write(&d, "scan.stl", &with_degenerate_faces(108));
    let e = accepted(&["info", s(&p), "--json"]);
    assert!(e.seconds < 30.0);
    let mut out = Vec::new();
    let mut err = Vec::new();
    let args: Vec<String> = ["screwsplit", "info", s(&p), "--json"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    assert_eq!(screwsplit_app::cli::run(&args, &mut out, &mut err), 0);
    let j: serde_json::Value = serde_json::from_slice(&out).unwrap();
    assert_eq!(j["degenerate_faces"], 108, "{j}");
    assert_eq!(
        j["repair"],
        serde_json::json!([{"fix": "dropped_degenerate_faces", "faces": 108}]),
        "{j}"
    );
    assert_eq!(j["repaired"]["boundary_edges"], 0);
    assert_eq!(j["repaired"]["triangles"], 27648);
    let parts = d.join("parts");
    let e = accepted(&[
        "cut",
        s(&p),
        "--scale-to",
        "300",
        "--section",
        "85,45,5,1,0,0",
        "--out",
        s(&parts),
    ]);
    assert!(
        e.stderr.contains("dropped 108 zero-area faces"),
        "{}",
        e.stderr
    );
    let _ = std::fs::remove_dir_all(&d);
}
