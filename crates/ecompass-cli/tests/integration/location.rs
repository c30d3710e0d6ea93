//! `location`: the World Magnetic Model against NOAA's published WMM2025 test values, parsing
//! of `--location` and `--date`, dates outside the model, and the calibration check naming its
//! cause on simulated data (wrong axis map, wrong scale, a disturbed field).

use ecompass_cli::date::Date;
use ecompass_cli::location::{
    compare_fitted, model_at, Cause, Comparison, FieldModel, Fitted, Judgement, Location,
    LocationError, Thresholds, Zone, OVERRIDE_FLAG,
};
use ecompass_core::fit::session::Acceptance;
use ecompass_sim::{EarthField, Sample, Scenario, ScenarioData, TestPose};

fn date(text: &str) -> Date {
    text.parse().unwrap()
}

/// Decimal year as the WMM software counts it: `year + (ordinal − 1) / days_in_year`.
fn decimal_year(d: Date) -> f64 {
    let days = if Date::new(d.year(), 2, 29).is_some() {
        366.0
    } else {
        365.0
    };
    f64::from(d.year()) + f64::from(d.ordinal() - 1) / days
}

fn at(lat: f64, lon: f64, alt_m: f64, day: &str) -> FieldModel {
    model_at(&Location::new(lat, lon, alt_m).unwrap(), date(day)).unwrap()
}

/// Rows of NOAA NCEI's `WMM2025_TestValues.txt` (the "test values" file in `WMM2025COF.zip`,
/// published with the WMM2025 coefficients, December 2024): decimal year, height above the
/// WGS 84 ellipsoid (km), latitude, longitude, declination (°), inclination (°), H (nT),
/// F (nT). The rows at whole years are used, since the model takes a date and a half year is
/// no whole day. The table prints D and I to 0.01° and H, F to 10⁻⁶ nT.
#[rustfmt::skip]
const NCEI_TEST_VALUES: [[f64; 8]; 8] = [
    // year   km    lat     lon     D       I       H (nT)        F (nT)
    [2025.0, 28.0,  89.0, -121.0, -99.77, 88.47,  1504.298146, 56214.419888],
    [2025.0, 65.0,  43.0,   93.0,   0.50, 64.10, 24300.764692, 55626.621348],
    [2025.0, 51.0, -33.0,  109.0,  -5.49, -67.50, 21838.046477, 57054.752538],
    [2026.0, 74.0, -57.0,    3.0, -22.51, -58.65, 14362.206593, 27606.226129],
    [2026.0, 69.0,  23.0,   63.0,   1.17, 35.92, 34565.858527, 42684.549360],
    [2027.0, 44.0,  22.0,  174.0,   6.46, 31.89, 28867.487799, 33999.066253],
    [2028.0, 49.0,  20.0,  167.0,   5.10, 26.82, 30251.262453, 33898.298187],
    [2029.0, 58.0,  32.0,   19.0,   4.11, 46.03, 29434.989012, 42393.219362],
];

/// Rounding of the table's D and I (half of 0.01°) plus the crate's `f32` arithmetic (measured
/// at most 0.005°).
const ANGLE_TOL_DEG: f64 = 0.011;
/// The crate computes in `f32`: measured at most 0.02 nT on H and F at whole-year dates.
const FIELD_TOL_NT: f64 = 0.25;

#[test]
fn matches_the_ncei_wmm2025_test_values() {
    for [year, km, lat, lon, d, i, h, f] in NCEI_TEST_VALUES {
        let m = at(lat, lon, km * 1000.0, &format!("{year:.0}-01-01"));
        let what = format!("{year} {km} km {lat},{lon}");
        assert_eq!(m.model, "WMM2025", "{what}");
        assert!(
            (m.declination_deg - d).abs() <= ANGLE_TOL_DEG,
            "{what}: D {} vs {d}",
            m.declination_deg
        );
        assert!(
            (m.inclination_deg - i).abs() <= ANGLE_TOL_DEG,
            "{what}: I {} vs {i}",
            m.inclination_deg
        );
        assert!(
            (m.horizontal_ut * 1000.0 - h).abs() <= FIELD_TOL_NT,
            "{what}: H {} vs {h}",
            m.horizontal_ut * 1000.0
        );
        assert!(
            (m.total_ut * 1000.0 - f).abs() <= FIELD_TOL_NT,
            "{what}: F {} vs {f}",
            m.total_ut * 1000.0
        );
    }
}

