//! A magnetometer read more slowly than the accelerometer: the repeated readings held and
//! interpolated ([`FieldHold`]), checked sample by sample against the linear interpolation
//! written out here, and the calibration of such a recording against the same recording
//! without repeats.

use super::calibrator::{self, heading_error};
use ecompass_core::fit::field_hold::{repeats_field, FieldHold, Item, MAX_HELD};
use ecompass_core::fit::session::{calibrate, AccelInput, Calibrator, SessionOptions};
use ecompass_core::fit::{Position, Sample};
use ecompass_core::Vector3;
use ecompass_sim::Scenario;

fn item(a: f64, m: [f64; 3]) -> Item<f64> {
    (
        Sample {
            accel: Vector3::new(a, 0.0, 1.0),
            mag: Vector3::from(m),
        },
        None,
        None,
    )
}

/// Everything `hold` gives for `items`, in order, the end included.
fn through(hold: &mut FieldHold<f64>, items: &[Item<f64>]) -> Vec<Item<f64>> {
    let mut out = Vec::new();
    for it in items {
        if let Some(n) = hold.push(it) {
            out.extend((0..n).map(|k| hold.released(k).expect("released")));
            assert!(hold.released(n).is_none());
            out.push(*it);
        }
    }
    let n = hold.finish();
    out.extend((0..n).map(|k| hold.released(k).expect("released at the end")));
    out
}

#[test]
fn repeated_readings_get_the_field_interpolated_to_the_next() {
    // Readings every `r` samples, each repeated until the next; the accelerometer moves on.
    for r in 1..=MAX_HELD + 2 {
        let reading = |j: usize| [10.0 * j as f64, -3.0 * j as f64, 50.0];
        let items: Vec<Item<f64>> = (0..6 * r).map(|i| item(i as f64, reading(i / r))).collect();
        let mut hold = FieldHold::new();
        let out = through(&mut hold, &items);
        assert_eq!(out.len(), items.len(), "r = {r}: every sample once");
        // Up to MAX_HELD repeats are held; one more and the whole repeat goes on as it came.
        let fits = r - 1 <= MAX_HELD;
        for (i, (got, sent)) in out.iter().zip(&items).enumerate() {
            // The order and the accelerometer readings are kept.
            assert_eq!(got.0.accel, sent.0.accel, "r = {r}, sample {i}");
            let (j, k) = (i / r, i % r);
            // Past the last reading there is nothing to interpolate to: as it came.
            let expected = if !fits || j == 5 {
                Vector3::from(reading(j))
            } else {
                let (m0, m1) = (Vector3::from(reading(j)), Vector3::from(reading(j + 1)));
                m0 + (m1 - m0) * (k as f64 / r as f64)
            };
            assert!(
                (got.0.mag - expected).norm() < 1e-12,
                "r = {r}, sample {i}: {:?} vs {expected:?}",
                got.0.mag
            );
        }
        let interpolated = if fits { 5 * (r - 1) } else { 0 };
        assert_eq!(hold.interpolated(), interpolated, "r = {r}");
    }
}

#[test]
fn only_a_new_accelerometer_reading_with_an_old_field_is_held() {
    let a = item(1.0, [1.0, 2.0, 3.0]).0;
    assert!(repeats_field(&a, &item(2.0, [1.0, 2.0, 3.0]).0));
    // The whole sample again (logged twice), or a new field: not a repeat.
    assert!(!repeats_field(&a, &a));
    assert!(!repeats_field(&a, &item(2.0, [1.0, 2.0, 3.5]).0));
    // A magnetometer-only log (no accelerometer reading) repeats as it came.
    let nan = |m| {
        (
            Sample {
                accel: Vector3::from_element(f64::NAN),
                mag: Vector3::from(m),
            },
            None::<Position>,
        )
    };
    assert!(!repeats_field(
        &nan([1.0, 2.0, 3.0]).0,
        &nan([1.0, 2.0, 3.0]).0
    ));
    // A field that is not finite releases what is held, as it came, and is passed on.
    let mut hold = FieldHold::new();
    let items = [
        item(0.0, [1.0, 0.0, 0.0]),
        item(1.0, [1.0, 0.0, 0.0]),
        item(2.0, [f64::NAN, 0.0, 0.0]),
        item(3.0, [5.0, 0.0, 0.0]),
    ];
    let out = through(&mut hold, &items);
    assert_eq!(out.len(), 4);
    assert_eq!(out[1].0.mag.x, 1.0);
    assert!(out[2].0.mag.x.is_nan());
    assert_eq!(hold.interpolated(), 0);
}

#[test]
fn a_magnetometer_at_a_fifth_of_the_rate_calibrates_as_one_at_the_full_rate() {
    // Measured (`Calibrator<f64, 4096>`, as the CLI): repeats taken as they came gave 0.98° and
    // 1.10° on seeds 3 and 4 against 0.27° and 0.45° without repeats; interpolated, every seed
    // within 0.2° of its own no-repeat error. Margin: 0.25°.
    for seed in 1..=4 {
        let mut errors = Vec::new();
        for r in [1, 5] {
            let mut data = Scenario::continuous(seed, 0.03).generate();
            data.hold_mag(r);
            let samples = calibrator::session::<f64>(&data);
            let mut calibrator: Box<Calibrator<f64, 4096>> =
                Box::new(Calibrator::new(SessionOptions::default()));
            for s in &samples {
                calibrator.push_recorded(s);
            }
            assert_eq!(calibrator.samples(), samples.len());
            let report = calibrator.finish().expect("a calibration");
            assert!(report.verdict.accepted(), "seed {seed}, r {r}: {report}");
            assert_eq!(report.inputs, samples.len());
            if r == 5 {
                // Every fifth sample has a new reading: the others are interpolated, except
                // the identical ones (a whole sample again) and the last few.
                assert!(
                    calibrator.interpolated() > samples.len() * 3 / 4,
                    "{}",
                    calibrator.interpolated()
                );
            }
            let streamed = heading_error(&data, report.calibration);
            // The whole-recording pipeline interpolates the same way.
            let whole = calibrate(
                AccelInput::Fit(samples.as_slice()),
                samples.as_slice(),
                &SessionOptions::default(),
            )
            .expect("a calibration");
            errors.push((streamed, heading_error(&data, whole.calibration)));
        }
        println!(
            "seed {seed}: no repeats {:?}, repeated 5x {:?}",
            errors[0], errors[1]
        );
        assert!(
            errors[1].0 <= errors[0].0 + 0.25,
            "seed {seed}: streamed {errors:?}"
        );
        assert!(
            errors[1].1 <= errors[0].1 + 0.25,
            "seed {seed}: whole {errors:?}"
        );
    }
}
