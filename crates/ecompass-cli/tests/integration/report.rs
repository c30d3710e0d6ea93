//! The `report` picture: what it contains, its geometry, and its errors.

use ecompass_cli::calfile::{self, CalibrationFile};
use ecompass_cli::report::{
    ellipse_outline, render_report, render_svg, Plane, DEFAULT_NAME, MAX_POINTS, PANELS,
};
use ecompass_cli::samples::{read_samples, write_samples, ReadOptions, Recording, Row, Scales};
use ecompass_core::{AccelCalibration, AxisMap, MagCalibration, Vector3};
use ecompass_sim::{Sample, Scenario};
use std::path::{Path, PathBuf};

/// µT per mG: the simulator's field unit is mG, the calibration file's µT.
const UT_PER_MG: f64 = 0.1;

/// The simulator's true calibration as a file, the magnetometer scaled to µT.
fn truth_file(data: &ecompass_sim::ScenarioData) -> CalibrationFile {
    let t = &data.truth;
    let mut file = CalibrationFile::new(
        AccelCalibration::new(t.accel_matrix, t.accel_offset),
        MagCalibration::new(
            t.mag_matrix.map(|row| row.map(|v| v * UT_PER_MG)),
            t.mag_offset,
        ),
    );
    file.field = Some(t.field * UT_PER_MG);
    file.field_unit = Some("uT".into());
    file.dip_deg = Some(t.dip_deg);
    file.sensor = Some("simulated LSM303AGR".into());
    file
}

fn recording(samples: &[Sample]) -> Recording {
    let rows = samples
        .iter()
        .enumerate()
        .map(|(k, s)| Row {
            line: k as u64 + 2,
            t: Some(s.t),
            accel: s.accel.map(f64::from),
            mag: Some(s.mag.map(f64::from)),
            position: s.position,
            run: None,
        })
        .collect();
    Recording {
        rows,
        scales: Scales {
            accel_to_g: None,
            mag_to_ut: None,
        },
        skipped: Vec::new(),
    }
}