/// WMM2025 Technical Report (NOAA NCEI and BGS, doi:10.25923/prbc-s316), Table 6, epoch
/// 2025.0: height (km), latitude, longitude (240° written −120°), D (°), I (°), F (nT).
/// D and I are printed to 0.01°, F to 0.1 nT. The 100 km rows exercise the altitude.
#[rustfmt::skip]
const REPORT_TABLE_6: [[f64; 6]; 6] = [
    // km    lat     lon     D      I        F (nT)
    [  0.0,  80.0,    0.0,  1.28,  83.21, 55178.5],
    [  0.0,   0.0,  120.0, -0.16, -14.93, 41064.3],
    [  0.0, -80.0, -120.0, 68.78, -72.00, 54698.2],
    [100.0,  80.0,    0.0,  0.85,  83.26, 52964.9],
    [100.0,   0.0,  120.0, -0.15, -15.08, 39032.1],
    [100.0, -80.0, -120.0, 68.21, -72.19, 52035.0],
];

#[test]
fn matches_the_wmm2025_report_table_6_at_two_altitudes() {
    for [km, lat, lon, d, i, f] in REPORT_TABLE_6 {
        let m = at(lat, lon, km * 1000.0, "2025-01-01");
        let what = format!("{km} km {lat},{lon}");
        assert!(
            (m.declination_deg - d).abs() <= ANGLE_TOL_DEG,
            "{what}: D {}",
            m.declination_deg
        );
        assert!(
            (m.inclination_deg - i).abs() <= ANGLE_TOL_DEG,
            "{what}: I {}",
            m.inclination_deg
        );
        assert!(
            (m.total_ut * 1000.0 - f).abs() <= 0.05 + FIELD_TOL_NT,
            "{what}: F {}",
            m.total_ut * 1000.0
        );
    }
    // The altitude matters: 100 km up the field is about 5 % weaker.
    let ground = at(80.0, 0.0, 0.0, "2025-01-01");
    let up = at(80.0, 0.0, 100_000.0, "2025-01-01");
    assert!(up.total_ut < 0.97 * ground.total_ut);
}

#[test]
fn model_carries_uncertainty_and_the_pole_zones() {
    let m = at(49.2231, 17.6625, 250.0, "2026-06-01");
    assert!((0.2..0.6).contains(&m.declination_sigma_deg), "{m}");
    assert!((m.inclination_sigma_deg - 0.20).abs() < 1e-6);
    assert!((m.total_sigma_ut - 0.138).abs() < 1e-6);
    assert_eq!(m.zone, None);
    assert_eq!(m.warning(), None);
    assert!((total_mg(&m) - 10.0 * m.total_ut).abs() < 1e-9);
    let line = m.to_string();
    assert!(line.starts_with("WMM2025 at 49.2231°N 17.6625°E 250 m, 2026-06-01: declination +"));

    // WMM2025 north dip pole (report Table 4): the field is vertical, headings meaningless.
    let pole = at(85.762, 139.298, 0.0, "2025-01-01");
    assert_eq!(pole.zone, Some(Zone::Blackout));
    assert!(pole.warning().unwrap().contains("unreliable"));
    assert!(pole.inclination_deg > 89.9);
}

#[test]
fn dates_before_2025_use_wmm2020_and_dates_outside_are_refused() {
    let old = at(49.2231, 17.6625, 250.0, "2023-05-10");
    assert_eq!(old.model, "WMM2020");
    let new = at(49.2231, 17.6625, 250.0, "2025-01-01");
    // The declination grows by about 0.1-0.2°/year here.
    assert!(new.declination_deg > old.declination_deg);

    let here = Location::new(49.2231, 17.6625, 250.0).unwrap();
    for day in ["2030-01-01", "2019-12-31", "1970-01-01"] {
        let err = model_at(&here, date(day)).unwrap_err();
        let LocationError::DateOutOfRange { first, last, .. } = &err else {
            panic!("{day}: {err:?}");
        };
        assert_eq!(
            (first.to_string(), last.to_string()),
            ("2020-01-01".into(), "2029-12-31".into())
        );
        let text = err.to_string();
        assert!(
            text.contains(day) && text.contains("2020-01-01 to 2029-12-31"),
            "{text}"
        );
        assert!(
            err.hint().unwrap().contains("--declination"),
            "{:?}",
            err.hint()
        );
    }
    let late = model_at(&here, date("2031-03-01")).unwrap_err();
    assert!(late.hint().unwrap().contains("not extrapolated"));
    // The last and first days are inside.
    assert!(model_at(&here, date("2029-12-31")).is_ok());
    assert!(model_at(&here, date("2020-01-01")).is_ok());
}

