//! Parses and validates arbitrary text as a `--config` file, as `Config::load` does. A config
//! that passes must print back to TOML that loads and validates to the same config; anything
//! else must be a `ConfigError` (a user's typo), never a panic.
#![no_main]

use dovsg::config::Config;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(config) = Config::from_toml_str(text) else {
        return;
    };
    if config.validate().is_ok() {
        let again = Config::from_toml_str(&config.to_toml()).expect("a printed config loads");
        assert_eq!(
            again, config,
            "the printed config differs from the loaded one"
        );
    }
});
