//! Still-segment detection against the simulator's own still flags and position labels, and on
//! synthetic sequences with known still stretches.
#![allow(clippy::unwrap_used, clippy::indexing_slicing, clippy::panic)]

use ecompass_core::fit::still::{
    assign, detect, detect_into, stillness_weight, weights, Assignment, Event, Segment,
    StillConfig, StillDetector,
};
use ecompass_core::fit::{Position, Sample};
use ecompass_core::Real;
use ecompass_sim::Scenario;
use nalgebra::Vector3;

fn v<T: Real>(r: [i16; 3]) -> Vector3<T> {
    Vector3::new(T::from(r[0]), T::from(r[1]), T::from(r[2]))
}

fn samples<T: Real>(s: &[ecompass_sim::Sample]) -> Vec<Sample<T>> {
    s.iter()
        .map(|s| Sample {
            accel: v(s.accel),
            mag: v(s.mag),
        })
        .collect()
}

fn f<T: Real>(x: T) -> f64 {
    nalgebra::try_convert(x).unwrap()
}

fn empty<T: Real>() -> Segment<T> {
    Segment {
        start: 0,
        end: 0,
        count: 0,
        accel: Vector3::zeros(),
        accel_std: Vector3::zeros(),
        mag: Vector3::zeros(),
        mag_std: Vector3::zeros(),
    }
}

/// A continuous six-position recording (2 s moving transitions, no position column used): the
/// six stationary stretches are found, assigned to the right Table 1 rows, and each contains
/// only samples the simulator labelled with that position.
fn six_positions_found_and_assigned<T: Real>() {
    for seed in [1u64, 2, 3] {
        let mut scenario = Scenario::placement(seed);
        scenario.positions.samples_per_position = 150;
        let data = scenario.generate();
        let recording = samples::<T>(&data.positions);
        let mut buffer = [empty::<T>(); 16];
        let config = StillConfig::for_rate(50.0);
        let max_angle = ecompass_core::radians(nalgebra::convert::<f64, T>(25.0));
        let (stored, report) = detect_into(recording.as_slice(), &config, max_angle, &mut buffer);
        assert_eq!(stored, 6, "seed {seed}: {report}");
        assert_eq!(report.segments, 6);
        assert_eq!(report.per_position, [1; 6], "{report}");
        assert_eq!(report.unknown, 0);
        assert_eq!(report.missing().count(), 0);
        for seg in &buffer[..stored] {
            let Some(Assignment::Position { position, angle }) = seg.assign(max_angle) else {
                panic!("unassigned segment {seg:?}");
            };
            // 2.5° placement, ≤ 1° misalignment, ±40 mg bias: within ~6° of the axis.
            assert!(
                f(angle).to_degrees() < 6.0,
                "{position}: {}",
                f(angle).to_degrees()
            );
            let labels: Vec<Option<u8>> = data.positions[seg.start..seg.end]
                .iter()
                .map(|s| s.position)
                .collect();
            // Only this position's samples, plus a few of the neighbouring transitions' first,
            // slowest samples, which do not move the mean.
            let own = labels
                .iter()
                .filter(|l| **l == Some(position.number()))
                .count();
            let other = labels.iter().filter(|l| l.is_some()).count() - own;
            assert!(
                other == 0 && own * 100 >= labels.len() * 95,
                "seed {seed}: segment {}..{} assigned {position}: {own} of {} labelled so",
                seg.start,
                seg.end,
                labels.len()
            );
            let held: Vector3<f64> = data
                .positions
                .iter()
                .filter(|s| s.position == Some(position.number()))
                .map(|s| v::<f64>(s.accel))
                .sum();
            let mean = Vector3::new(f(seg.accel.x), f(seg.accel.y), f(seg.accel.z));
            let angle = mean.angle(&held).to_degrees();
            assert!(
                angle < 0.05,
                "{position}: mean {angle}° from the held samples' mean"
            );
            // Most of the 150 held samples are kept (trimming and the motion onset cost some).
            assert!(
                seg.count >= 120 && seg.count == seg.end - seg.start,
                "{}",
                seg.count
            );
            // Noise: 2.5 mg per axis at 1 mg/LSB.
            for s in seg.accel_std.iter() {
                assert!((1.5..4.0).contains(&f(*s)), "std {}", f(*s));
            }
        }
    }
}

#[test]
fn six_positions_f64() {
    six_positions_found_and_assigned::<f64>();
}

#[test]
fn six_positions_f32() {
    six_positions_found_and_assigned::<f32>();
}

