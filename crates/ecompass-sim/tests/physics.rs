//! Tests of the simulator against independent closed forms and statistics.

use ecompass_sim::*;

const DEG: f64 = std::f64::consts::PI / 180.0;

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn mat_vec(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [dot(m[0], v), dot(m[1], v), dot(m[2], v)]
}

fn angle_between_deg(a: [f64; 3], b: [f64; 3]) -> f64 {
    (dot(a, b) / (norm(a) * norm(b))).clamp(-1.0, 1.0).acos() / DEG
}

/// The aerospace direction-cosine matrix written out term by term (independent of the crate).
fn closed_form_dcm(g: f64, p: f64, h: f64) -> [[f64; 3]; 3] {
    let (sg, cg, sp, cp, sh, ch) = (g.sin(), g.cos(), p.sin(), p.cos(), h.sin(), h.cos());
    [
        [cp * ch, cp * sh, -sp],
        [sg * sp * ch - cg * sh, sg * sp * sh + cg * ch, sg * cp],
        [cg * sp * ch + sg * sh, cg * sp * sh - sg * ch, cg * cp],
    ]
}

/// Heading by the README's de-rotation (seed eq. 13/18), degrees in [0, 360).
fn heading_deg(a: [f64; 3], m: [f64; 3]) -> (f64, f64, f64) {
    let roll = a[1].atan2(a[2]);
    let pitch = (-a[0]).atan2(a[1] * roll.sin() + a[2] * roll.cos());
    let xh = m[0] * pitch.cos() + (m[1] * roll.sin() + m[2] * roll.cos()) * pitch.sin();
    let yh = m[1] * roll.cos() - m[2] * roll.sin();
    let h = (-yh).atan2(xh) / DEG;
    (roll / DEG, pitch / DEG, h.rem_euclid(360.0))
}

/// Worst-case effect of ±0.5 count on each raw component through matrix `p`.
fn half_lsb_bound(p: &[[f64; 3]; 3]) -> f64 {
    p.iter()
        .map(|r| 0.5 * r.iter().map(|x| x.abs()).sum::<f64>())
        .fold(0.0, f64::max)
        + 1e-9
}

fn noiseless(mut p: SensorParams) -> SensorParams {
    p.accel.noise_g = 0.0;
    p.mag.noise = 0.0;
    p.spike_fraction = 0.0;
    p
}