#[test]
fn parses_locations() {
    let l: Location = "49.22,17.66".parse().unwrap();
    assert_eq!((l.lat_deg, l.lon_deg, l.alt_m), (49.22, 17.66, 0.0));
    let l: Location = " -33.87 , -151.21 , 58 ".parse().unwrap();
    assert_eq!((l.lat_deg, l.lon_deg, l.alt_m), (-33.87, -151.21, 58.0));
    assert_eq!(l.to_string(), "33.8700°S 151.2100°W 58 m");
    let l: Location = "90,-180,-100".parse().unwrap();
    assert_eq!((l.lat_deg, l.lon_deg, l.alt_m), (90.0, -180.0, -100.0));
}

#[test]
fn location_errors_say_what_is_wrong() {
    let err = |s: &str| s.parse::<Location>().unwrap_err();

    assert_eq!(err("91,10"), LocationError::Latitude(91.0));
    assert!(err("-90.5,10")
        .to_string()
        .contains("latitude -90.5 is outside -90..90"));
    assert_eq!(err("10,180.5"), LocationError::Longitude(180.5));
    let e = err("10,240");
    assert!(e
        .to_string()
        .contains("longitude 240 is outside -180..180 degrees (negative = west)"));
    assert_eq!(e.hint().unwrap(), "for 240° east write -120");
    assert_eq!(err("10,20,900000"), LocationError::Altitude(900_000.0));

    assert_eq!(
        err("north,20"),
        LocationError::NotANumber {
            what: "latitude",
            text: "north".into()
        }
    );
    assert_eq!(
        err("10,,5"),
        LocationError::NotANumber {
            what: "longitude",
            text: "".into()
        }
    );
    assert_eq!(
        err("10,20,5m"),
        LocationError::NotANumber {
            what: "altitude",
            text: "5m".into()
        }
    );
    assert!(matches!(
        err("nan,20"),
        LocationError::NotANumber {
            what: "latitude",
            ..
        }
    ));
    assert!(matches!(
        err("10,inf"),
        LocationError::NotANumber {
            what: "longitude",
            ..
        }
    ));

    let e = err("49");
    assert_eq!(
        e,
        LocationError::Format {
            text: "49".into(),
            values: 1
        }
    );
    assert!(e.to_string().contains("expected LAT,LON or LAT,LON,ALT_M"));
    // A decimal comma makes four values: the hint says to use a dot.
    let e = err("49,22,17,66");
    assert_eq!(
        e,
        LocationError::Format {
            text: "49,22,17,66".into(),
            values: 4
        }
    );
    assert!(e.hint().unwrap().contains("dot"));

    // As a CLI error, with the hint.
    let cli: ecompass_cli::error::CliError = err("49").into();
    assert!(cli.to_string().contains("hint: e.g. --location"));
}

#[test]
fn parses_dates() {
    let d = date("2028-02-29");
    assert_eq!(
        (d.year(), d.month(), d.day(), d.ordinal()),
        (2028, 2, 29, 60)
    );
    assert_eq!(d.to_string(), "2028-02-29");
    assert_eq!(decimal_year(date("2026-01-01")), 2026.0);
    assert!((decimal_year(date("2027-07-02")) - (2027.0 + 182.0 / 365.0)).abs() < 1e-12);
    assert_eq!(date("2028-12-31").ordinal(), 366);

    for bad in [
        "2026-02-29",
        "2026-13-01",
        "2026-00-10",
        "2026-6-1",
        "26-06-01",
        "2026/06/01",
        "",
        "2026-06-01x",
    ] {
        let e = bad.parse::<Date>().unwrap_err();
        assert_eq!(
            LocationError::from(e.clone()),
            LocationError::DateFormat(bad.into()),
            "{bad}"
        );
        assert!(e.to_string().contains("expected YYYY-MM-DD"));
    }

    // Today (UTC) by default, and the word `today`.
    let today = Date::parse_or_today(None).unwrap();
    assert_eq!(today, Date::today_utc());
    assert_eq!(date("today"), today);
    assert_eq!(
        Date::parse_or_today(Some("2026-06-01")).unwrap(),
        date("2026-06-01")
    );

    // Serialised as the text form.
    let json = serde_json::to_string(&date("2026-06-01")).unwrap();
    assert_eq!(json, "\"2026-06-01\"");
    assert_eq!(
        serde_json::from_str::<Date>(&json).unwrap(),
        date("2026-06-01")
    );
    assert!(serde_json::from_str::<Date>("\"2026-02-30\"").is_err());
}

#[test]
fn true_heading_adds_the_declination() {
    assert_eq!(true_heading_deg(10.0, 5.5), 15.5);
    assert_eq!(true_heading_deg(358.0, 5.0), 3.0);
    assert_eq!(true_heading_deg(2.0, -5.0), 357.0);
    assert_eq!(true_heading_deg(-1e-15, 0.0), 0.0);
    let m = at(49.2231, 17.6625, 250.0, "2026-06-01");
    let t = true_heading_deg(100.0, m.declination_deg);
    assert!((t - (100.0 + m.declination_deg)).abs() < 1e-12);
    // Zlín is east of the agonic line: about 5-6° east in 2026.
    assert!((4.5..7.0).contains(&m.declination_deg), "{m}");
}

