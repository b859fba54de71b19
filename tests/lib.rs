//! screwsplit-tests: the end-to-end test suite lives in `it/` (one test binary, one module
//! per area); this library target is empty.
