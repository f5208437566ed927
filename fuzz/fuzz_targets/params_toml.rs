//! Vehicle parameter files: any text either parses into parameters that pass validation, or is
//! refused with an error that names the origin; never a panic.
#![no_main]

use kmpc_vehicle::params::Params;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match Params::from_toml_str(text, "fuzz.toml") {
        Ok(params) => params
            .validate("fuzz.toml")
            .expect("parsed parameters are valid"),
        Err(err) => assert!(err.to_string().contains("fuzz.toml"), "{err}"),
    }
});
