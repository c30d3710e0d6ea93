//! The calibration reader on arbitrary text: never a panic; a file it accepts is finite and
//! invertible, survives a write/read round trip, and gives a compass whose answers are finite.
#![no_main]

use ecompass_cli::calfile::parse;
use ecompass_core::{Compass, Vector3};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(file) = parse(text) else {
        return;
    };
    assert!(file.validate().is_ok());
    let calibration = file.calibration();
    assert!(calibration.is_valid(), "{calibration:?}");
    let written = serde_json::to_string(&file).expect("an accepted file serialises");
    assert!(parse(&written).is_ok(), "{written}");
    let compass = Compass::new(calibration);
    for (a, m) in [
        ([0.0, 0.0, 1000.0], [200.0, 0.0, 400.0]),
        ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
        ([-3e4, 3e4, 3e4], [-3e4, 3e4, -3e4]),
    ] {
        if let Ok(att) = compass.attitude(&Vector3::from(a), &Vector3::from(m)) {
            assert!(att.roll.is_finite() && att.pitch.is_finite() && att.heading.is_finite());
            assert!(
                (0.0..std::f64::consts::TAU).contains(&att.heading),
                "{att:?}"
            );
        }
    }
});