/// The rotation dance: found segments lie in the simulator's pauses and their means have
/// |A| = 1 g under the true calibration (what the sphere fit needs); most pauses are found.
fn dance_pauses_found<T: Real>() {
    for seed in [1u64, 4, 9] {
        let data = Scenario::clean(seed).generate();
        let recording = samples::<T>(&data.dance);
        let mut segments = Vec::new();
        let report = detect(recording.as_slice(), &StillConfig::for_rate(50.0), |e| {
            if let Event::Segment(s) = e {
                segments.push(*s);
            }
        });
        assert_eq!(report.samples, data.dance.len());
        assert!(segments.len() >= 6, "seed {seed}: {report}");
        let (mut inside, mut total) = (0usize, 0usize);
        for s in &segments {
            let still = data.dance[s.start..s.end]
                .iter()
                .filter(|x| x.still)
                .count();
            inside += still;
            total += s.count;
            assert!(
                still * 10 >= s.count * 8,
                "segment {}..{} mostly moving",
                s.start,
                s.end
            );
            // |A| of the mean under the true calibration: hand tremor and noise only.
            let mean = Vector3::new(f(s.accel.x), f(s.accel.y), f(s.accel.z));
            let t = &data.truth;
            let a = nalgebra::Matrix3::from_fn(|i, j| t.accel_matrix[i][j]) * mean
                + Vector3::from(t.accel_offset);
            assert!((a.norm() - 1.0).abs() < 0.003, "|A| = {}", a.norm());
        }
        // The rest are the slowest samples of the ramps into and out of the pauses.
        assert!(
            inside * 100 >= total * 90,
            "seed {seed}: {inside} of {total} in pauses"
        );
        // Recall: pauses of at least 1 s are found (a segment covers half of them or more).
        let mut pauses = Vec::new();
        let mut k = 0;
        while k < data.dance.len() {
            if data.dance[k].still {
                let start = k;
                while k < data.dance.len() && data.dance[k].still {
                    k += 1;
                }
                pauses.push((start, k));
            } else {
                k += 1;
            }
        }
        let long: Vec<_> = pauses.iter().filter(|(a, b)| b - a >= 50).collect();
        let found = long
            .iter()
            .filter(|(a, b)| {
                segments
                    .iter()
                    .any(|s| s.end.min(*b).saturating_sub(s.start.max(*a)) * 2 >= b - a)
            })
            .count();
        assert!(
            found * 10 >= long.len() * 9,
            "seed {seed}: {found} of {} pauses",
            long.len()
        );
    }
}

#[test]
fn dance_f64() {
    dance_pauses_found::<f64>();
}

#[test]
fn dance_f32() {
    dance_pauses_found::<f32>();
}

/// Synthetic: swinging, 30 still samples, swinging, 60 still samples, swinging.
fn synthetic<T: Real>() -> Vec<Sample<T>> {
    let mut out = Vec::new();
    let mut k = 0usize;
    let mut push = |still: bool, n: usize, out: &mut Vec<Sample<T>>| {
        for _ in 0..n {
            let t = k as f64 * 0.02;
            let wobble = if still { 0.0 } else { 0.3 * (t * 9.0).sin() };
            let noise = ((k * 7919) % 13) as f64 - 6.0; // deterministic ±6 counts
            let a = [
                1000.0 * wobble.sin() + noise,
                -noise * 0.5,
                1000.0 * wobble.cos() + noise * 0.3,
            ];
            out.push(Sample {
                accel: Vector3::new(
                    nalgebra::convert(a[0]),
                    nalgebra::convert(a[1]),
                    nalgebra::convert(a[2]),
                ),
                mag: Vector3::new(
                    nalgebra::convert(200.0),
                    nalgebra::convert(0.0),
                    nalgebra::convert(450.0),
                ),
            });
            k += 1;
        }
    };
    push(false, 100, &mut out);
    push(true, 30, &mut out);
    push(false, 100, &mut out);
    push(true, 60, &mut out);
    push(false, 100, &mut out);
    out
}

fn too_short_rejected<T: Real>() {
    let data = synthetic::<T>();
    let mut events = Vec::new();
    let config = StillConfig::for_rate(50.0); // window 25, trim 5, min 25
    let report = detect(data.as_slice(), &config, |e| events.push(*e));
    assert_eq!(report.too_short, 1, "{report}");
    assert_eq!(report.segments, 1, "{report}");
    let Event::TooShort { start, end } = events[0] else {
        panic!("{:?}", events[0]);
    };
    assert!(
        start >= 100 && end <= 130 && end - start < 25,
        "{start}..{end}"
    );
    let Event::Segment(s) = events[1] else {
        panic!("{:?}", events[1]);
    };
    // The 60-sample stretch at 230..290, minus trimming and the swing's slow turning points.
    assert!(
        s.start >= 230 && s.end <= 290 && s.count >= 40,
        "{}..{}",
        s.start,
        s.end
    );
    assert!((f(s.accel.z) - 1000.0).abs() < 3.0 && f(s.accel.x).abs() < 3.0);
    assert!(f(s.accel_rel_std()) < 0.01);
}

#[test]
fn too_short_f64() {
    too_short_rejected::<f64>();
}

#[test]
fn too_short_f32() {
    too_short_rejected::<f32>();
}

