//! "Print-ready", shown by real tools: every STL of a full export of the demo, and of the
//! broken shared models after `--repair`, slices to G-code with PrusaSlicer's CLI on a
//! 220×220×250 printer, and admesh finds no defects.

use std::process::Command;

use crate::cli::tmp;

fn tool(name: &str) -> String {
    let ok = Command::new("sh")
        .args(["-c", &format!("command -v {name}")])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    assert!(
        ok,
        "{name} is not installed: run scripts/test.sh, which installs it with apt-get"
    );
    name.to_string()
}

fn field(report: &str, label: &str) -> Vec<f64> {
    report
        .lines()
        .filter(|l| l.trim_start().starts_with(label))
        .flat_map(|l| {
            l.split(':')
                .nth(1)
                .unwrap_or("")
                .split_whitespace()
                .filter_map(|w| w.parse::<f64>().ok())
                .collect::<Vec<_>>()
        })
        .collect()
}

/// The README's five cuts of the demo (six parts that fit 220 × 220 × 250), exported to
/// `out`: the command line's arguments.
fn readme_six_parts(out: &std::path::Path) -> Vec<String> {
    let mut a: Vec<String> = ["screwsplit", "cut", "@demo"].map(String::from).to_vec();
    for s in [
        "85,45,5,1,0,0",
        "-85,45,-9,-1,0,0,30",
        "0,75,0,0,1,0,60",
        "85,-40,11,1,0,0,30",
        "-85,-41,14,-1,0,0,30",
    ] {
        a.extend(["--section".to_string(), s.to_string()]);
    }
    a.extend(["--out".to_string(), out.to_string_lossy().into_owned()]);
    a
}