// ---- the check against the model, on simulated data ----

/// Zlín (the seed paper's university), mid-2026.
fn zlin() -> FieldModel {
    at(49.2231, 17.6625, 250.0, "2026-06-01")
}

/// A clean LSM303AGR-like scenario at a site with this field (mG, degrees).
fn scenario_with_field(strength_mg: f64, dip_deg: f64) -> ScenarioData {
    let mut scenario = Scenario::clean(9);
    scenario.params.field = EarthField {
        strength: strength_mg,
        dip_deg,
    };
    scenario.generate()
}

/// `S·m` for a signed permutation `S` (rows).
fn map(s: &[[f64; 3]; 3], m: [f64; 3]) -> [f64; 3] {
    let mut out = [0.0; 3];
    for (o, row) in out.iter_mut().zip(s) {
        *o = row[0] * m[0] + row[1] * m[1] + row[2] * m[2];
    }
    out
}

const IDENTITY: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
const FLIP_Z: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]];
const SWAP_XY: [[f64; 3]; 3] = [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]];
const MINUS_I: [[f64; 3]; 3] = [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]];

/// The true calibration applied, then `mag_map` on the magnetometer and `accel_map` on the
/// accelerometer: (gravity-positive g, mG) pairs.
fn pairs<'a>(
    data: &'a ScenarioData,
    samples: impl IntoIterator<Item = &'a Sample> + 'a,
    accel_map: &'a [[f64; 3]; 3],
    mag_map: &'a [[f64; 3]; 3],
) -> impl Iterator<Item = ([f64; 3], [f64; 3])> + 'a {
    samples.into_iter().map(move |s| {
        (
            map(accel_map, data.truth.accel(s.accel)),
            map(mag_map, data.truth.mag(s.mag)),
        )
    })
}

fn pose_samples(poses: &[TestPose]) -> impl Iterator<Item = &Sample> {
    poses.iter().flat_map(|p| p.samples.iter())
}

/// The fit's view: mean dip, its spread and the mean field in µT.
fn measure(pairs: impl Iterator<Item = ([f64; 3], [f64; 3])>) -> Fitted {
    let pairs: Vec<_> = pairs.collect();
    let stats = DipStats::from_pairs(pairs.iter().copied()).unwrap();
    let field_mg = pairs
        .iter()
        .map(|(_, m)| (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt())
        .sum::<f64>()
        / pairs.len() as f64;
    Fitted {
        dip_deg: stats.mean_deg,
        dip_spread_deg: Some(stats.spread_deg),
        field_ut: Some(field_mg / 10.0),
    }
}

#[test]
fn a_correct_calibration_at_its_place_is_ok() {
    let model = zlin();
    let data = scenario_with_field(total_mg(&model), model.inclination_deg);
    let fitted = measure(pairs(
        &data,
        pose_samples(&data.test_poses),
        &IDENTITY,
        &IDENTITY,
    ));
    assert!(fitted.dip_spread_deg.unwrap() < 1.0, "{fitted:?}");
    let c = compare_fitted(&model, &fitted, &Thresholds::default(), Judgement::Ok);
    assert_eq!(c.cause, None);
    assert!(c.dip_diff_deg.abs() < 0.3, "{c}");
    assert!((c.field_ratio.unwrap() - 1.0).abs() < 0.01, "{c}");
    assert!(c.refusal().is_none());

    let text = c.to_string();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 4, "{text}");
    assert!(
        lines[0].starts_with("location check: WMM2025 at 49.2231°N 17.6625°E 250 m, 2026-06-01")
    );
    assert!(
        lines[1].starts_with("  dip: ")
            && lines[1].contains("(a limitation beyond 2°, refused beyond 5°)")
    );
    assert!(
        lines[2].starts_with("  field: ")
            && lines[2].contains("(a limitation beyond 7 %, refused beyond 15 %)")
    );
    assert_eq!(lines[3], "  verdict: ok");

    // Without the sensor scale only the dip is checked.
    let c = compare(&model, fitted.dip_deg, None, Judgement::Ok);
    assert_eq!((c.cause, c.field_ratio), (None, None));
    assert!(c
        .to_string()
        .contains("field:   not checked (sensor scale unknown)"));
}