fn identity() -> (AxisMap, AxisMap) {
    (AxisMap::IDENTITY, AxisMap::IDENTITY)
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ecompass-report-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn files_in(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

#[test]
fn writes_a_report_with_every_panel() {
    let data = Scenario::clean(3).generate();
    let mut file = truth_file(&data);
    file.quality = serde_json::from_value(serde_json::json!({
        "field_rms_percent": 0.41,
        "mag_model": "full",
        "refusals": [],
    }))
    .unwrap();
    let mag = recording(&data.dance);
    let accel = recording(&data.positions);
    let dir = temp_dir("full");
    let path = dir.join("report.svg");
    let summary = render_report(&file, &mag, Some(&accel), identity(), &path).unwrap();
    assert_eq!(summary.path.as_deref(), Some(path.as_path()));
    let svg = std::fs::read_to_string(&path).unwrap();
    assert_eq!(svg.len(), summary.bytes);
    assert!(svg.trim_start().starts_with("<svg"), "{}", &svg[..80]);
    assert!(svg.trim_end().ends_with("</svg>"));
    assert_eq!(svg.matches("<svg").count(), 1);
    assert!(svg.len() < 1_000_000, "{} bytes", svg.len());
    // Every panel has its title in the picture.
    assert_eq!(summary.panels.len(), PANELS);
    for title in &summary.panels {
        assert!(svg.contains(title.as_str()), "no panel {title:?}");
    }
    // Three ellipse outlines, three circles, two |M| series, legend samples of lines.
    assert!(svg.matches("<polyline").count() >= 8);
    // Points: the subsample in six projections and on the coverage map.
    assert!(svg.matches("<circle").count() >= 7 * summary.plotted);
    // The quality numbers: the file's reference and its report.
    assert!(svg.contains("field 48"), "field missing");
    assert!(svg.contains(&format!("dip {:.2}°", data.truth.dip_deg)));
    assert!(svg.contains("field_rms_percent: 0.4100"));
    assert!(svg.contains("mag_model: full"));
    assert!(svg.contains("refusals: none"));
    // The truth calibrates the data to a sphere; the raw data are far from one.
    assert!(summary.field_from_file);
    assert!(summary.calibrated_rms < 0.01, "{}", summary.calibrated_rms);
    assert!(summary.raw_spread > 5.0 * summary.calibrated_rms);
    assert!(summary.coverage_cells >= 60, "{}", summary.coverage_cells);
    assert!(summary.plotted <= MAX_POINTS && summary.plotted * 2 > MAX_POINTS);
    assert_eq!(summary.mag_samples, data.dance.len());
    // Six labelled positions, each with a residual of the order of the noise.
    let accel = summary.accel.as_ref().unwrap();
    assert_eq!(accel.len(), 6);
    for r in accel {
        assert!(r.samples >= 50, "{r:?}");
        assert!(
            r.rms_mg < 10.0 && r.mean_mg.iter().all(|v| v.abs() < 3.0),
            "{r:?}"
        );
    }
    let text = summary.to_string();
    assert!(
        text.starts_with("wrote ") && text.contains("6 positions"),
        "{text}"
    );
    // Only the report is left in the folder: no temporary file.
    assert_eq!(files_in(&dir), ["report.svg"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `|P·(R − P0)|` of a raw reading.
fn calibrated_norm(mag: &MagCalibration<f64>, raw: &Vector3<f64>) -> f64 {
    mag.apply(raw).norm()
}

#[test]
fn ellipse_outline_is_the_silhouette_of_the_field_ellipsoid() {
    let data = Scenario::harsh(5).generate();
    let skewed = MagCalibration::new(
        [[1.3, 0.4, -0.2], [0.1, 0.7, 0.3], [-0.25, 0.15, 1.1]],
        [120.0, -340.0, 55.0],
    );
    for (mag, field) in [(truth_file(&data).mag, 48.0), (skewed, 300.0)] {
        let p_inv = mag.matrix().try_inverse().unwrap();
        // Points spread over the whole ellipsoid, by mapping back a dense sphere.
        let mut surface = Vec::new();
        for i in 0..200 {
            let z = 1.0 - (2 * i + 1) as f64 / 200.0;
            for j in 0..200 {
                let phi = j as f64 * 0.031_415_926_5 + i as f64 * 0.7;
                let h = (1.0 - z * z).sqrt();
                let u = Vector3::new(h * phi.cos(), h * phi.sin(), z);
                surface.push(mag.offset() + p_inv * u * field);
            }
        }
        for plane in Plane::ALL {
            let outline = ellipse_outline(&mag, field, plane, 3600).unwrap();
            assert_eq!(outline.len(), 3600);
            // Every outline point is a raw reading that calibrates to |M| = field.
            for r in &outline {
                let norm = calibrated_norm(&mag, r);
                assert!((norm / field - 1.0).abs() < 1e-10, "{plane:?}: {norm}");
            }
            // And the outline is the projection's boundary: in every direction it reaches as
            // far as the whole ellipsoid does (support functions agree).
            let scale = outline
                .iter()
                .map(|r| (r - mag.offset()).norm())
                .fold(0.0, f64::max);
            for k in 0..72 {
                let a = k as f64 * 5f64.to_radians();
                let support = |points: &[Vector3<f64>]| {
                    points
                        .iter()
                        .map(|r| {
                            let (x, y) = plane.project(r);
                            x * a.cos() + y * a.sin()
                        })
                        .fold(f64::NEG_INFINITY, f64::max)
                };
                let (of_outline, of_surface) = (support(&outline), support(&surface));
                assert!(
                    of_outline >= of_surface - 1e-5 * scale,
                    "{plane:?} {k}: the ellipsoid reaches beyond the outline"
                );
                assert!(
                    of_outline - of_surface < 5e-3 * scale,
                    "{plane:?} {k}: {of_outline} vs {of_surface}"
                );
            }
        }
    }
    // Unusable inputs give no outline.
    let singular = MagCalibration::new(
        [[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 0.0, 1.0]],
        [0.0; 3],
    );
    assert!(ellipse_outline(&singular, 1.0, Plane::Xy, 10).is_none());
    assert!(ellipse_outline(&MagCalibration::identity(), 0.0, Plane::Xy, 10).is_none());
    assert!(ellipse_outline(&MagCalibration::identity(), f64::NAN, Plane::Xz, 10).is_none());
}

#[test]
fn the_raw_readings_fill_the_outline() {
    // With the true calibration, the projected raw readings come close to the outline (where
    // the rotation covered that side) but stay
    // inside it (up to noise): the picture shows the fit hugging the data.
    let data = Scenario::clean(8).generate();
    let file = truth_file(&data);
    let field = file.field.unwrap();
    let mag = recording(&data.dance);
    for plane in Plane::ALL {
        let outline = ellipse_outline(&file.mag, field, plane, 720).unwrap();
        let centre = plane.project(&file.mag.offset());
        let support = |points: &mut dyn Iterator<Item = (f64, f64)>, a: f64| {
            points
                .map(|(x, y)| (x - centre.0) * a.cos() + (y - centre.1) * a.sin())
                .fold(f64::NEG_INFINITY, f64::max)
        };
        for k in 0..8 {
            let a = k as f64 * 45f64.to_radians();
            let edge = support(&mut outline.iter().map(|r| plane.project(r)), a);
            let reach = support(
                &mut mag
                    .rows
                    .iter()
                    .map(|r| plane.project(&Vector3::from(r.mag.unwrap()))),
                a,
            );
            assert!(
                reach < 1.02 * edge && reach > 0.85 * edge,
                "{plane:?} {k}: {reach} vs {edge}"
            );
        }
    }
}

#[test]
fn axis_maps_are_applied_before_the_calibration() {
    let data = Scenario::clean(4).generate();
    let file = truth_file(&data);
    let body = recording(&data.dance);
    let body_accel = recording(&data.positions);
    // The same readings as a chip with swapped x and y and z up would give them.
    let mag_map: AxisMap = "+y+x-z".parse().unwrap();
    let accel_map = AxisMap::parse_mirrored("-y-x+z").unwrap();
    let to_chip = |r: &Recording, map: AxisMap, accel: bool| {
        let mut out = r.clone();
        for row in &mut out.rows {
            // These maps are their own inverses.
            if accel {
                row.accel = map.apply_array(&row.accel);
            } else {
                row.mag = row.mag.map(|m| map.apply_array(&m));
            }
        }
        out
    };
    let chip = to_chip(&to_chip(&body, mag_map, false), accel_map, true);
    let chip_accel = to_chip(&body_accel, accel_map, true);
    let (_, expected) = render_svg(&file, &body, Some(&body_accel), identity()).unwrap();
    let (_, mapped) = render_svg(&file, &chip, Some(&chip_accel), (accel_map, mag_map)).unwrap();
    assert!((mapped.calibrated_rms - expected.calibrated_rms).abs() < 1e-12);
    assert_eq!(mapped.coverage_cells, expected.coverage_cells);
    assert_eq!(mapped.accel, expected.accel);
    // Without the maps, the data do not fit the calibration.
    let (_, unmapped) = render_svg(&file, &chip, Some(&chip_accel), identity()).unwrap();
    assert!(unmapped.calibrated_rms > 10.0 * expected.calibrated_rms);
}

#[test]
fn the_accelerometer_panel_explains_what_is_missing() {
    let data = Scenario::clean(2).generate();
    let file = truth_file(&data);
    let mag = recording(&data.dance);
    let (svg, summary) = render_svg(&file, &mag, None, identity()).unwrap();
    assert!(summary.accel.is_none());
    assert!(svg.contains("no accelerometer file given (--accel)"));
    assert_eq!(summary.panels.len(), PANELS);
    let mut unlabelled = recording(&data.positions);
    for row in &mut unlabelled.rows {
        row.position = None;
    }
    let (svg, summary) = render_svg(&file, &mag, Some(&unlabelled), identity()).unwrap();
    assert_eq!(summary.accel, Some(Vec::new()));
    assert!(svg.contains("no position labels"));
    // Without a field in the file, the circle is the mean calibrated |M|.
    let mut no_field = file.clone();
    no_field.field = None;
    let (svg, summary) = render_svg(&no_field, &mag, None, identity()).unwrap();
    assert!(!summary.field_from_file);
    assert!((summary.field / data.truth.field / UT_PER_MG - 1.0).abs() < 0.01);
    assert!(svg.contains("(mean |M|; none in the file)"));
    assert!(svg.contains("(no quality report in the file)"));
}

#[test]
fn large_recordings_are_subsampled() {
    let data = Scenario::clean(6).generate();
    let file = truth_file(&data);
    let mut samples = data.dance.clone();
    while samples.len() < 20_000 {
        samples.extend_from_slice(&data.dance);
    }
    let mag = recording(&samples);
    let (svg, summary) = render_svg(&file, &mag, None, identity()).unwrap();
    assert_eq!(summary.mag_samples, samples.len());
    assert!(summary.plotted <= MAX_POINTS);
    assert!(svg.len() < 1_000_000, "{} bytes", svg.len());
}

#[test]
fn a_folder_gets_the_default_name() {
    let data = Scenario::clean(1).generate();
    let dir = temp_dir("folder");
    let summary = render_report(
        &truth_file(&data),
        &recording(&data.dance),
        None,
        identity(),
        &dir,
    )
    .unwrap();
    assert_eq!(summary.path, Some(dir.join(DEFAULT_NAME)));
    assert_eq!(files_in(&dir), [DEFAULT_NAME]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn errors_are_clear_and_leave_no_file() {
    let data = Scenario::clean(7).generate();
    let file = truth_file(&data);
    let mag = recording(&data.dance);
    let dir = temp_dir("errors");
    let path = dir.join("report.svg");
    std::fs::write(&path, "old report").unwrap();
    let fails =
        |file: &CalibrationFile, mag: &Recording, accel: Option<&Recording>, path: &Path| {
            let e = render_report(file, mag, accel, identity(), path).unwrap_err();
            assert_eq!(
                std::fs::read_to_string(dir.join("report.svg")).unwrap(),
                "old report"
            );
            assert_eq!(files_in(&dir), ["report.svg"], "{e}");
            e.to_string()
        };
    let empty = Recording {
        rows: Vec::new(),
        ..mag.clone()
    };
    let e = fails(&file, &empty, None, &path);
    assert!(e.contains("magnetometer recording has no rows"), "{e}");
    let e = fails(&file, &mag, Some(&empty), &path);
    assert!(e.contains("accelerometer recording has no rows"), "{e}");
    let mut no_mag = mag.clone();
    no_mag.rows[5].mag = None;
    let e = fails(&file, &no_mag, None, &path);
    assert!(
        e.contains("line 7") && e.contains("no magnetometer values"),
        "{e}"
    );
    let mut singular = file.clone();
    singular.mag.matrix = [[0.0; 3]; 3];
    let e = fails(&singular, &mag, None, &path);
    assert!(e.contains("singular"), "{e}");
    let e = fails(&file, &mag, None, &dir.join("report.png"));
    assert!(
        e.contains("does not end in .svg") && e.contains("rsvg-convert"),
        "{e}"
    );
    let e = fails(&file, &mag, None, &dir.join("no/such/folder/report.svg"));
    assert!(
        e.contains("cannot write") && e.contains("folder does not exist"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Regenerates `docs/report.svg` from simulated data (the clean scenario, seed 1), through
/// sample CSV files read with the sensor's scales (accelerometer 0.001 g and magnetometer
/// 0.15 µT per count), as `ecompass-cli fit --accel-scale 0.001 --mag-scale 0.15` reads them:
///
/// ```text
/// ECOMPASS_REPORT_CSV=DIR cargo test -p ecompass-cli --test integration -- --ignored report::docs_picture
/// ```
/// writes `DIR/positions.csv` and `DIR/rotation.csv` (without the variable: a temporary
/// folder) and draws the simulator's true calibration. With `ECOMPASS_REPORT_CALIBRATION=FILE`
/// it draws that calibration instead, e.g. the output of `ecompass-cli fit` on those files.
/// Then `rsvg-convert docs/report.svg -o docs/report.png`.
#[test]
#[ignore = "writes docs/report.svg"]
fn docs_picture() {
    let scenario = Scenario::clean(1);
    let data = scenario.generate();
    let (accel_scale, mag_scale) = (
        scenario.params.accel.lsb_g,
        scenario.params.mag.lsb * UT_PER_MG,
    );
    let dir = match std::env::var_os("ECOMPASS_REPORT_CSV") {
        Some(dir) => PathBuf::from(dir),
        None => temp_dir("docs"),
    };
    let options = ReadOptions {
        accel_scale: Some(accel_scale),
        mag_scale: Some(mag_scale),
        require_mag: true,
        skip_bad_rows: false,
    };
    let read = |name: &str, samples: &[Sample]| {
        let path = dir.join(name);
        let out = std::fs::File::create(&path).unwrap();
        write_samples(out, &recording(samples).rows).unwrap();
        read_samples(&path, &options).unwrap()
    };
    let accel = read("positions.csv", &data.positions);
    let mag = read("rotation.csv", &data.dance);
    let file = match std::env::var_os("ECOMPASS_REPORT_CALIBRATION") {
        Some(path) => calfile::read(Path::new(&path)).unwrap(),
        None => {
            // The truth for scaled readings: A = (P/s)·R + P0, M = (P/s)·(R − s·P0).
            let mut file = truth_file(&data);
            file.accel.matrix = file.accel.matrix.map(|row| row.map(|v| v / accel_scale));
            file.mag.matrix = file.mag.matrix.map(|row| row.map(|v| v / mag_scale));
            file.mag.offset = file.mag.offset.map(|v| v * mag_scale);
            file
        }
    };
    let docs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs");
    std::fs::create_dir_all(&docs).unwrap();
    let summary = render_report(
        &file,
        &mag,
        Some(&accel),
        identity(),
        &docs.join("report.svg"),
    )
    .unwrap();
    println!("{summary}");
}
