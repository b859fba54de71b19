//! Fuzzes `Project::from_json`, the `.screwsplit` file parser: errors are fine, panics are not.
#![no_main]

use libfuzzer_sys::fuzz_target;
use screwsplit_core::document::Project;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = Project::from_json(text);
    }
});