/// A level turn leaves the accelerometer unchanged; only the magnetometer test sees it.
#[test]
fn magnetometer_threshold_sees_turns() {
    let turn: Vec<Sample<f64>> = (0..300)
        .map(|k| {
            let h = k as f64 * 0.02; // 1 rad/s
            Sample {
                accel: Vector3::new(1.0, -2.0, 1000.0),
                mag: Vector3::new(200.0 * h.cos(), -200.0 * h.sin(), 450.0),
            }
        })
        .collect();
    let mut config = StillConfig::for_rate(50.0);
    let without = detect(turn.as_slice(), &config, |_| {});
    assert_eq!(without.segments, 1);
    config.mag_threshold = Some(5.0);
    let with = detect(turn.as_slice(), &config, |_| {});
    assert_eq!(with.segments + with.too_short, 0, "{with}");
}

#[test]
fn weights_follow_motion() {
    let data = synthetic::<f64>();
    let mut w = Vec::new();
    weights(data.as_slice(), &StillConfig::for_rate(50.0), |i, x| {
        assert_eq!(i, w.len(), "indices in order, once each");
        w.push(x);
    });
    assert_eq!(w.len(), data.len());
    // Still 230..290; the centred 25-sample window is clear of motion for 243..277.
    assert!(w[243..277].iter().all(|x| *x > 0.9), "{:?}", &w[243..277]);
    assert!(w[150..200].iter().all(|x| *x < 0.1));
    assert!(w.iter().all(|x| (0.0..=1.0).contains(x)));
    assert_eq!(stillness_weight(0.01, 0.01), 0.5);
    assert_eq!(stillness_weight(f64::NAN, 0.01), 0.0);
}

#[test]
fn buffer_overflow_is_counted() {
    let data = Scenario::clean(5).generate();
    let recording = samples::<f64>(&data.positions);
    let mut buffer = [empty::<f64>(); 2];
    let (stored, report) = detect_into(
        recording.as_slice(),
        &StillConfig::for_rate(50.0),
        0.4,
        &mut buffer,
    );
    assert_eq!(
        (stored, report.dropped, report.segments),
        (2, 4, 6),
        "{report}"
    );
    assert_eq!(report.per_position, [1; 6]);
    assert!(report.to_string().contains("6 still segments"), "{report}");
}

#[test]
fn non_finite_sample_splits_a_segment() {
    let mut det = StillDetector::<f32>::new(StillConfig::for_rate(50.0));
    let a = Vector3::new(0.0, 0.0, 1000.0);
    let mut events = Vec::new();
    for k in 0..200 {
        let x = if k == 100 {
            Vector3::new(f32::NAN, 0.0, 0.0)
        } else {
            a
        };
        events.extend(det.push(&x, &Vector3::zeros()));
    }
    events.extend(det.finish());
    let segs: Vec<_> = events
        .iter()
        .filter_map(|e| match e {
            Event::Segment(s) => Some(*s),
            Event::TooShort { .. } => None,
        })
        .collect();
    assert_eq!(segs.len(), 2, "{events:?}");
    assert!(segs[0].end <= 100 && segs[1].start > 100);
    // The end of the recording keeps its tail (no motion follows).
    assert_eq!(segs[1].end, 200);
}

#[test]
fn assignment_angles() {
    let tilt = 20f64.to_radians();
    let a = Vector3::new(tilt.sin(), 0.0, tilt.cos());
    match assign(&a, 25f64.to_radians()).unwrap() {
        Assignment::Position { position, angle } => {
            assert_eq!(position, Position::ZDown);
            assert!((angle - tilt).abs() < 1e-12);
        }
        other => panic!("{other:?}"),
    }
    match assign(&a, 15f64.to_radians()).unwrap() {
        Assignment::Unknown { nearest, .. } => assert_eq!(nearest, Position::ZDown),
        other => panic!("{other:?}"),
    }
    assert!(assign(&Vector3::<f64>::zeros(), 0.3).is_none());
}

/// The real recording: blocks of 100 samples at one orientation each, concatenated. Most blocks
/// are still enough to be found, and none of the found segments moves.
#[test]
fn real_recording_segments() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../tests/data/ck-explorer/acc_log.csv"
    );
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{path}: {e} (the recordings ship in tests/data)"));
    let data: Vec<Sample<f32>> = text
        .lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f32> = l.split(',').map(|x| x.trim().parse().unwrap()).collect();
            Sample {
                accel: Vector3::new(v[0], v[1], v[2]),
                mag: Vector3::zeros(),
            }
        })
        .collect();
    assert_eq!(data.len(), 16_000);
    let mut segments = Vec::new();
    let report = detect(data.as_slice(), &StillConfig::for_rate(50.0), |e| {
        if let Event::Segment(s) = e {
            segments.push(*s);
        }
    });
    assert!(report.segments >= 100, "{report}");
    for s in &segments {
        assert!(s.accel_rel_std() < 0.012, "{s:?}");
        assert!((0.9..1.1).contains(&s.accel.norm()));
        // A segment does not straddle two blocks (the orientation jumps between blocks).
        assert_eq!(s.start / 100, (s.end - 1) / 100, "{}..{}", s.start, s.end);
    }
}