#[test]
fn rotation_conventions_match_closed_forms() {
    let mut sim = Simulator::new(SensorParams::ideal(), 11);
    let truth = sim.truth();
    let b = 480.0;
    let dip = 66.0 * DEG;
    let b_ned = [b * dip.cos(), 0.0, b * dip.sin()];
    let (ta, tm) = (
        half_lsb_bound(&truth.accel_matrix),
        half_lsb_bound(&truth.mag_matrix),
    );
    let mut rng = Rng::new(99);
    for k in 0..300 {
        let g = rng.uniform_range(-180.0, 180.0) * DEG;
        let p = rng.uniform_range(-85.0, 85.0) * DEG;
        let h = rng.uniform_range(0.0, 360.0) * DEG;
        // The public dcm and TruePose agree with the written-out matrix.
        let c = closed_form_dcm(g, p, h);
        let c2 = dcm(g, p, h);
        for i in 0..3 {
            for j in 0..3 {
                assert!((c[i][j] - c2[i][j]).abs() < 1e-12);
            }
        }
        let (raw_a, raw_m) = sim.reading((g, p, h), [0.0; 3]);
        let a = truth.accel(raw_a);
        let m = truth.mag(raw_m);
        // A = (−sin ρ, cos ρ sin γ, cos ρ cos γ).
        let a_closed = [-p.sin(), p.cos() * g.sin(), p.cos() * g.cos()];
        let m_closed = mat_vec(&c, b_ned);
        for i in 0..3 {
            assert!(
                (a[i] - a_closed[i]).abs() <= ta,
                "k={k} A {a:?} vs {a_closed:?}"
            );
            assert!(
                (m[i] - m_closed[i]).abs() <= tm,
                "k={k} M {m:?} vs {m_closed:?}"
            );
        }
        // And the heading formula of docs/DESIGN.md (Frames and signs) recovers the attitude
        // (quantisation-limited).
        let (rr, pp, hh) = heading_deg(a_closed, m_closed);
        assert!(angle_diff_deg(rr, g / DEG).abs() < 1e-6);
        assert!((pp - p / DEG).abs() < 1e-6);
        assert!(angle_diff_deg(hh, h / DEG).abs() < 1e-6);
        let (_, _, hq) = heading_deg(a, m);
        assert!(
            angle_diff_deg(hq, h / DEG).abs() < 0.5,
            "{hq} vs {}",
            h / DEG
        );
    }
    // Spot checks with numbers written by hand.
    let (a, m) = sim.reading((0.0, 0.0, 90.0 * DEG), [0.0; 3]);
    // Facing east: north is on the left (−y); gravity along +z.
    assert_eq!(a, [0, 0, 1000]);
    let m = truth.mag(m);
    assert!((m[0]).abs() < 1.0 && (m[1] + b * dip.cos()).abs() < 1.0);
    assert!((m[2] - b * dip.sin()).abs() < 1.0);
    // Nose up 30°: Ax = −sin 30° = −0.5 g.
    let (a, _) = sim.reading((0.0, 30.0 * DEG, 0.0), [0.0; 3]);
    assert_eq!(a, [-500, 0, 866]);
    // Right side down 90°: +y reads +1 g.
    let (a, _) = sim.reading((90.0 * DEG, 0.0, 0.0), [0.0; 3]);
    assert_eq!(a, [0, 1000, 0]);
    // Linear acceleration: accelerating north at 0.1 g, level: gravity-positive reading is
    // C·(g_down − a_lin) = (−0.1, 0, 1).
    let (a, _) = sim.reading((0.0, 0.0, 0.0), [0.1, 0.0, 0.0]);
    assert_eq!(a, [-100, 0, 1000]);
    // Free fall reads zero.
    let (a, _) = sim.reading((0.3, 0.2, 0.1), [0.0, 0.0, 1.0]);
    assert_eq!(a, [0, 0, 0]);
}

#[test]
fn true_pose_round_trip() {
    let p = TruePose::new(20.0, -10.0, 300.0);
    let q = TruePose::from_dcm(&p.dcm());
    assert!((q.roll_deg - 20.0).abs() < 1e-9);
    assert!((q.pitch_deg + 10.0).abs() < 1e-9);
    assert!((q.heading_deg - 300.0).abs() < 1e-9);
    let gb = gravity_body(&p);
    let expect = [
        -(-10.0f64 * DEG).sin(),
        (-10.0f64 * DEG).cos() * (20.0f64 * DEG).sin(),
        (-10.0f64 * DEG).cos() * (20.0f64 * DEG).cos(),
    ];
    assert!(norm(sub(gb, expect)) < 1e-12);
}

#[test]
fn six_positions_follow_table_1() {
    let table: [[f64; 3]; 6] = [
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -1.0],
        [0.0, 1.0, 0.0],
        [0.0, -1.0, 0.0],
        [1.0, 0.0, 0.0],
        [-1.0, 0.0, 0.0],
    ];
    let mut rng = Rng::new(4);
    let params = SensorParams::lsm303agr_like(&mut rng);
    let mut sim = Simulator::new(params, 4);
    let truth = sim.truth();
    let opts = PositionOptions {
        transition_s: 1.0,
        ..PositionOptions::default()
    };
    let s = sim.six_positions(&opts);
    assert_eq!(s.len(), 6 * 100 + 5 * 50);
    for (k, expect) in table.iter().enumerate() {
        let pos: Vec<&Sample> = s
            .iter()
            .filter(|x| x.position == Some(k as u8 + 1))
            .collect();
        assert_eq!(pos.len(), 100);
        assert!(pos.iter().all(|x| x.still));
        let mut mean = [0.0; 3];
        for x in &pos {
            let a = truth.accel(x.accel);
            for i in 0..3 {
                mean[i] += a[i] / pos.len() as f64;
            }
        }
        // Noise 2.5 mg / sqrt(100) plus quantisation: well under 2 mg.
        assert!(
            norm(sub(mean, *expect)) < 0.002,
            "position {} {mean:?}",
            k + 1
        );
    }
    let moving: Vec<&Sample> = s.iter().filter(|x| x.position.is_none()).collect();
    assert_eq!(moving.len(), 250);
    assert!(moving.iter().all(|x| !x.still));
    // Time stamps are contiguous at 50 Hz.
    for w in s.windows(2) {
        assert!((w[1].t - w[0].t - 0.02).abs() < 1e-9);
    }
}

