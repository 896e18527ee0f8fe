//! The model file loader on arbitrary bytes. Byte 0 picks the mode: even =
//! the bytes are the whole file (header, length and CRC checks); odd = the
//! bytes are the JSON payload and the target writes a correct header, so the
//! fuzzer gets past the checksum into the schema and `Model::validate`.
//! A model that loads must predict without panicking or NaN on in-range
//! lengths, convert to the core types it claims, and save and load back
//! to the same model.
#![no_main]

use libfuzzer_sys::fuzz_target;
use shoulder_train::file::{crc32, from_bytes, to_bytes, MAGIC, VERSION};

fuzz_target!(|data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else {
        return;
    };
    let file = if mode % 2 == 0 {
        rest.to_vec()
    } else {
        let mut f = format!(
            "{MAGIC} {VERSION} bytes={} crc32={:08x}\n",
            rest.len(),
            crc32(rest)
        )
        .into_bytes();
        f.extend_from_slice(rest);
        f
    };
    match from_bytes(&file, "fuzz.model") {
        Ok(model) => {
            let _ = model.describe();
            let _ = model.parameter_count();
            // Lengths in the machine's range and some outside it.
            for l in [[0.40; 4], [0.35, 0.45, 0.38, 0.42], [0.0; 4], [10.0; 4]] {
                let (theta, _status) = model.predict(&l);
                assert!(
                    theta.iter().all(|a| a.is_finite()),
                    "predict gave {theta:?} for {l:?}"
                );
            }
            let bytes = to_bytes(&model).expect("a loaded model must save");
            let back = from_bytes(&bytes, "again").expect("a saved model must load");
            assert_eq!(back, model);
        }
        Err(e) => {
            let msg = e.to_string();
            assert!(
                msg.contains("fuzz.model"),
                "error does not name the file: {msg}"
            );
            assert!(
                !msg.chars().any(char::is_control),
                "control character in the error: {msg:?}"
            );
        }
    }
});