#[test]
fn a_mirrored_magnetometer_z_is_caught_as_an_axis_mapping() {
    let model = zlin();
    let data = scenario_with_field(total_mg(&model), model.inclination_deg);

    // Near-level static poses (|roll|, |pitch| ≤ 35°): the dip's sign flips.
    let fitted = measure(pairs(
        &data,
        pose_samples(&data.test_poses),
        &IDENTITY,
        &FLIP_Z,
    ));
    assert!(fitted.dip_deg < -20.0, "{fitted:?}");
    // The mean alone (what `compare` takes) names it.
    let c = compare(&model, fitted.dip_deg, fitted.field_ut, Judgement::Refused);
    assert_eq!(c.cause, Some(Cause::AxisMapping), "{c}");
    assert!(c.explanation.contains("opposite sign"), "{}", c.explanation);
    assert!(
        (c.field_ratio.unwrap() - 1.0).abs() <= c.thresholds.field_suspect,
        "a map does not change |M|: {c}"
    );
    let text = c.to_string();
    assert!(
        text.contains("verdict: refused — likely cause: wrong axis mapping"),
        "{text}"
    );
    assert!(text.contains("--mag-axes"), "{text}");

    let err = c.refusal().unwrap();
    assert!(
        err.to_string().contains("likely cause: wrong axis mapping"),
        "{err}"
    );
    assert!(err.hint.as_deref().unwrap().contains(OVERRIDE_FLAG));
    // The override makes the mismatch a limitation in the verdict: no refusal, the same cause.
    let kept = compare(
        &model,
        fitted.dip_deg,
        fitted.field_ut,
        Judgement::Limitation,
    );
    assert!(kept.refusal().is_none(), "the override keeps it");
    assert_eq!(kept.cause, Some(Cause::AxisMapping));
    assert!(
        kept.to_string()
            .contains("verdict: a limitation — likely cause: wrong axis mapping"),
        "{kept}"
    );

    // The six positions of the guided procedure: 4 read +dip, 2 read −dip, so the mean is
    // about a third of the dip, far off (no sign flip) → still the axis mapping.
    let still = data.positions.iter().filter(|s| s.position.is_some());
    let six = measure(pairs(&data, still, &IDENTITY, &FLIP_Z));
    assert!(
        (six.dip_deg - model.inclination_deg / 3.0).abs() < 3.0,
        "{six:?}"
    );
    let c = compare(&model, six.dip_deg, six.field_ut, Judgement::Refused);
    assert_eq!(c.cause, Some(Cause::AxisMapping), "{c}");
    assert!(
        c.explanation.contains("more than a disturbance"),
        "{}",
        c.explanation
    );
}

#[test]
fn swapped_x_and_y_are_caught_by_the_dip_spread() {
    let model = zlin();
    let data = scenario_with_field(total_mg(&model), model.inclination_deg);
    let fitted = measure(pairs(
        &data,
        pose_samples(&data.test_poses),
        &IDENTITY,
        &SWAP_XY,
    ));
    // Near level a swap of the horizontal axes barely moves the mean dip, but the dip now
    // depends on the attitude.
    let spread = fitted.dip_spread_deg.unwrap();
    assert!(spread > 15.0, "{fitted:?}");
    // Even where the mean dip agrees with the model (the verdict refuses the spread itself),
    // the spread names the axis mapping.
    let c = compare_fitted(&model, &fitted, &Thresholds::default(), Judgement::Ok);
    assert_eq!(c.cause, Some(Cause::AxisMapping), "{c}");
    assert!(
        c.explanation.contains("changes with the attitude"),
        "{}",
        c.explanation
    );
    assert!(c.to_string().contains(", spread "), "{c}");
    assert!(
        c.to_string()
            .contains("verdict: ok; the dip spread's likely cause: wrong axis mapping"),
        "{c}"
    );
    assert!(
        c.refusal().is_none(),
        "the verdict refuses the spread, not the mean"
    );
}

#[test]
fn a_specific_force_accelerometer_reverses_the_dip_exactly() {
    let model = zlin();
    let data = scenario_with_field(total_mg(&model), model.inclination_deg);
    // The accelerometer's map not mirrored: it reads −g (up-positive) instead of gravity.
    let fitted = measure(pairs(
        &data,
        pose_samples(&data.test_poses),
        &MINUS_I,
        &IDENTITY,
    ));
    assert!(
        (fitted.dip_deg + model.inclination_deg).abs() < 0.5,
        "{fitted:?}"
    );
    assert!(fitted.dip_spread_deg.unwrap() < 1.0, "steady: {fitted:?}");
    let c = compare_fitted(&model, &fitted, &Thresholds::default(), Judgement::Refused);
    assert_eq!(c.cause, Some(Cause::AxisMapping), "{c}");
    assert!(
        c.explanation.contains("specific force"),
        "{}",
        c.explanation
    );
}

