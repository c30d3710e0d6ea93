//! The sample-file loader on arbitrary bytes: never a panic; a file it accepts has at least one
//! row, every value finite and every position label in 1..=6.
#![no_main]

use ecompass_cli::samples::{read_samples_from, ReadOptions};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    // The first byte picks the options, so scales that overflow are reached too.
    let (flags, text) = match data.split_first() {
        Some((f, rest)) => (*f, rest),
        None => (0, data),
    };
    let scale = |bits: u8| match bits & 3 {
        0 => None,
        1 => Some(1e-3),
        2 => Some(1e300),
        _ => Some(-1e-300),
    };
    let options = ReadOptions {
        accel_scale: scale(flags),
        mag_scale: scale(flags >> 2),
        require_mag: flags & 16 != 0,
        skip_bad_rows: flags & 32 != 0,
    };
    if let Ok(recording) = read_samples_from(text, "fuzz.csv", &options) {
        assert!(!recording.rows.is_empty());
        for row in &recording.rows {
            assert!(row.accel.iter().all(|x| x.is_finite()), "{row:?}");
            assert!(
                row.mag.is_none_or(|m| m.iter().all(|x| x.is_finite())),
                "{row:?}"
            );
            assert!(row.t.is_none_or(f64::is_finite), "{row:?}");
            assert!(row.position.is_none_or(|p| (1..=6).contains(&p)), "{row:?}");
            if options.require_mag {
                assert!(row.mag.is_some());
            }
        }
    }
});
