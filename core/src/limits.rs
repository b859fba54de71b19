//! The one validation of every user parameter: the ranges, and a function per parameter
//! that the CLI (its argument parsers), the project loader ([`crate::document::Project::from_json`]),
//! the document ([`crate::document::Session::apply`]) and the editor (its fields' ranges)
//! all use, so a value refused in one place is refused in all, with the same words.
//!
//! Ranges are what a desktop FDM printer can make and what keeps memory bounded: a pitch
//! of 1e-6 mm would ask for a thread of billions of triangles; 10⁵ voxels for 10¹⁵ cells.

use glam::DVec3;

use crate::connector::ConnectorSpec;
use crate::contour::Section;
use crate::document::PrinterSettings;
use crate::error::{Error, Result};
use crate::pipeline::CutParams;

/// A closed range of a parameter, with its name and unit for messages.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Range {
    /// What the user calls it ("thread pitch").
    pub name: &'static str,
    /// Smallest allowed value.
    pub min: f64,
    /// Largest allowed value.
    pub max: f64,
    /// Unit shown after the value ("mm", or "" for a ratio).
    pub unit: &'static str,
}

impl Range {
    /// `v` when it is a finite number in the range, else an error that names the
    /// parameter, the value and the range.
    pub fn check(&self, v: f64) -> Result<f64> {
        if v.is_finite() && v >= self.min && v <= self.max {
            return Ok(v);
        }
        let u = if self.unit.is_empty() {
            String::new()
        } else {
            format!(" {}", self.unit)
        };
        Err(Error::Invalid(format!(
            "{} {}{u} is out of range; give {} to {}{u}",
            self.name,
            shown(v),
            shown(self.min),
            shown(self.max)
        )))
    }
    /// The range as egui's `DragValue::range` takes it.
    pub fn inclusive(&self) -> std::ops::RangeInclusive<f64> {
        self.min..=self.max
    }
}