#[test]
fn a_field_ten_times_too_strong_is_a_sensor_scale() {
    let model = zlin();
    let data = scenario_with_field(total_mg(&model), model.inclination_deg);
    let mut fitted = measure(pairs(
        &data,
        pose_samples(&data.test_poses),
        &IDENTITY,
        &IDENTITY,
    ));
    // mG read as µT.
    fitted.field_ut = fitted.field_ut.map(|f| f * 10.0);
    let c = compare_fitted(&model, &fitted, &Thresholds::default(), Judgement::Refused);
    assert_eq!(c.cause, Some(Cause::SensorScale), "{c}");
    assert!(c.dip_diff_deg.abs() <= c.thresholds.dip_suspect_deg, "{c}");
    assert!(c.explanation.contains("factor 10 "), "{}", c.explanation);
    assert!(
        c.explanation.contains("multiply --mag-scale by 0.1"),
        "{}",
        c.explanation
    );
    assert!(
        c.to_string().contains("likely cause: wrong sensor scale"),
        "{c}"
    );

    // nT read as µT, gauss read as µT.
    let thousand = compare(
        &model,
        fitted.dip_deg,
        Some(model.total_ut * 1000.0),
        Judgement::Refused,
    );
    assert!(
        thousand.explanation.contains("factor 1000"),
        "{}",
        thousand.explanation
    );
    let hundredth = compare(
        &model,
        fitted.dip_deg,
        Some(model.total_ut / 100.0),
        Judgement::Refused,
    );
    assert!(
        hundredth
            .explanation
            .contains("multiply --mag-scale by 100"),
        "{}",
        hundredth.explanation
    );
    assert_eq!(hundredth.cause, Some(Cause::SensorScale));
}

#[test]
fn a_dlhc_gain_mix_up_is_a_sensor_scale_with_the_gains_named() {
    let model = zlin();
    // Counts of a chip at ±1.3 G (1100 LSB/G) converted with the ±1.9 G gain (855 LSB/G).
    let c = compare(
        &model,
        model.inclination_deg + 0.4,
        Some(model.total_ut * 1100.0 / 855.0),
        Judgement::Refused,
    );
    assert_eq!(c.cause, Some(Cause::SensorScale), "{c}");
    assert!(
        c.explanation.contains(
            "set to LSM303DLHC ±1.3 G (1100 LSB/G) converted as LSM303DLHC ±1.9 G (855 LSB/G)"
        ),
        "{}",
        c.explanation
    );
    // 9 % too strong with a normal dip: a limitation, and still a scale (a disturbance would
    // turn the field too).
    let c = compare(
        &model,
        model.inclination_deg - 0.5,
        Some(model.total_ut * 1.09),
        Judgement::Limitation,
    );
    assert_eq!(c.cause, Some(Cause::SensorScale), "{c}");
}

/// The earth's field plus a disturbance fixed in the room (north and down components, mG):
/// the field the sensor sees everywhere in the calibration, as strength and dip.
fn disturbed(model: &FieldModel, north_mg: f64, down_mg: f64) -> (f64, f64) {
    let dip = model.inclination_deg.to_radians();
    let n = total_mg(model) * dip.cos() + north_mg;
    let d = total_mg(model) * dip.sin() + down_mg;
    ((n * n + d * d).sqrt(), d.atan2(n).to_degrees())
}

#[test]
fn a_disturbed_field_is_a_magnet_or_steel_nearby() {
    let model = zlin();

    // A modest disturbance (about 8 % of the field): a limitation (2-5° off).
    let (strength, dip) = disturbed(&model, 40.0, -10.0);
    let data = scenario_with_field(strength, dip);
    let fitted = measure(pairs(
        &data,
        pose_samples(&data.test_poses),
        &IDENTITY,
        &IDENTITY,
    ));
    assert!(
        fitted.dip_spread_deg.unwrap() < 1.0,
        "a room field is steady: {fitted:?}"
    );
    let c = compare_fitted(
        &model,
        &fitted,
        &Thresholds::default(),
        Judgement::Limitation,
    );
    let t = c.thresholds;
    assert!(
        (t.dip_suspect_deg..=t.dip_refuse_deg).contains(&c.dip_diff_deg.abs()),
        "{c}"
    );
    assert_eq!(c.cause, Some(Cause::MagnetOrSteel), "{c}");
    assert!(c.explanation.contains("disturbed"), "{}", c.explanation);
    assert!(
        c.refusal().is_none(),
        "a limitation is reported, not refused"
    );

    // A stronger one (steel desk): refused, same cause.
    let (strength, dip) = disturbed(&model, 90.0, 30.0);
    let data = scenario_with_field(strength, dip);
    let fitted = measure(pairs(
        &data,
        pose_samples(&data.test_poses),
        &IDENTITY,
        &IDENTITY,
    ));
    let c = compare_fitted(&model, &fitted, &Thresholds::default(), Judgement::Refused);
    assert!(
        c.dip_diff_deg.abs() > 5.0 && c.dip_diff_deg.abs() < 15.0,
        "{c}"
    );
    assert_eq!(c.cause, Some(Cause::MagnetOrSteel), "{c}");
    assert!(
        c.to_string()
            .contains("likely cause: a magnet or steel nearby"),
        "{c}"
    );
    let err = c.refusal().unwrap();
    assert!(err.hint.as_deref().unwrap().contains(OVERRIDE_FLAG));

    // Unknown scale: the dip alone still names it.
    let c = compare(&model, fitted.dip_deg, None, Judgement::Refused);
    assert_eq!(c.cause, Some(Cause::MagnetOrSteel), "{c}");
}

