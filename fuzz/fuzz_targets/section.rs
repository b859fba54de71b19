//! Fuzzes `Section::parse` (the `--section` text): on success the normal must be finite and
//! non-zero and the radius finite and positive.
#![no_main]

use libfuzzer_sys::fuzz_target;
use screwsplit_core::contour::Section;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        if let Ok(s) = Section::parse(text) {
            assert!(
                s.normal.is_finite() && s.normal.length() > 0.0,
                "bad normal {:?} from {text:?}",
                s.normal
            );
            assert!(
                s.radius_mm.is_finite() && s.radius_mm > 0.0,
                "bad radius {} from {text:?}",
                s.radius_mm
            );
        }
    }
});