#[test]
fn every_exported_part_slices_and_passes_admesh() {
    let slicer = tool("prusa-slicer");
    let admesh = tool("admesh");
    let out = tmp("slice");
    let mut args = readme_six_parts(&out);
    args.push("--json".into());
    let mut so = Vec::new();
    let mut se = Vec::new();
    assert_eq!(
        screwsplit_app::cli::run(&args, &mut so, &mut se),
        0,
        "{}",
        String::from_utf8_lossy(&se)
    );
    let j: serde_json::Value = serde_json::from_slice(&so).unwrap();
    let parts = j["parts"].as_array().unwrap();
    assert_eq!(parts.len(), 6);
    for p in parts {
        assert_eq!(
            p["fits"], true,
            "{} must fit the printer: the cuts are chosen so",
            p["file"]
        );
        let stl = out.join(p["file"].as_str().unwrap());
        print_ready(
            &stl,
            p["volume_mm3"].as_f64().unwrap(),
            &slicer,
            &admesh,
            1000,
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// PrusaSlicer slices `stl` to more than `min_moves` G1 moves and admesh finds no defect,
/// one part, and `ours` mm³ of volume.
fn print_ready(stl: &std::path::Path, ours: f64, slicer: &str, admesh: &str, min_moves: usize) {
    print_ready_with(stl, ours, slicer, admesh, min_moves, false)
}

/// [`print_ready`] for a part of a repaired model: one whose print orientation leaves
/// nothing in the first layer (a limb standing bolt up on a pointed end) is sliced again
/// with support material, as a user would, and it may be several shells where the
/// repaired model is.
fn print_ready_with(
    stl: &std::path::Path,
    ours: f64,
    slicer: &str,
    admesh: &str,
    min_moves: usize,
    repaired: bool,
) {
    let gcode = stl.with_extension("gcode");
    let slice = |supports: bool| {
        let mut c = Command::new(slicer);
        c.arg("--export-gcode").arg(stl).args([
            "--bed-shape",
            "0x0,220x0,220x220,0x220",
            "--max-print-height",
            "250",
            "--center",
            "110,110",
        ]);
        if supports {
            c.arg("--support-material");
        }
        c.arg("--output")
            .arg(&gcode)
            .output()
            .expect("run prusa-slicer")
    };
    let mut o = slice(false);
    let no_first_layer = String::from_utf8_lossy(&o.stdout)
        .contains("no extrusions in the first layer")
        || String::from_utf8_lossy(&o.stderr).contains("no extrusions in the first layer");
    if !o.status.success() && repaired && no_first_layer {
        o = slice(true);
    }
    assert!(
        o.status.success(),
        "{}: prusa-slicer failed: {}{}",
        stl.display(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    let g = std::fs::read_to_string(&gcode).unwrap();
    assert!(
        g.lines().filter(|l| l.starts_with("G1 ")).count() > min_moves,
        "{}: too little G-code",
        stl.display()
    );
    let a = Command::new(admesh).arg(stl).output().expect("run admesh");
    let rep = String::from_utf8_lossy(&a.stdout).to_string();
    assert!(a.status.success(), "{rep}");
    for label in [
        "Facets with 1 disconnected edge",
        "Facets with 2 disconnected edges",
        "Facets with 3 disconnected edges",
        "Degenerate facets",
        "Edges fixed",
        "Facets removed",
        "Facets added",
        "Facets reversed",
        "Backwards edges",
        "Normals fixed",
    ] {
        let v = field(&rep, label);
        assert!(!v.is_empty(), "admesh printed no {label:?}: {rep}");
        assert!(
            v.iter().all(|&x| x == 0.0),
            "{}: admesh {label} = {v:?}\n{rep}",
            stl.display()
        );
    }
    // One shell, except where the repaired model itself is several (the panda's Boolean
    // rebuild pinches one off): then admesh counts what we count.
    let shells = if repaired {
        let m = screwsplit_core::mesh::io::load(stl).unwrap();
        screwsplit_core::mesh::report::MeshReport::of(&m, false, &Default::default()).components
    } else {
        1
    };
    assert_eq!(field(&rep, "Number of parts"), vec![shells as f64], "{rep}");
    let vol: f64 = rep
        .split("Volume")
        .nth(1)
        .and_then(|t| t.split(':').nth(1))
        .and_then(|t| t.split_whitespace().next())
        .and_then(|t| t.parse().ok())
        .expect("admesh prints the volume");
    assert!(
        (vol - ours).abs() / ours < 1e-4,
        "admesh volume {vol} vs ours {ours}"
    );
}

/// The shared models that are broken on purpose (open, self-intersecting) cut after
/// `--repair`, and every part is print-ready.
#[test]
fn repaired_broken_models_cut_into_print_ready_parts() {
    let slicer = tool("prusa-slicer");
    let admesh = tool("admesh");
    for model in [
        "elephant_with_holes_cgal_4463t.stl",
        "bull_cgal_12396t.stl",
        "camel_cgal_19536t.stl",
        "panda_lowpoly_panda3d_1798t.stl",
    ] {
        let (m, _) = crate::support::load_300_with(model, true);
        let out = tmp(&format!("repaired-{model}"));
        let path = crate::support::data(model);
        // The first limb of the repaired model with room for a bolt; the CLI scales to
        // 200 mm about the origin, so the same section, scaled.
        let mut tried = Vec::new();
        let mut found = None;
        for limb in crate::support::limb_sections(&m).into_iter().take(6) {
            let c = limb.center_mm * (200.0 / 300.0);
            let n = limb.normal;
            let section = format!("{},{},{},{},{},{},30", c.x, c.y, c.z, n.x, n.y, n.z);
            let args: Vec<String> = [
                "screwsplit",
                "cut",
                path.to_str().unwrap(),
                "--scale-to",
                "200",
                "--repair",
                "--section",
                &section,
                "--collision",
                "off",
                "--json",
                "--out",
                out.to_str().unwrap(),
            ]
            .iter()
            .map(|s| s.to_string())
            .collect();
            let mut so = Vec::new();
            let mut se = Vec::new();
            let code = screwsplit_app::cli::run(&args, &mut so, &mut se);
            let err = String::from_utf8_lossy(&se).to_string();
            if code == 0 {
                assert!(err.contains("repaired the model"), "{model}: {err}");
                found = Some(so);
                break;
            }
            tried.push(err);
        }
        let so = found.unwrap_or_else(|| panic!("{model}: no limb cut: {tried:?}"));
        let j: serde_json::Value = serde_json::from_slice(&so).unwrap();
        let parts = j["parts"].as_array().unwrap();
        assert!(parts.len() >= 2, "{model}: {j}");
        for p in parts {
            assert_eq!(p["closed"], true, "{model}: {p}");
            let stl = out.join(p["file"].as_str().unwrap());
            print_ready_with(
                &stl,
                p["volume_mm3"].as_f64().unwrap(),
                &slicer,
                &admesh,
                100,
                true,
            );
        }
        let _ = std::fs::remove_dir_all(&out);
    }
}

/// The extruding moves' x and y range of a G-code file, mm.
fn extrusion_range(gcode: &str) -> ((f64, f64), (f64, f64), usize) {
    let (mut x, mut y) = (
        (f64::INFINITY, f64::NEG_INFINITY),
        (f64::INFINITY, f64::NEG_INFINITY),
    );
    let mut n = 0;
    for l in gcode
        .lines()
        .filter(|l| l.starts_with("G1 ") && l.contains(" E"))
    {
        for w in l.split_whitespace() {
            if let Some(v) = w.strip_prefix('X').and_then(|v| v.parse::<f64>().ok()) {
                x = (x.0.min(v), x.1.max(v));
            }
            if let Some(v) = w.strip_prefix('Y').and_then(|v| v.parse::<f64>().ok()) {
                y = (y.0.min(v), y.1.max(v));
            }
        }
        n += 1;
    }
    (x, y, n)
}

#[test]
fn every_plate_slices_where_it_lies_inside_the_bed() {
    let slicer = tool("prusa-slicer");
    let out = tmp("plates");
    let args = readme_six_parts(&out);
    let (mut so, mut se) = (Vec::new(), Vec::new());
    assert_eq!(
        screwsplit_app::cli::run(&args, &mut so, &mut se),
        0,
        "{}",
        String::from_utf8_lossy(&se)
    );
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("assembly.json")).unwrap()).unwrap();
    let plates = j["plates"].as_array().unwrap();
    // Six parts on 220 × 220 plates: the five limbs and head share plates.
    let on_plates: usize = plates
        .iter()
        .map(|p| p["parts"].as_array().unwrap().len())
        .sum();
    assert_eq!(on_plates, 6);
    assert!(plates.len() < 6, "{} plates for 6 parts", plates.len());
    for p in plates {
        let file = out.join(p["file"].as_str().unwrap());
        let ((x0, _), (y0, _)) = slice_in_place_inside_the_bed(&slicer, &file);
        // Not re-arranged: the first part prints where the plate put it.
        let first = &p["parts"][0]["min_mm"];
        let (fx, fy) = (first[0].as_f64().unwrap(), first[1].as_f64().unwrap());
        assert!(
            x0 <= fx + 3.0 && y0 <= fy + 3.0,
            "{}: the first part at ({fx}, {fy}) but printing starts at ({x0}, {y0})",
            file.display()
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// The fit-test coupon is print-ready: its plate slices in place inside the bed, and a
/// bolt and a hole part slice and pass admesh with nothing to fix.
#[test]
fn the_coupon_plate_slices_inside_the_bed_and_its_parts_pass_admesh() {
    let slicer = tool("prusa-slicer");
    let admesh = tool("admesh");
    let out = tmp("coupon-slice");
    let (mut so, mut se) = (Vec::new(), Vec::new());
    let args = [
        "screwsplit",
        "coupon",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ];
    assert_eq!(
        screwsplit_app::cli::run(&args.map(String::from), &mut so, &mut se),
        0,
        "{}",
        String::from_utf8_lossy(&se)
    );
    let j: serde_json::Value = serde_json::from_slice(&so).unwrap();
    for p in j["parts"].as_array().unwrap().iter().take(2) {
        let stl = out.join(p["file"].as_str().unwrap());
        print_ready(
            &stl,
            p["volume_mm3"].as_f64().unwrap(),
            &slicer,
            &admesh,
            200,
        );
    }
    slice_in_place_inside_the_bed(&slicer, &out.join("plate-01.3mf"));
}

/// Slices the plate `file` with PrusaSlicer's arrange off on a 220 × 220 × 250 printer and
/// asserts that it slices, with more than 1000 extrusions, every one inside the bed.
/// Returns the extrusions' x and y ranges, mm.
fn slice_in_place_inside_the_bed(slicer: &str, file: &std::path::Path) -> ((f64, f64), (f64, f64)) {
    let gcode = file.with_extension("gcode");
    let o = Command::new(slicer)
        .arg("--export-gcode")
        .arg(file)
        .args([
            "--dont-arrange",
            "--bed-shape",
            "0x0,220x0,220x220,0x220",
            "--max-print-height",
            "250",
        ])
        .arg("--output")
        .arg(&gcode)
        .output()
        .expect("run prusa-slicer");
    assert!(
        o.status.success(),
        "{}: {}{}",
        file.display(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    let ((x0, x1), (y0, y1), n) = extrusion_range(&std::fs::read_to_string(&gcode).unwrap());
    assert!(n > 1000, "{}: {n} extrusions", file.display());
    assert!(
        x0 >= 0.0 && x1 <= 220.0 && y0 >= 0.0 && y1 <= 220.0,
        "{}: prints over x {x0}..{x1}, y {y0}..{y1}",
        file.display()
    );
    ((x0, x1), (y0, y1))
}
