//! The `screwsplit` command line, run in-process: info, cut, run, and its errors.

use std::path::Path;

use serde_json::Value;

use crate::support::*;

pub(crate) fn cli(args: &[&str]) -> (i32, String, String) {
    let mut a = vec!["screwsplit".to_string()];
    a.extend(args.iter().map(|s| s.to_string()));
    let mut out = Vec::new();
    let mut err = Vec::new();
    let code = screwsplit_app::cli::run(&a, &mut out, &mut err);
    (
        code,
        String::from_utf8(out).unwrap(),
        String::from_utf8(err).unwrap(),
    )
}

/// A scratch path for one test's output (not created; removed when it drops).
pub fn tmp(name: &str) -> Scratch {
    Scratch::new(&format!("cli-{name}"))
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn info_reports_the_demo_and_scales_about_the_origin() {
    let (code, out, _) = cli(&["info", s(&demo_path()), "--json"]);
    assert_eq!(code, 0);
    let a: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(a["triangles"], 27648);
    assert_eq!(a["genus"], 0);
    let (code, out, _) = cli(&["info", s(&demo_path()), "--json", "--scale-to", "300"]);
    assert_eq!(code, 0);
    let b: Value = serde_json::from_str(&out).unwrap();
    let ext = |v: &Value, k: &str, i: usize| v["bbox_mm"][k][i].as_f64().unwrap();
    let f = 300.0
        / (0..3)
            .map(|i| ext(&a, "max", i) - ext(&a, "min", i))
            .fold(0.0, f64::max);
    for i in 0..3 {
        for k in ["min", "max"] {
            assert!(
                (ext(&b, k, i) - ext(&a, k, i) * f).abs() < 1e-6,
                "no translation, only scale"
            );
        }
    }
    let (code, out, _) = cli(&["info", "@demo"]);
    assert_eq!(code, 0);
    assert!(out.contains("genus                0"));
}

#[test]
fn broken_models_get_one_clear_line_from_info_and_cut() {
    for (f, needle) in [
        ("elephant_with_holes_cgal_4463t.stl", "boundary edges"),
        ("bull_cgal_12396t.stl", "--repair"),
        ("camel_cgal_19536t.stl", "--repair"),
        ("panda_lowpoly_panda3d_1798t.stl", "--repair"),
    ] {
        let p = data(f);
        let (code, _, err) = cli(&["info", s(&p)]);
        assert_ne!(code, 0, "{f}");
        let last = err.lines().last().unwrap();
        assert!(last.contains(needle), "{f}: {err}");
        let out = tmp("broken");
        let (code, _, err) = cli(&[
            "cut",
            s(&p),
            "--scale-to",
            "300",
            "--section",
            "0,0,0,0,0,1",
            "--out",
            s(&out),
        ]);
        assert_ne!(code, 0, "{f}");
        assert_eq!(err.lines().count(), 1, "{f}: {err}");
        assert!(err.contains(needle), "{f}: {err}");
        assert!(!out.exists(), "a failed cut writes nothing");
    }
    let (code, _, err) = cli(&["info", "/nonexistent/model.stl"]);
    assert_eq!(code, 1);
    assert!(err.contains("No such file"), "{err}");
}

#[test]
fn cut_exports_a_folder_and_run_reproduces_it_byte_for_byte() {
    // Its own parent folder, so the check for the export's staging leftovers below sees
    // this test's exports only (other tests export into the shared temp folder meanwhile).
    let root = tmp("cut-root");
    std::fs::create_dir_all(&root).unwrap();
    let out = root.join("cut");
    let proj = tmp("proj.screwsplit");
    let (code, stdout, err) = cli(&[
        "cut",
        "@demo",
        "--section",
        "85,45,5,1,0,0",
        "--section",
        "0,75,0,0,1,0,60",
        "--out",
        s(&out),
        "--save",
        s(&proj),
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let j: Value = serde_json::from_str(&stdout).unwrap();
    let parts = j["parts"].as_array().unwrap();
    assert_eq!(parts.len(), 3);
    for p in parts {
        assert_eq!(p["closed"], true);
        assert!(p["volume_mm3"].as_f64().unwrap() > 0.0);
        assert!(out.join(p["file"].as_str().unwrap()).exists());
        assert!(
            p["bbox_mm"]["min"][2].as_f64().unwrap().abs() < 1e-9,
            "rests on z = 0"
        );
    }
    let cuts = j["cuts"].as_array().unwrap();
    assert_eq!(cuts.len(), 2);
    for c in cuts {
        assert_eq!(c["connector"], "bolt");
        for k in [
            "r_inscribed_mm",
            "r_k3m_mm",
            "nominal_diameter_mm",
            "pitch_mm",
            "length_mm",
        ] {
            assert!(c[k].as_f64().unwrap() > 0.0, "{k}");
        }
        assert!(c["timings_ms"]["total"].as_f64().unwrap() > 0.0);
    }
    for f in ["assembly.3mf", "assembly.json", "ASSEMBLY.md"] {
        assert!(out.join(f).exists(), "{f}");
    }
    let manifest: Value =
        serde_json::from_slice(&std::fs::read(out.join("assembly.json")).unwrap()).unwrap();
    assert_eq!(manifest["mates"].as_array().unwrap().len(), 2);
    assert_eq!(manifest["tree"]["children"].as_array().unwrap().len(), 2);
    let out2 = tmp("run");
    let (code, _, err) = cli(&["run", s(&proj), "--out", s(&out2)]);
    assert_eq!(code, 0, "{err}");
    for p in parts {
        let f = p["file"].as_str().unwrap();
        assert_eq!(
            std::fs::read(out.join(f)).unwrap(),
            std::fs::read(out2.join(f)).unwrap(),
            "{f}"
        );
    }
    assert_eq!(
        std::fs::read(out.join("assembly.json")).unwrap(),
        std::fs::read(out2.join("assembly.json")).unwrap()
    );
    // Exporting again replaces the folder atomically (its marker lists what it wrote; no
    // temp folders are left)...
    let before = std::fs::read_dir(&out).unwrap().count();
    let (code, _, _) = cli(&["run", s(&proj), "--out", s(&out)]);
    assert_eq!(code, 0);
    assert_eq!(std::fs::read_dir(&out).unwrap().count(), before);
    // ...but never a folder holding a file an export did not write, even one named like
    // a part.
    std::fs::write(out.join("09-stale-part.stl"), "x").unwrap();
    let (code, _, err) = cli(&["run", s(&proj), "--out", s(&out)]);
    assert_ne!(code, 0);
    assert!(err.contains("09-stale-part.stl"), "{err}");
    std::fs::remove_file(out.join("09-stale-part.stl")).unwrap();
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let (code, _, err) = cli(&["run", s(&proj), "--out", s(&out)]);
    assert_ne!(code, 0);
    assert!(
        err.contains("notes.txt") && err.contains("did not write"),
        "{err}"
    );
    assert_eq!(std::fs::read(out.join("notes.txt")).unwrap(), b"mine");
    std::fs::remove_file(out.join("notes.txt")).unwrap();
    let parent = out.parent().unwrap();
    let leftovers = std::fs::read_dir(parent)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
        .count();
    assert_eq!(leftovers, 0);
    for d in [root, out2] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn bad_arguments_and_bad_sections_get_one_line() {
    let out = tmp("bad");
    for (args, needle) in [
        (
            vec!["cut", "@demo", "--section", "1,2,3", "--out", s(&out)],
            "six or seven",
        ),
        (
            vec!["cut", "@demo", "--section", "a,b,c,d,e,f", "--out", s(&out)],
            "must be numbers",
        ),
        (
            vec!["cut", "@demo", "--section", "0,0,0,0,0,0", "--out", s(&out)],
            "normal is zero",
        ),
        (
            vec![
                "cut",
                "@demo",
                "--section",
                "900,0,0,1,0,0",
                "--out",
                s(&out),
            ],
            "misses the model",
        ),
        (vec!["cut", "@demo", "--out", s(&out)], "--section"),
        (
            vec![
                "cut",
                "@demo",
                "--section",
                "85,45,5,1,0,0",
                "--scale-to",
                "-3",
                "--out",
                s(&out),
            ],
            "out of range",
        ),
    ] {
        let (code, _, err) = cli(&args);
        assert_ne!(code, 0, "{args:?}");
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!out.exists());
    }
}

#[test]
fn export_refuses_a_folder_holding_the_source_model() {
    let dir = tmp("protect");
    std::fs::create_dir_all(&dir).unwrap();
    let model = dir.join("bear.obj");
    std::fs::copy(demo_path(), &model).unwrap();
    let (code, _, err) = cli(&[
        "cut",
        s(&model),
        "--scale-to",
        "300",
        "--section",
        "85,45,5,1,0,0",
        "--out",
        s(&dir),
    ]);
    assert_eq!(code, 1);
    assert!(
        err.contains("bear.obj") && err.contains("would replace or delete"),
        "{err}"
    );
    assert!(model.exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// `cut @demo --section SECTION EXTRA… --out DIR --json`: the folder, the first cut's JSON
/// and stderr (asserting success).
fn cut_demo_json(name: &str, section: &str, extra: &[&str]) -> (Scratch, Value, String) {
    let dir = tmp(name);
    let mut args = vec!["cut", "@demo", "--section", section];
    args.extend_from_slice(extra);
    args.extend_from_slice(&["--out", s(&dir), "--json"]);
    let (code, out, err) = cli(&args);
    assert_eq!(code, 0, "{err}");
    let v: Value = serde_json::from_str(&out).unwrap();
    (dir, v["cuts"][0].clone(), err)
}

#[test]
fn cut_reports_collision_and_paper_method_in_json_and_warns_on_a_colliding_cut() {
    // The arm by the paper's method, checked with the swept volume: free.
    let (_, c, err) = cut_demo_json(
        "paper",
        "85,45,5,1,0,0",
        &["--method", "paper", "--collision", "swept"],
    );
    assert_eq!(c["method"], "paper");
    assert_eq!(c["paper"]["merged"], false);
    assert!(c["paper"]["voxel_mm"].as_f64().unwrap() > 0.0);
    assert_eq!(c["collision"]["collides"], false);
    assert_eq!(c["collision"]["method"], "swept");
    assert_eq!(c["collision"]["volume_mm3"], 0.0);
    assert!(c["collision"]["points_mm"].as_array().unwrap().is_empty());
    assert!(c["optimized_section"].is_null());
    assert!(!err.contains("hits the rest"));

    // The belly front collides: still exported, with a warning on stderr and in the folder.
    let (dir, c, err) = cut_demo_json("belly", "45,-100,25,0,0,1,30", &[]);
    assert_eq!(c["collision"]["collides"], true);
    assert_eq!(c["collision"]["method"], "revolve");
    assert!(c["collision"]["volume_mm3"].as_f64().unwrap() > 1000.0);
    let pts = c["collision"]["points_mm"].as_array().unwrap();
    assert!(!pts.is_empty() && pts.len() <= screwsplit_core::collision::MAX_POINTS);
    assert_eq!(pts[0].as_array().unwrap().len(), 3);
    assert!(err.contains("hits the rest while screwed out"), "{err}");
    let manifest: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("assembly.json")).unwrap()).unwrap();
    assert_eq!(manifest["mates"][0]["collision"]["collides"], true);
    let steps = std::fs::read_to_string(dir.join("ASSEMBLY.md")).unwrap();
    assert!(steps.contains("runs into"), "{steps}");

    // --optimize hands back a collision-free section and cuts there.
    let (_, c, err) = cut_demo_json("optimized", "45,-100,25,0,0,1,30", &["--optimize"]);
    let o = &c["optimized_section"];
    assert_eq!(o["collision_free"], true);
    assert!(["rotation", "search"].contains(&o["found_by"].as_str().unwrap()));
    assert!(!c["optimize_steps"].as_array().unwrap().is_empty());
    assert_eq!(c["collision"]["collides"], false);
    assert_eq!(c["normal"], o["normal"]);
    assert!(!err.contains("hits the rest"), "{err}");

    // Collision off: no entry. A method that does not exist: one line, exit 2.
    let (dir, c, _) = cut_demo_json("off", "85,45,5,1,0,0", &["--collision", "off"]);
    assert!(c["collision"].is_null());
    let (code, _, err) = cli(&[
        "cut",
        "@demo",
        "--section",
        "85,45,5,1,0,0",
        "--method",
        "voxel",
        "--out",
        s(&dir),
    ]);
    assert_eq!(code, 2);
    assert!(err.contains("--method"), "{err}");
}

#[test]
fn bench_prints_every_stage_beside_the_papers_table() {
    let (code, out, err) = cli(&["bench", "@demo", "--runs", "1", "--voxels", "48", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: Value = serde_json::from_str(&out).unwrap();
    let m = &v["models"][0];
    assert_eq!(m["triangles"], 27648);
    let stages: Vec<&str> = m["stages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["stage"].as_str().unwrap())
        .collect();
    for want in [
        "section_placement",
        "bounding_volume",
        "boolean_segmentation",
        "exact_cut",
        "swept_collision",
        "revolve_check",
        "bolt_placement",
        "live_preview",
    ] {
        assert!(stages.contains(&want), "{want} missing from {stages:?}");
    }
    for s in m["stages"].as_array().unwrap() {
        assert!(s["median_ms"].as_f64().unwrap() > 0.0);
        assert_eq!(s["runs_ms"].as_array().unwrap().len(), 1);
    }
    let bbg = &m["stages"][1];
    assert_eq!(bbg["paper_s"][0], 2.368);
    assert!(m["m1_volume_rel_diff"].as_f64().unwrap() < 1e-6);
    let (code, out, _) = cli(&["bench", "@demo", "--runs", "1", "--voxels", "48"]);
    assert_eq!(code, 0);
    assert!(out.contains("Boolean segmentation (paper)") && out.contains("2.53–3.56"));
    let (code, _, err) = cli(&["bench", "@demo:x"]);
    assert_eq!(code, 1);
    assert!(err.contains("@demo:N"), "{err}");
}

#[test]
fn bench_fit_plans_beside_the_planes_only_baseline() {
    // The dino at 300 mm, written out: the bench takes models as they are.
    let dir = tmp("bench-fit");
    std::fs::create_dir_all(&dir).unwrap();
    let dino = dir.join("dino-300.stl");
    let (m, _) = load_300("dino_cgal_7828t.stl", false);
    screwsplit_core::mesh::io::save(&m, &dino).unwrap();
    let (code, out, err) = cli(&[
        "bench",
        s(&dino),
        "--section",
        "0,0,0,1,0,0",
        "--runs",
        "1",
        "--voxels",
        "16",
        "--fit",
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: Value = serde_json::from_str(&out).unwrap();
    let fits = v["fit"].as_array().unwrap();
    assert_eq!(fits.len(), 2, "{v}");
    for f in fits {
        let (ours, planes) = (&f["ours"], &f["planes_only"]);
        assert_eq!(ours["complete"], true, "{f}");
        assert!(ours["parts"].as_u64().unwrap() >= 2, "{f}");
        assert!(ours["ms"].as_f64().unwrap() > 0.0);
        assert!(
            ours["parts"].as_u64().unwrap() <= planes["parts"].as_u64().unwrap(),
            "{f}"
        );
        assert!(f["lower_bound"].as_u64().unwrap() >= 1);
    }
    let _ = std::fs::remove_dir_all(&dir);
}