#[test]
fn placement_error_tilts_by_at_most_its_magnitude() {
    let mut sim = Simulator::new(noiseless(SensorParams::ideal()), 8);
    let truth = sim.truth();
    let table: [[f64; 3]; 6] = [
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -1.0],
        [0.0, 1.0, 0.0],
        [0.0, -1.0, 0.0],
        [1.0, 0.0, 0.0],
        [-1.0, 0.0, 0.0],
    ];
    let mut max_tilt: f64 = 0.0;
    for _ in 0..5 {
        let s = sim.six_positions(&PositionOptions {
            placement_error_deg: 2.5,
            samples_per_position: 5,
            ..PositionOptions::default()
        });
        for (k, expect) in table.iter().enumerate() {
            let x = s.iter().find(|x| x.position == Some(k as u8 + 1)).unwrap();
            let tilt = angle_between_deg(truth.accel(x.accel), *expect);
            assert!(tilt <= 2.5 + 0.06, "tilt {tilt}");
            max_tilt = max_tilt.max(tilt);
        }
    }
    assert!(max_tilt > 1.5, "placement error had no effect: {max_tilt}");
}

#[test]
fn truth_inverts_the_physical_model() {
    for (name, params) in [
        ("agr", SensorParams::lsm303agr_like(&mut Rng::new(21))),
        ("harsh", SensorParams::harsh(&mut Rng::new(22))),
    ] {
        let params = noiseless(params);
        let field = v_ned(&params.field);
        let mut sim = Simulator::new(params, 3);
        let truth = sim.truth();
        let (ta, tm) = (
            half_lsb_bound(&truth.accel_matrix),
            half_lsb_bound(&truth.mag_matrix),
        );
        let mut rng = Rng::new(5);
        for _ in 0..300 {
            let pose = TruePose::new(
                rng.uniform_range(-180.0, 180.0),
                rng.uniform_range(-89.0, 89.0),
                rng.uniform_range(0.0, 360.0),
            );
            let c = pose.dcm();
            let lin = [
                rng.uniform_range(-0.2, 0.2),
                rng.uniform_range(-0.2, 0.2),
                rng.uniform_range(-0.2, 0.2),
            ];
            let (ra, rm, spiked) = sim.reading_dcm(&c, lin, [0.0; 3]);
            assert!(!spiked);
            let a_true = mat_vec(&c, [-lin[0], -lin[1], 1.0 - lin[2]]);
            let m_true = mat_vec(&c, field);
            let (a, m) = (truth.accel(ra), truth.mag(rm));
            for i in 0..3 {
                assert!((a[i] - a_true[i]).abs() <= ta, "{name} A {a:?} {a_true:?}");
                assert!((m[i] - m_true[i]).abs() <= tm, "{name} M {m:?} {m_true:?}");
            }
        }
        // Sanity: the device is really distorted, so the test can fail.
        let raw_scale = truth.accel_matrix[0][0] / 0.001;
        assert!((raw_scale - 1.0).abs() > 1e-4 || truth.accel_offset[0].abs() > 1e-4);
        assert!(norm(truth.mag_offset) > 50.0);
    }
}

fn v_ned(f: &EarthField) -> [f64; 3] {
    f.ned()
}

