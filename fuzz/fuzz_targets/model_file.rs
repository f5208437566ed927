//! Koopman model files: raw bytes (the header, length and checksum checks) and, so that the
//! fuzzer gets past the checksum, arbitrary payloads sealed with a correct header (the JSON and
//! the model checks). Either a model with consistent, finite matrices or an error naming the
//! file; never a panic.
#![no_main]

use kmpc_koopman::file::{from_text, seal};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else {
        return;
    };
    let Ok(text) = std::str::from_utf8(rest) else {
        return;
    };
    let text = if mode % 2 == 0 { text.to_string() } else { seal(text) };
    match from_text(&text, "fuzz.kmodel") {
        Ok(model) => {
            let nz = model.a.nrows();
            assert_eq!(model.a.ncols(), nz);
            assert!(model.a.iter().all(|v| v.is_finite()));
            assert!(model.b.iter().all(|v| v.is_finite()));
        }
        Err(err) => assert!(err.to_string().contains("fuzz.kmodel"), "{err}"),
    }
});
