//! The TOML parameter file loader on arbitrary text. A file that loads must
//! survive `host params` (to_toml) and load back to the same parameters.
#![no_main]

use libfuzzer_sys::fuzz_target;
use shoulder_params::Params;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let origin = Path::new("fuzz.toml");
    match Params::parse(text, origin) {
        Ok(p) => {
            // Everything the rest of the host derives from a valid file.
            p.dynamics::<f64>().expect("validated dynamics");
            p.geometry::<f64>().expect("validated geometry");
            let _ = p.plant_params();
            let _ = p.controller_params::<f64>();
            let _ = p.fk_options::<f64>();
            let again = Params::parse(&p.to_toml(), origin).expect("to_toml output must load");
            assert_eq!(again, p);
        }
        Err(e) => {
            let msg = e.to_string();
            assert!(
                msg.contains("fuzz.toml"),
                "error does not name the file: {msg}"
            );
            assert!(
                !msg.chars().any(char::is_control),
                "control character in the error: {msg:?}"
            );
        }
    }
});
