//! The export's pictures: every 3MF carries a `Metadata/thumbnail.png` and `ASSEMBLY.md`
//! shows the exploded assembly and one picture per step with the part that goes on in
//! red; an export without a renderer still succeeds and says why it has no pictures.

use std::io::Read as _;
use std::path::Path;

use screwsplit_core::export::{export_folder, ExportGuard, NO_PAINTER};
use screwsplit_core::picture::{Unavailable, BACKGROUND, HIGHLIGHT, PICTURE_PX, THUMBNAIL_PX};

use crate::cli::{cli, tmp};
use crate::gui::hue;

fn thumbnail(three_mf: &Path) -> Option<Vec<u8>> {
    let f = std::fs::File::open(three_mf).unwrap();
    let mut z = zip::ZipArchive::new(f).unwrap();
    let mut e = z.by_name("Metadata/thumbnail.png").ok()?;
    let mut v = Vec::new();
    e.read_to_end(&mut v).unwrap();
    Some(v)
}

fn png(bytes: &[u8]) -> image::RgbaImage {
    image::load_from_memory_with_format(bytes, image::ImageFormat::Png)
        .expect("a PNG")
        .to_rgba8()
}

/// Share of pixels that differ from the background.
fn covered(img: &image::RgbaImage) -> f64 {
    let n = img
        .pixels()
        .filter(|p| {
            (0..3)
                .map(|k| (p[k] as i32 - BACKGROUND[k] as i32).abs())
                .sum::<i32>()
                > 30
        })
        .count();
    n as f64 / (img.width() * img.height()) as f64
}

/// Share of pixels of the highlight's hue (within 12°), saturated.
fn highlighted(img: &image::RgbaImage) -> f64 {
    let h0 = hue(&HIGHLIGHT).unwrap();
    let n = img
        .pixels()
        .filter(|p| {
            hue(&p.0).is_some_and(|h| {
                let d = (h - h0).abs();
                d.min(360.0 - d) < 12.0
            })
        })
        .count();
    n as f64 / (img.width() * img.height()) as f64
}

/// `screwsplit cut` of the demo's right arm and head into `out`.
fn two_cuts(out: &Path) -> (i32, String, String) {
    cli(&[
        "cut",
        "@demo",
        "--section",
        "85,45,5,1,0,0",
        "--section",
        "0,75,0,0,1,0,60",
        "--out",
        out.to_str().unwrap(),
    ])
}

#[test]
fn every_3mf_has_a_thumbnail_and_every_step_a_picture_with_its_part_in_red() {
    let out = tmp("pictures");
    let (code, _, err) = two_cuts(&out);
    assert_eq!(code, 0, "{err}");
    assert!(!err.contains("no pictures"), "{err}");
    let mut threemfs = 0;
    for e in std::fs::read_dir(&out).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "3mf") {
            threemfs += 1;
            let t = png(&thumbnail(&p).unwrap_or_else(|| panic!("{}: no thumbnail", p.display())));
            assert_eq!(
                t.dimensions(),
                (THUMBNAIL_PX, THUMBNAIL_PX),
                "{}",
                p.display()
            );
            let c = covered(&t);
            assert!(
                c > 0.05 && c < 0.9,
                "{}: {c} of the thumbnail is parts",
                p.display()
            );
        }
    }
    assert!(threemfs >= 2, "assembly.3mf and at least one plate");
    let md = std::fs::read_to_string(out.join("ASSEMBLY.md")).unwrap();
    assert!(md.contains("![The parts, exploded](assembly.png)"), "{md}");
    assert!(!md.contains("skipped"), "{md}");
    let assembly = png(&std::fs::read(out.join("assembly.png")).unwrap());
    assert_eq!(assembly.dimensions(), (PICTURE_PX[0], PICTURE_PX[1]));
    assert!(
        covered(&assembly) > 0.05,
        "the assembly picture shows the parts"
    );
    assert!(
        highlighted(&assembly) < 0.001,
        "no part is red in the assembly picture"
    );
    for step in 1..=2 {
        let file = format!("step-{step:02}.png");
        assert!(md.contains(&format!("![Step {step}]({file})")), "{md}");
        let img = png(&std::fs::read(out.join(&file)).unwrap());
        assert_eq!(img.dimensions(), (PICTURE_PX[0], PICTURE_PX[1]));
        assert!(covered(&img) > 0.05, "{file} shows the parts");
        let red = highlighted(&img);
        assert!(red > 0.003, "{file}: {red} of it is the added part's red");
    }
    // The pictures are part of a reproducible export: the same cut paints the same bytes.
    let again = tmp("pictures-again");
    let (code, _, err) = two_cuts(&again);
    assert_eq!(code, 0, "{err}");
    for f in ["assembly.png", "step-01.png", "plate-01.3mf"] {
        assert!(
            std::fs::read(out.join(f)).unwrap() == std::fs::read(again.join(f)).unwrap(),
            "{f} differs between two identical exports"
        );
    }
}

#[test]
fn without_a_renderer_the_export_succeeds_and_says_its_pictures_were_skipped() {
    let s = screwsplit_core::open::open_model("@demo", None, Default::default()).unwrap();
    let out = tmp("no-pictures");
    let summary =
        export_folder(s.project(), s.tree(), &out, &ExportGuard::default(), None).unwrap();
    assert_eq!(summary.pictures_skipped.as_deref(), Some(NO_PAINTER));
    let md = std::fs::read_to_string(out.join("ASSEMBLY.md")).unwrap();
    assert!(
        md.contains(&format!("Pictures were skipped: {NO_PAINTER}.")),
        "{md}"
    );
    assert!(thumbnail(&out.join("assembly.3mf")).is_none());
    assert!(!out.join("assembly.png").exists());
    // A painter that fails (no EGL, say) is reported with its reason.
    let why = "no EGL devices; install Mesa's EGL";
    let mut broken = Unavailable(why.into());
    let out2 = tmp("broken-pictures");
    let summary = export_folder(
        s.project(),
        s.tree(),
        &out2,
        &ExportGuard::default(),
        Some(&mut broken),
    )
    .unwrap();
    assert_eq!(summary.pictures_skipped.as_deref(), Some(why));
    let md = std::fs::read_to_string(out2.join("ASSEMBLY.md")).unwrap();
    assert!(md.contains(why), "{md}");
    assert!(out2.join("01-demo-bear.stl").exists());
}