fn shown(v: f64) -> String {
    if v.is_nan() {
        "NaN".into()
    } else if v.abs() >= 1e7 || (v != 0.0 && v.abs() < 1e-3) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// Thread pitch, mm (ISO coarse M5 is 0.8, M48 is 5).
pub const PITCH_MM: Range = Range {
    name: "thread pitch",
    min: 0.5,
    max: 10.0,
    unit: "mm",
};
/// Smallest pitch the printer can print, mm.
pub const MIN_PITCH_MM: Range = Range {
    name: "smallest printable pitch",
    min: 0.2,
    max: 10.0,
    unit: "mm",
};
/// Thread engagement length, mm.
pub const LENGTH_MM: Range = Range {
    name: "thread length",
    min: 2.0,
    max: 200.0,
    unit: "mm",
};
/// Radial clearance between bolt and hole, mm.
pub const CLEARANCE_MM: Range = Range {
    name: "clearance",
    min: 0.0,
    max: 2.0,
    unit: "mm",
};
/// Bolt radius over the section's inscribed radius.
pub const BOLT_RATIO: Range = Range {
    name: "bolt ratio",
    min: 0.2,
    max: 0.8,
    unit: "",
};
/// Least wall around a hole, mm.
pub const MIN_WALL_MM: Range = Range {
    name: "minimum wall",
    min: 0.0,
    max: 20.0,
    unit: "mm",
};
/// Each side of the printer's build volume, mm.
pub const BUILD_VOLUME_MM: Range = Range {
    name: "build volume side",
    min: 10.0,
    max: 10_000.0,
    unit: "mm",
};
/// Split to fit: the least distance from a part to the build volume's walls, mm.
pub const FIT_MARGIN_MM: Range = Range {
    name: "fit margin",
    min: 0.0,
    max: 10.0,
    unit: "mm",
};
/// Split to fit: the most parts a plan may have.
pub const FIT_MAX_PARTS: std::ops::RangeInclusive<usize> = 1..=200;
/// Nozzle diameter, mm.
pub const NOZZLE_MM: Range = Range {
    name: "nozzle diameter",
    min: 0.1,
    max: 2.0,
    unit: "mm",
};
/// A section's brush radius, mm.
pub const BRUSH_RADIUS_MM: Range = Range {
    name: "brush radius",
    min: 1e-3,
    max: 1e6,
    unit: "mm",
};
/// Any coordinate of a section's centre, mm.
pub const COORDINATE_MM: Range = Range {
    name: "section centre coordinate",
    min: -1e7,
    max: 1e7,
    unit: "mm",
};
/// A uniform scale factor applied on load.
pub const SCALE: Range = Range {
    name: "scale factor",
    min: 1e-6,
    max: 1e6,
    unit: "",
};
/// The size `--scale-to` scales the largest extent to, mm.
pub const SCALE_TO_MM: Range = Range {
    name: "scaled size",
    min: 0.1,
    max: 1e5,
    unit: "mm",
};

/// Voxels along the longest side for the paper's bounding volume (its default is 96).
pub const VOXELS: std::ops::RangeInclusive<usize> = 8..=256;
/// Voxels along the longest side for solidify.
pub const SOLIDIFY_VOXELS: std::ops::RangeInclusive<usize> = 16..=384;

/// Checks a voxel count against `range`, naming `what`.
pub fn voxels(v: usize, range: std::ops::RangeInclusive<usize>, what: &str) -> Result<usize> {
    if range.contains(&v) {
        return Ok(v);
    }
    Err(Error::Invalid(format!(
        "{what} {v} is out of range; give {} to {} voxels along the longest side",
        range.start(),
        range.end()
    )))
}

/// A direction made unit length; refuses a zero, tiny or non-finite one.
pub fn normal(n: DVec3) -> Result<DVec3> {
    let len = n.length();
    if !n.is_finite() || !len.is_finite() || len <= 1e-12 {
        return Err(Error::Invalid(
            "the section normal must be a non-zero direction of finite numbers, such as 0,0,1"
                .into(),
        ));
    }
    Ok(crate::geom::unit_once(n, len))
}

/// A section with its normal made unit length, its centre and brush radius checked.
pub fn section(s: Section) -> Result<Section> {
    for c in s.center_mm.to_array() {
        COORDINATE_MM.check(c)?;
    }
    Ok(Section {
        center_mm: s.center_mm,
        normal: normal(s.normal)?,
        radius_mm: BRUSH_RADIUS_MM.check(s.radius_mm)?,
    })
}

/// A connector's settings, each checked.
pub fn connector(c: ConnectorSpec) -> Result<ConnectorSpec> {
    BOLT_RATIO.check(c.bolt_ratio)?;
    if let Some(p) = c.pitch_mm {
        PITCH_MM.check(p)?;
    }
    MIN_PITCH_MM.check(c.min_pitch_mm)?;
    if let Some(l) = c.length_mm {
        LENGTH_MM.check(l)?;
    }
    CLEARANCE_MM.check(c.clearance_mm)?;
    MIN_WALL_MM.check(c.min_wall_mm)?;
    Ok(c)
}

/// A cut's parameters: section, connector and voxel count checked (normal normalized).
pub fn cut_params(p: CutParams) -> Result<CutParams> {
    if let Some(v) = p.voxel_resolution {
        voxels(v, VOXELS, "--voxels")?;
    }
    Ok(CutParams {
        section: section(p.section)?,
        connector: connector(p.connector)?,
        ..p
    })
}

/// A build volume written `WxDxH` (mm; `x`, `X`, `×` or `,` between the sides, spaces
/// allowed): the CLI's `--printer` and the editor's field. Each side checked against
/// [`BUILD_VOLUME_MM`].
pub fn parse_build_volume(text: &str) -> Result<[f64; 3]> {
    let parts: Vec<&str> = text.split(['x', 'X', '×', ',']).map(str::trim).collect();
    let bad = || {
        Error::Invalid(format!(
            "{}: write the build volume as WIDTHxDEPTHxHEIGHT in mm, such as 220x220x250",
            crate::error::quote(text)
        ))
    };
    if parts.len() != 3 {
        return Err(bad());
    }
    let mut out = [0.0; 3];
    for (o, p) in out.iter_mut().zip(&parts) {
        let v: f64 = p.parse().map_err(|_| bad())?;
        *o = BUILD_VOLUME_MM.check(v)?;
    }
    Ok(out)
}

/// The most parts of a plan, checked against [`FIT_MAX_PARTS`].
pub fn fit_max_parts(n: usize) -> Result<usize> {
    if FIT_MAX_PARTS.contains(&n) {
        return Ok(n);
    }
    Err(Error::Invalid(format!(
        "at most {n} parts is out of range; give {} to {} parts",
        FIT_MAX_PARTS.start(),
        FIT_MAX_PARTS.end()
    )))
}

/// The printer's settings, each checked.
pub fn printer(p: PrinterSettings) -> Result<PrinterSettings> {
    for s in p.build_volume_mm {
        BUILD_VOLUME_MM.check(s)?;
    }
    NOZZLE_MM.check(p.nozzle_mm)?;
    CLEARANCE_MM.check(p.default_clearance_mm)?;
    Ok(p)
}

/// `d_mm` when it is an ISO coarse nominal diameter the connector prints as a thread
/// (M5 to M64).
pub fn thread_size(d_mm: f64) -> Result<f64> {
    let ok = d_mm >= crate::connector::MIN_THREAD_DIAMETER_MM
        && crate::thread::ISO_COARSE.iter().any(|(d, _)| *d == d_mm);
    if ok {
        return Ok(d_mm);
    }
    let sizes: Vec<String> = crate::thread::ISO_COARSE
        .iter()
        .filter(|(d, _)| *d >= crate::connector::MIN_THREAD_DIAMETER_MM)
        .map(|(d, _)| format!("M{d}"))
        .collect();
    Err(Error::Invalid(format!(
        "thread size M{} is not one the connector makes; give one of {}",
        shown(d_mm),
        sizes.join(", ")
    )))
}

/// A thread size as the user writes it, `M12` (or `12`), checked by [`thread_size`].
pub fn parse_thread_size(text: &str) -> Result<f64> {
    let t = text.trim();
    let digits = t.strip_prefix(['M', 'm']).unwrap_or(t);
    let d: f64 = digits.parse().map_err(|_| {
        Error::Invalid(format!(
            "thread size \"{text}\" is not a size; write it as M12"
        ))
    })?;
    thread_size(d)
}

/// A comma-separated list of clearances, mm (`0.1,0.2,0.3`), each checked by
/// [`CLEARANCE_MM`].
pub fn parse_clearances(text: &str) -> Result<Vec<f64>> {
    text.split(',')
        .map(|v| {
            let c: f64 = v.trim().parse().map_err(|_| {
                Error::Invalid(format!(
                    "clearance \"{}\" is not a number; write the list as 0.1,0.2,0.3",
                    v.trim()
                ))
            })?;
            CLEARANCE_MM.check(c)
        })
        .collect()
}

/// What the model's size field asks for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SizeAsk {
    /// The longest extent, mm (`300`, `300 mm`, `30 cm`, `12 in`).
    ExtentMm(f64),
    /// A factor from the file's coordinates (`x2`, `2x`, `×2`).
    Factor(f64),
    /// The file's units, as millimetres per unit (`mm` 1, `cm` 10, `inch` 25.4).
    Units(f64),
}