#[test]
fn thresholds_are_the_verdicts_and_serialised_with_the_comparison() {
    let model = zlin();
    // The core's default acceptance is what the comparison reports.
    let t = Thresholds::default();
    assert!((t.dip_suspect_deg - 2.0).abs() < 1e-9 && (t.dip_refuse_deg - 5.0).abs() < 1e-9);
    assert_eq!((t.field_suspect, t.field_refuse), (0.07, 0.15));
    // A stricter acceptance is reported as it is, and a dip 1.5° off is a disturbance.
    let strict = Thresholds::of(&Acceptance {
        warn_reference_dip: 0.5f64.to_radians(),
        max_reference_dip: 1.0f64.to_radians(),
        ..Acceptance::default()
    });
    assert!((strict.dip_refuse_deg - 1.0).abs() < 1e-9, "{strict:?}");
    let c = compare_fitted(
        &model,
        &Fitted {
            dip_deg: model.inclination_deg + 1.5,
            dip_spread_deg: None,
            field_ut: None,
        },
        &strict,
        Judgement::Refused,
    );
    assert_eq!(c.cause, Some(Cause::MagnetOrSteel));
    let json = serde_json::to_value(&c).unwrap();
    assert_eq!(json["verdict"], "refused");
    assert_eq!(json["cause"], "magnet_or_steel");
    assert_eq!(json["date"], "2026-06-01");
    assert!((json["thresholds"]["dip_refuse_deg"].as_f64().unwrap() - 1.0).abs() < 1e-9);
    let model_json = serde_json::to_value(&model).unwrap();
    assert_eq!(model_json["model"], "WMM2025");
    assert_eq!(model_json["location"]["lat_deg"], 49.2231);
}

#[test]
fn dip_of_a_pair() {
    let dip = 66f64.to_radians();
    let a = [0.0, 0.0, 1.0];
    let m = [dip.cos() * 480.0, 0.0, dip.sin() * 480.0];
    assert!((dip_deg(a, m).unwrap() - 66.0).abs() < 1e-12);
    assert_eq!(dip_deg([0.0; 3], m), None);
    assert_eq!(DipStats::from_pairs(std::iter::empty()), None);
}

// ---- helpers the CLI does not need: the check by mean dip alone, dips of sample pairs ----

/// True heading from a magnetic heading and a declination (east positive), in [0, 360).
fn true_heading_deg(magnetic_deg: f64, declination_deg: f64) -> f64 {
    let h = (magnetic_deg + declination_deg).rem_euclid(360.0);
    // rem_euclid can round up to exactly 360 for tiny negative inputs.
    if h >= 360.0 {
        0.0
    } else {
        h
    }
}

