//! Controller configuration files: any text either parses into a configuration that passes
//! validation (with at least one prediction step), or is refused naming the origin; never a panic.
#![no_main]

use kmpc_controller::config::MpcConfig;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match MpcConfig::from_toml_str(text, "fuzz.toml") {
        Ok(config) => {
            config.validate("fuzz.toml").expect("parsed configuration is valid");
            assert!(config.steps() >= 1 && config.steps_per_update() >= 1);
        }
        Err(err) => assert!(err.to_string().contains("fuzz.toml"), "{err}"),
    }
});