#[test]
fn same_seed_same_data_different_seed_different_data() {
    let a = Scenario::clean(5).generate();
    let b = Scenario::clean(5).generate();
    assert_eq!(a, b);
    let c = Scenario::clean(6).generate();
    assert_ne!(a.dance, c.dance);
    assert_ne!(a.truth, c.truth);
    let h1 = Scenario::harsh(5).generate();
    let h2 = Scenario::harsh(5).generate();
    assert_eq!(h1, h2);
    // Clean and placement share the device for a seed, but not the position data.
    let p = Scenario::placement(5).generate();
    assert_eq!(p.truth, a.truth);
    assert_ne!(p.positions, a.positions);
    // The trajectory does not depend on the sensor parameters (separate random streams).
    let mut s1 = Simulator::new(SensorParams::ideal(), 77);
    let mut s2 = Simulator::new(SensorParams::harsh(&mut Rng::new(1)), 77);
    let d1 = s1.rotation_dance(&DanceOptions {
        duration_s: 5.0,
        ..DanceOptions::default()
    });
    let d2 = s2.rotation_dance(&DanceOptions {
        duration_s: 5.0,
        ..DanceOptions::default()
    });
    assert!(d1.iter().zip(&d2).all(|(x, y)| x.pose == y.pose));
}

/// FNV-1a over all counts of a generated scenario.
fn fingerprint(d: &ScenarioData) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |x: i16| {
        for b in x.to_le_bytes() {
            h ^= b as u64;
            h = h.wrapping_mul(0x0000_0100_0000_01B3);
        }
    };
    let all = d
        .positions
        .iter()
        .chain(&d.dance)
        .chain(d.test_poses.iter().flat_map(|p| &p.samples));
    for s in all {
        s.accel.into_iter().chain(s.mag).for_each(&mut eat);
    }
    h
}

#[test]
fn golden_fingerprint() {
    // Pins the generated data across platforms and dependency versions. If the simulator is
    // changed on purpose, update the value (and say so in the commit message).
    let d = Scenario::clean(2024).generate();
    assert_eq!(
        fingerprint(&d),
        GOLDEN,
        "clean(2024) data changed: {:#x}",
        fingerprint(&d)
    );
}

const GOLDEN: u64 = 0x7703_06a6_a43b_492a;

fn gravity_dirs(truth: &TrueCalibration, s: &[Sample]) -> Vec<[f64; 3]> {
    s.iter().map(|x| truth.accel(x.accel)).collect()
}

#[test]
fn dance_coverage_full_and_partial() {
    let params = SensorParams::lsm303agr_like(&mut Rng::new(1));
    for seed in 0..4 {
        let mut sim = Simulator::new(params.clone(), seed);
        let truth = sim.truth();
        let full = sim.rotation_dance(&DanceOptions::default());
        assert_eq!(full.len(), 3000);
        let f = coverage_fraction(&gravity_dirs(&truth, &full), 6, 8);
        assert!(f >= 0.9, "seed {seed}: full coverage only {f}");

        let partial = sim.rotation_dance(&DanceOptions {
            coverage: Coverage::RollPitchLimit {
                max_roll_deg: 60.0,
                max_pitch_deg: 60.0,
            },
            ..DanceOptions::default()
        });
        let dirs = gravity_dirs(&truth, &partial);
        let f = coverage_fraction(&dirs, 6, 8);
        // z ≥ cos 60°·cos 60° = 0.25: only the top 2.4 of 6 bands are reachable.
        assert!(
            (0.25..=0.42).contains(&f),
            "seed {seed}: partial coverage {f}"
        );
        for x in &partial {
            assert!(x.pose.roll_deg.abs() <= 60.5 && x.pose.pitch_deg.abs() <= 60.5);
        }

        let hemi = sim.rotation_dance(&DanceOptions {
            coverage: Coverage::MaxTilt { max_tilt_deg: 90.0 },
            ..DanceOptions::default()
        });
        // Never turned over: the true tilt stays ≤ 90° (cos tilt = C[2][2] ≥ 0), up to tremor.
        assert!(hemi.iter().all(|x| x.pose.dcm()[2][2] >= -0.01));
        let dirs = gravity_dirs(&truth, &hemi);
        let f = coverage_fraction(&dirs, 6, 8);
        assert!(
            (0.33..=0.5).contains(&f),
            "seed {seed}: hemisphere coverage {f}"
        );
    }
}

