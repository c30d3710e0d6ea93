//! A wrong magnetometer axis map (a flipped sign, a swap, a mirrored die) scatters the dip;
//! the axis search names the one map that makes it constant again.

use ecompass_core::fit::axis_search::rank_mag_axes;
use ecompass_core::fit::session::{calibrate, AccelInput, Problem, SessionOptions};
use ecompass_core::fit::{Position, Sample};
use ecompass_core::{AxisMap, Vector3};
use ecompass_sim::Scenario;

fn session(seed: u64, wrong: AxisMap) -> Vec<(Sample<f64>, Option<Position>)> {
    let data = Scenario::clean(seed).generate();
    data.positions
        .iter()
        .chain(data.dance.iter())
        .map(|s| {
            (
                Sample {
                    accel: Vector3::from(s.accel.map(f64::from)),
                    mag: wrong.apply(&Vector3::from(s.mag.map(f64::from))),
                },
                s.position.and_then(Position::from_number),
            )
        })
        .collect()
}

#[test]
fn a_wrong_magnetometer_map_is_refused_and_the_right_one_found() {
    // Flipped z (the contested LSM303AGR sign), a swap of x and y (mirrored), a rotation.
    for (seed, text) in [
        (1u64, "+x+y-z"),
        (2, "+y+x+z"),
        (3, "+y-x+z"),
        (4, "-x+y+z"),
    ] {
        let wrong = AxisMap::parse_mirrored(text).unwrap();
        let samples = session(seed, wrong);
        let report = calibrate(
            AccelInput::Fit(samples.as_slice()),
            samples.as_slice(),
            &SessionOptions::default(),
        )
        .unwrap();
        assert!(!report.verdict.accepted(), "{text}: accepted\n{report}");
        let suspect = report
            .verdict
            .refusals()
            .any(|p| matches!(p, Problem::DipSpread { .. } | Problem::AxesDisagree { .. }));
        assert!(suspect, "{text}: refused for another reason\n{report}");
        let plain: Vec<Sample<f64>> = samples.iter().map(|(s, _)| *s).collect();
        let unit = report.mag.fit.ellipsoid.mag_calibration();
        let [best, second] =
            rank_mag_axes(plain.as_slice(), &report.calibration.accel, &unit).unwrap();
        println!(
            "{text}: best {} ({:.2}° spread), next {} ({:.2}°)",
            best.map,
            best.spread.to_degrees(),
            second.map,
            second.spread.to_degrees()
        );
        // The map found undoes the wrong one: together they are the identity.
        assert_eq!(wrong.then(best.map), AxisMap::IDENTITY, "{text}");
        // Measured 1.53-2.01° (the 2° misalignment and the hand motion still in, every
        // gravity-weighted sample), the next best 22-24°. Limit: worst + 25 %.
        assert!(best.spread.to_degrees() < 2.5, "{text}");
        assert!(second.spread > 3.0 * best.spread, "{text}");
    }
}

#[test]
fn then_composes_maps_in_order() {
    let a = AxisMap::parse("+y+x-z").unwrap();
    let b = AxisMap::parse_mirrored("-x+y+z").unwrap();
    let v = Vector3::new(1.0, 2.0, 3.0);
    assert_eq!(a.then(b).apply(&v), b.apply(&a.apply(&v)));
    assert_eq!(a.then(a.inverse()), AxisMap::IDENTITY);
    assert_eq!(AxisMap::all().count(), 48);
    assert_eq!(AxisMap::all().filter(|m| m.is_right_handed()).count(), 24);
}