impl SizeAsk {
    /// The scale factor (file units → mm) this asks for, for a model whose longest extent
    /// in file units is `extent_file_units`; checked by [`SCALE`] (and an extent first by
    /// [`SCALE_TO_MM`]).
    pub fn factor(self, extent_file_units: f64) -> Result<f64> {
        let f = match self {
            SizeAsk::ExtentMm(mm) => {
                SCALE_TO_MM.check(mm)?;
                if extent_file_units.is_nan() || extent_file_units <= 0.0 {
                    return Err(Error::BadMesh(
                        "the model is flat: its extent is zero".into(),
                    ));
                }
                mm / extent_file_units
            }
            SizeAsk::Factor(f) | SizeAsk::Units(f) => f,
        };
        SCALE.check(f)
    }
}

/// Parses the size field: a length (mm unless `cm` or `in`/`inch` follows), a factor
/// (`x2`, `2x`, `×2`), or a unit alone (`mm`, `cm`, `inch`) for the file's units.
pub fn parse_size(text: &str) -> Result<SizeAsk> {
    let t = text.trim().to_ascii_lowercase().replace('×', "x");
    let unit = |u: &str| match u.trim() {
        "" | "mm" => Some(1.0),
        "cm" => Some(10.0),
        "in" | "inch" | "inches" | "\"" => Some(25.4),
        _ => None,
    };
    let bad = || {
        Error::Invalid(format!(
            "size \"{}\" is not a size; write 300 (mm), 30 cm, 12 in, x2 (a factor) or cm (the file's units)",
            text.trim()
        ))
    };
    if let Some(f) = t.strip_prefix('x').or_else(|| t.strip_suffix('x')) {
        let f: f64 = f.trim().parse().map_err(|_| bad())?;
        return Ok(SizeAsk::Factor(f));
    }
    if t.chars().next().is_some_and(|c| c.is_ascii_alphabetic()) {
        return unit(&t).map(SizeAsk::Units).ok_or_else(bad);
    }
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-' || c == '+' || c == 'e'))
        .unwrap_or(t.len());
    let (num, u) = t.split_at(split);
    let v: f64 = num.trim().parse().map_err(|_| bad())?;
    let per = unit(u).ok_or_else(bad)?;
    Ok(SizeAsk::ExtentMm(v * per))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_size_field_reads_lengths_factors_and_units() {
        assert_eq!(parse_size("300").unwrap(), SizeAsk::ExtentMm(300.0));
        assert_eq!(parse_size(" 300 mm ").unwrap(), SizeAsk::ExtentMm(300.0));
        assert_eq!(parse_size("30cm").unwrap(), SizeAsk::ExtentMm(300.0));
        assert_eq!(parse_size("12 in").unwrap(), SizeAsk::ExtentMm(12.0 * 25.4));
        assert_eq!(parse_size("x2").unwrap(), SizeAsk::Factor(2.0));
        assert_eq!(parse_size("1.5×").unwrap(), SizeAsk::Factor(1.5));
        assert_eq!(parse_size("cm").unwrap(), SizeAsk::Units(10.0));
        assert_eq!(parse_size("inch").unwrap(), SizeAsk::Units(25.4));
        for bad in ["", "big", "12 furlongs", "x"] {
            let e = parse_size(bad).unwrap_err().to_string();
            assert!(e.contains("is not a size"), "{bad}: {e}");
        }
        assert_eq!(SizeAsk::ExtentMm(600.0).factor(300.0).unwrap(), 2.0);
        let e = SizeAsk::ExtentMm(0.0)
            .factor(300.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("scaled size 0 mm is out of range"), "{e}");
        let e = SizeAsk::Factor(-1.0).factor(300.0).unwrap_err().to_string();
        assert!(e.contains("scale factor -1 is out of range"), "{e}");
    }
}