#[test]
fn dance_has_pauses_and_hand_motion_of_the_configured_size() {
    let params = noiseless(SensorParams::lsm303agr_like(&mut Rng::new(2)));
    let mut sim = Simulator::new(params, 12);
    let truth = sim.truth();
    let opts = DanceOptions {
        duration_s: 120.0,
        ..DanceOptions::default()
    };
    let d = sim.rotation_dance(&opts);
    let still = d.iter().filter(|x| x.still).count() as f64 / d.len() as f64;
    assert!((0.18..0.32).contains(&still), "still fraction {still}");
    let dev = |f: &dyn Fn(&Sample) -> bool| {
        let v: Vec<f64> = d
            .iter()
            .filter(|x| f(x))
            .map(|x| norm(truth.accel(x.accel)) - 1.0)
            .collect();
        rms(&v)
    };
    // Fully moving samples (envelope 1) are most of the non-still ones.
    let moving = dev(&|x: &Sample| !x.still);
    assert!(
        (0.02..0.04).contains(&moving),
        "moving |A| RMS deviation {moving}"
    );
    let still_dev = dev(&|x: &Sample| x.still);
    assert!(still_dev < 0.004, "still |A| RMS deviation {still_dev}");
    // The device actually turns while moving and not while still.
    let turn =
        |a: &Sample, b: &Sample| angle_between_deg(truth.accel(a.accel), truth.accel(b.accel));
    let (mut tm, mut nm, mut ts, mut ns) = (0.0, 0, 0.0, 0);
    for w in d.windows(2) {
        if w[0].still && w[1].still {
            ts += turn(&w[0], &w[1]);
            ns += 1;
        } else if !w[0].still && !w[1].still {
            tm += turn(&w[0], &w[1]);
            nm += 1;
        }
    }
    let (rate_moving, rate_still) = (tm / nm as f64 * 50.0, ts / ns as f64 * 50.0);
    assert!(rate_moving > 20.0, "moving turn rate {rate_moving} deg/s");
    assert!(rate_still < 5.0, "still turn rate {rate_still} deg/s");
}

#[test]
fn noise_statistics_match_sigma() {
    let mut p = SensorParams::ideal();
    p.accel.noise_g = 0.0025;
    p.mag.noise = 3.0;
    let mut sim = Simulator::new(p, 31);
    let shots = sim.static_poses(
        &[TruePose::new(10.0, 20.0, 30.0)],
        &ShotOptions {
            samples: 4000,
            ..ShotOptions::default()
        },
    );
    let s = &shots[0].samples;
    for axis in 0..3 {
        let std = |f: &dyn Fn(&Sample) -> f64| {
            let m = s.iter().map(f).sum::<f64>() / s.len() as f64;
            (s.iter().map(|x| (f(x) - m).powi(2)).sum::<f64>() / (s.len() - 1) as f64).sqrt()
        };
        let sa = std(&|x: &Sample| x.accel[axis] as f64);
        let sm = std(&|x: &Sample| x.mag[axis] as f64);
        // Expected: σ/lsb combined with uniform quantisation noise of 1/12 LSB².
        let ea = (2.5f64.powi(2) + 1.0 / 12.0).sqrt();
        let em = ((3.0f64 / 1.5).powi(2) + 1.0 / 12.0).sqrt();
        assert!(
            (sa / ea - 1.0).abs() < 0.06,
            "accel axis {axis}: {sa} vs {ea}"
        );
        assert!(
            (sm / em - 1.0).abs() < 0.06,
            "mag axis {axis}: {sm} vs {em}"
        );
    }
}

#[test]
fn spikes_occur_at_the_configured_fraction_and_size() {
    let mut p = SensorParams::harsh(&mut Rng::new(3));
    p.mag.noise = 0.0;
    let field = p.field.ned();
    let strength = p.field.strength;
    let mut sim = Simulator::new(p, 41);
    let truth = sim.truth();
    let shots = sim.level_turn(
        10,
        0.0,
        &ShotOptions {
            samples: 1000,
            ..ShotOptions::default()
        },
    );
    let (mut n, mut spiked) = (0usize, 0usize);
    for shot in &shots {
        let c = shot.truth.dcm();
        let m_true = mat_vec(&c, field);
        for x in &shot.samples {
            n += 1;
            let err = norm(sub(truth.mag(x.mag), m_true));
            if x.mag_disturbed {
                spiked += 1;
                assert!(
                    err > 0.19 * strength && err < 1.01 * strength,
                    "spike {err}"
                );
            } else {
                assert!(err < 3.0, "clean sample error {err}");
            }
        }
    }
    let f = spiked as f64 / n as f64;
    assert!((0.015..0.025).contains(&f), "spike fraction {f}");
}

