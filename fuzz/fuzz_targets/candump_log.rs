//! The candump -L log parser on arbitrary text. A log that parses must
//! format back to lines that parse to the same frames.
#![no_main]

use libfuzzer_sys::fuzz_target;
use shoulder_bus::candump::{format_line, parse_frame, parse_line, parse_log};

fuzz_target!(|data: &[u8]| {
    // The host reads logs with read_to_string: non-UTF-8 is refused there.
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let _ = parse_frame(text);
    match parse_log(text) {
        Ok(entries) => {
            for e in &entries {
                let line = format_line(&e.frame, &e.iface);
                let back = parse_line(&line, 1)
                    .expect("a formatted line must parse")
                    .expect("a formatted line is not blank");
                assert_eq!(back.frame.frame, e.frame.frame);
                assert_eq!(back.iface, e.iface);
                // The log keeps microseconds.
                assert_eq!(back.frame.time.as_secs(), e.frame.time.as_secs());
                assert_eq!(
                    back.frame.time.subsec_micros(),
                    e.frame.time.subsec_micros()
                );
            }
        }
        Err(e) => {
            let msg = e.to_string();
            assert!(msg.starts_with("line "), "{msg}");
            assert!(
                !msg.chars().any(char::is_control),
                "control character in the error: {msg:?}"
            );
        }
    }
});
