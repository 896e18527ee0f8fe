//! The trajectory CSV parser (the one of `host fk eval` and `firmware-sim`)
//! on arbitrary text: what loads is finite, in time order, within +-pi and
//! not empty; errors name the file and line.
#![no_main]

use libfuzzer_sys::fuzz_target;
use shoulder_params::trajectory_csv::parse;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match parse(text, "fuzz.csv") {
        Ok(points) => {
            assert!(!points.is_empty());
            for w in points.windows(2) {
                assert!(w[1].t >= w[0].t);
            }
            for p in &points {
                assert!(p.t.is_finite());
                for a in p.theta {
                    assert!(a.is_finite() && a.abs() <= std::f64::consts::PI);
                }
            }
        }
        Err(e) => {
            let msg = e.to_string();
            assert!(
                msg.contains("fuzz.csv:"),
                "error does not name the file: {msg}"
            );
            assert!(
                !msg.chars().any(char::is_control),
                "control character in the error: {msg:?}"
            );
        }
    }
});