#[test]
fn magnet_event_disturbs_only_its_window() {
    let p = noiseless(SensorParams::ideal());
    let field = p.field.ned();
    let mut sim = Simulator::new(p, 5);
    let truth = sim.truth();
    let d = sim.rotation_dance(&DanceOptions {
        duration_s: 20.0,
        magnet: Some(MagnetEvent {
            start_s: 5.0,
            duration_s: 4.0,
            peak: 300.0,
            turn_rate: 0.2,
        }),
        ..DanceOptions::default()
    });
    let mut peak: f64 = 0.0;
    for x in &d {
        let err = norm(sub(truth.mag(x.mag), mat_vec(&x.pose.dcm(), field)));
        let inside = (5.0..=9.0).contains(&x.t);
        assert_eq!(x.mag_disturbed, inside, "t={}", x.t);
        if !inside {
            assert!(err < 2.0, "t={} err {err}", x.t);
        }
        peak = peak.max(err);
    }
    assert!((290.0..310.0).contains(&peak), "peak {peak}");
}

#[test]
fn test_poses_have_their_true_attitude() {
    let data = Scenario::clean(9).generate();
    let tp = &data.test_poses;
    assert_eq!(tp.len(), 36);
    let truth = &data.truth;
    let mut errs = Vec::new();
    for (i, p) in tp.iter().enumerate() {
        assert!(p.truth.roll_deg.abs() <= 35.0 && p.truth.pitch_deg.abs() <= 35.0);
        let bin = (p.truth.heading_deg / 10.0) as usize;
        assert_eq!(bin, i, "headings are stratified");
        assert_eq!(p.samples.len(), 50);
        let mut a = [0.0; 3];
        let mut m = [0.0; 3];
        for s in &p.samples {
            let (sa, sm) = (truth.accel(s.accel), truth.mag(s.mag));
            for k in 0..3 {
                a[k] += sa[k];
                m[k] += sm[k];
            }
        }
        let (r, pi, h) = heading_deg(a, m);
        assert!(angle_diff_deg(r, p.truth.roll_deg).abs() < 0.2);
        assert!((pi - p.truth.pitch_deg).abs() < 0.2);
        errs.push(angle_diff_deg(h, p.truth.heading_deg));
    }
    // The noise floor of the true calibration (a prototype measured 0.10-0.13°).
    let e = rms(&errs);
    assert!(e < 0.3, "heading RMS with the true calibration {e}");
}

#[test]
fn roll_run_and_level_turn() {
    let mut sim = Simulator::new(SensorParams::lsm303agr_like(&mut Rng::new(6)), 6);
    let truth = sim.truth();
    let run = sim.roll_run(8, 20.0, 123.0, &ShotOptions::default());
    assert_eq!(run.len(), 8);
    for (k, p) in run.iter().enumerate() {
        assert_eq!(p.truth.heading_deg, 123.0);
        assert_eq!(p.truth.pitch_deg, 20.0);
        assert!((angle_diff_deg(p.truth.roll_deg, 45.0 * k as f64)).abs() < 1e-9);
        // Body x stays on the same earth direction: first row of C is the same.
        let c = p.truth.dcm();
        let c0 = run[0].truth.dcm();
        assert!(norm(sub(c[0], c0[0])) < 1e-12);
        let a = truth.accel(p.samples[0].accel);
        assert!((a[0] + (20.0 * DEG).sin()).abs() < 0.01);
    }
    let turn = sim.level_turn(8, 10.0, &ShotOptions::default());
    for (k, p) in turn.iter().enumerate() {
        assert!((p.truth.heading_deg - (10.0 + 45.0 * k as f64)).abs() < 1e-9);
        let a = truth.accel(p.samples[0].accel);
        assert!(norm(sub(a, [0.0, 0.0, 1.0])) < 0.01);
    }
}