/// The dip one sample pair shows: `asin(a·m / |a||m|)` in degrees, `a` gravity-positive and
/// `m` the calibrated field, both in body axes. `None` for a zero or non-finite vector.
fn dip_deg(accel: [f64; 3], mag: [f64; 3]) -> Option<f64> {
    let dot = accel[0] * mag[0] + accel[1] * mag[1] + accel[2] * mag[2];
    let norm = |v: [f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    let n = norm(accel) * norm(mag);
    (n > 0.0 && n.is_finite()).then(|| (dot / n).clamp(-1.0, 1.0).asin().to_degrees())
}

/// Mean and spread of the dip over sample pairs.
#[derive(Debug, Clone, Copy, PartialEq)]
struct DipStats {
    /// Mean dip, degrees.
    mean_deg: f64,
    /// Standard deviation of the per-sample dip, degrees.
    spread_deg: f64,
}

impl DipStats {
    /// Over `(accel, mag)` pairs (gravity-positive g, calibrated field; body axes). Pairs with a
    /// zero vector are skipped; `None` when none is left.
    fn from_pairs(pairs: impl IntoIterator<Item = ([f64; 3], [f64; 3])>) -> Option<Self> {
        let dips: Vec<f64> = pairs
            .into_iter()
            .filter_map(|(a, m)| dip_deg(a, m))
            .collect();
        if dips.is_empty() {
            return None;
        }
        let n = dips.len() as f64;
        let mean = dips.iter().sum::<f64>() / n;
        let var = dips.iter().map(|d| (d - mean) * (d - mean)).sum::<f64>() / n;
        Some(DipStats {
            mean_deg: mean,
            spread_deg: var.sqrt(),
        })
    }
}

/// `compare_fitted` with a fitted dip (degrees) and, when the sensor scale is known, a fitted
/// field strength (µT), without the dip's spread, at the default thresholds, given what the
/// verdict made of it.
fn compare(
    model: &FieldModel,
    fitted_dip_deg: f64,
    fitted_field_ut: Option<f64>,
    verdict: Judgement,
) -> Comparison {
    compare_fitted(
        model,
        &Fitted {
            dip_deg: fitted_dip_deg,
            dip_spread_deg: None,
            field_ut: fitted_field_ut,
        },
        &Thresholds::default(),
        verdict,
    )
}

/// Total intensity in mG (1 µT = 10 mG), the simulator's and the AGR datasheet's unit.
fn total_mg(model: &FieldModel) -> f64 {
    model.total_ut * 10.0
}

/// `calibrate --simulate` (the simulator's field: 48 µT, dip 66°) with a location: the verdict
/// decides with the model's field as its expected one, and the exit status, the JSON's
/// "accepted" and the comparison agree.
fn simulated(dir: &std::path::Path, name: &str, extra: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_ecompass-cli"))
        .args(["calibrate", "--simulate", "--date", "2026-06-01", "-o"])
        .arg(dir.join(name))
        .args(extra)
        .output()
        .unwrap()
}

#[test]
fn a_session_is_judged_against_the_model_by_the_verdict() {
    let dir = std::env::temp_dir().join(format!("ecompass-location-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = |o: &std::process::Output| String::from_utf8_lossy(&o.stdout).into_owned();

    // Where the simulated field belongs: accepted, the comparison ok.
    let o = simulated(&dir, "zlin.json", &["--location", "49.2231,17.6625,250"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("  verdict: ok\n"), "{}", text(&o));
    let file = ecompass_cli::calfile::read(&dir.join("zlin.json")).unwrap();
    let quality = file.quality.unwrap();
    assert_eq!(quality.accepted, Some(true));
    assert_eq!(
        quality.model_comparison.map(|c| c.verdict),
        Some(Judgement::Ok)
    );

    // Madrid (dip 55°): refused by the verdict, with the diagnosis; the JSON says so too.
    let madrid = ["--location", "40.4168,-3.7038,650"];
    let o = simulated(&dir, "madrid.json", &madrid);
    let out = text(&o);
    assert_eq!(o.status.code(), Some(1), "{out}");
    assert!(!dir.join("madrid.json").exists());
    for needle in [
        "verdict: REFUSED\n  - the dip is 66.0° where 55.1° is expected",
        "  verdict: refused — likely cause: a magnet or steel nearby",
        "verdict: REFUSED by the model comparison: the calibration disagrees with the WMM2025 field",
        OVERRIDE_FLAG,
    ] {
        assert!(out.contains(needle), "{needle:?} in\n{out}");
    }
    let o = simulated(&dir, "madrid.json", &[&madrid[..], &["--json"]].concat());
    assert_eq!(o.status.code(), Some(1));
    let out = text(&o);
    // The JSON record, then the simulator's evaluation.
    let json: serde_json::Value =
        serde_json::Deserializer::from_str(&out[out.find('{').unwrap()..])
            .into_iter()
            .next()
            .unwrap()
            .unwrap();
    assert_eq!(json["accepted"], false, "{json}");
    assert_eq!(json["model_comparison"]["verdict"], "refused", "{json}");
    assert_eq!(
        json["model_comparison"]["cause"], "magnet_or_steel",
        "{json}"
    );

    // --accept-field-mismatch: a limitation, written.
    let o = simulated(
        &dir,
        "kept.json",
        &[&madrid[..], &["--accept-field-mismatch"]].concat(),
    );
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("limitation: the dip is 66.0° where 55.1° is expected"),
        "{}",
        text(&o)
    );
    let quality = ecompass_cli::calfile::read(&dir.join("kept.json"))
        .unwrap()
        .quality
        .unwrap();
    assert_eq!(quality.accepted, Some(true));
    assert_eq!(
        quality.model_comparison.map(|c| c.verdict),
        Some(Judgement::Limitation)
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