#[test]
fn harsh_scenario_is_harsh() {
    let s = Scenario::harsh(3);
    let d = s.generate();
    let spiked = d.dance.iter().filter(|x| x.mag_disturbed).count() as f64 / d.dance.len() as f64;
    assert!((0.01..0.03).contains(&spiked));
    assert!(d
        .dance
        .iter()
        .all(|x| x.pose.roll_deg.abs() < 60.5 && x.pose.pitch_deg.abs() < 60.5));
    // Hard iron comparable to the field; soft iron 20 %.
    let hi = norm(s.params.mag.hard_iron);
    assert!((300.0..700.0).contains(&hi));
    let si = &s.params.mag.soft_iron;
    let dev = (0..3)
        .flat_map(|i| (0..3).map(move |j| (i, j)))
        .map(|(i, j)| (si[i][j] - if i == j { 1.0 } else { 0.0 }).abs())
        .fold(0.0, f64::max);
    assert!(
        dev > 0.05 && dev <= 0.2 + 1e-12,
        "soft iron deviation {dev}"
    );
}

#[test]
fn chip_mapping_negates_gravity_and_permutes() {
    let mut sim = Simulator::new(SensorParams::ideal(), 1);
    let s = sim.level_turn(1, 0.0, &ShotOptions::default())[0].samples[0];
    assert_eq!(s.accel, [0, 0, 1000]);
    // Identity mounting: the chip's z points down, so it reads −1 g on z.
    let id = Mounting {
        accel: BodyToChip::IDENTITY,
        mag: BodyToChip::IDENTITY,
    };
    assert_eq!(s.to_chip(&id).accel, [0, 0, -1000]);
    assert_eq!(s.to_chip(&id).mag, s.mag);
    // Chip x forward, y left, z up: reads +1 g on z.
    let up = BodyToChip::new([0, 1, 2], [1, -1, -1]).unwrap();
    let m = Mounting { accel: up, mag: up };
    let c = s.to_chip(&m);
    assert_eq!(c.accel, [0, 0, 1000]);
    assert_eq!(c.mag, [s.mag[0], -s.mag[1], -s.mag[2]]);
    // A rotated chip: chip x = body y, chip y = −body x, chip z = body z.
    let rot = BodyToChip::new([1, 0, 2], [1, -1, 1]).unwrap();
    let m2 = Mounting {
        accel: rot,
        mag: rot,
    };
    let s2 = Sample {
        accel: [1, 2, 3],
        mag: [4, 5, 6],
        ..s
    };
    let c2 = s2.to_chip(&m2);
    assert_eq!(c2.accel, [-2, 1, -3]);
    assert_eq!(c2.mag, [5, -4, 6]);
    assert_eq!(c2.to_body(&m2), ([1, 2, 3], [4, 5, 6]));
    assert!(BodyToChip::new([0, 0, 2], [1, 1, 1]).is_none());
    assert!(BodyToChip::new([0, 1, 2], [1, 0, 1]).is_none());
}

#[test]
fn saturation_clamps_at_full_scale() {
    let mut p = SensorParams::ideal();
    p.accel.full_scale_g = 2.0;
    let mut sim = Simulator::new(p, 1);
    let (a, _) = sim.reading((0.0, 0.0, 0.0), [0.0, 0.0, -3.0]);
    assert_eq!(a, [0, 0, 2000]);
    let (a, _) = sim.reading((0.0, 0.0, 0.0), [5.0, 0.0, 0.0]);
    assert_eq!(a[0], -2000);
}

#[test]
fn presets_are_named_and_distinct() {
    let [c, p, h] = Scenario::presets(7);
    assert_eq!((c.name, p.name, h.name), ("clean", "placement", "harsh"));
    assert_eq!(c.params, p.params);
    assert_ne!(c.params, h.params);
    assert_eq!(p.positions.placement_error_deg, 2.5);
    assert_eq!(c.dance.coverage, Coverage::Full);
    // The magnetometer is rotated exactly 2° from the accelerometer.
    let m = c.params.mag.misalignment;
    let angle = (((m[0][0] + m[1][1] + m[2][2]) - 1.0) / 2.0).acos() / DEG;
    assert!((angle - 2.0).abs() < 1e-9, "{angle}");
}
