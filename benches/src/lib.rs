//! Shared set-up of the benchmarks in `benches/benches/`: the readings, the calibrations and
//! the routes from a raw reading to an attitude, so the criterion benchmark (`heading`) and the
//! interleaved-minimum run (`heading_min`) time exactly the same work.

pub mod heading {
    //! Raw sample → attitude.
    //!
    //! Readings: 256 raw count pairs (chip axes): 180 from the simulator's test poses, 76 from
    //! its rotation dance (`ecompass-sim`, scenario clean, seed 6), with the device's exact
    //! calibration and the axis maps of the firmware test (`-x+y+z`, `+x-y-z`).

    use ecompass_core::{
        heading_trig, heading_vector, AccelCalibration, AxisMap, Calibration, Compass,
        MagCalibration, Real, Vector3,
    };
    use ecompass_sim::Scenario;
    use std::hint::black_box;

    const SEED: u64 = 6;
    /// Number of readings (a power of two: the benchmarks cycle with a mask).
    pub const N: usize = 256;

    /// A raw reading: accelerometer and magnetometer counts, chip axes.
    pub type Raw = ([i16; 3], [i16; 3]);

    /// The routes, each from one raw reading to roll, pitch and heading (or the heading).
    #[derive(Debug)]
    pub struct Routes {
        /// The readings.
        pub raw: Vec<Raw>,
        compass32: Compass<f32>,
        compass64: Compass<f64>,
        cal32: Calibration<f32>,
        cal64: Calibration<f64>,
        axes: (AxisMap, AxisMap),
        plain: seed_plain::Cal,
    }

    /// The names of [`Routes::run`]'s routes, in order.
    pub const ROUTES: [&str; 7] = [
        "compass_attitude_from_counts/f32",
        "compass_attitude_from_counts/f64",
        "trig/f32",
        "trig/f64",
        "vector/f32",
        "vector/f64",
        "seed_plain/f64",
    ];

    impl Routes {
        /// Readings, calibrations and compasses of the simulated device.
        pub fn new() -> Self {
            let data = Scenario::clean(SEED).generate();
            let t = &data.truth;
            let cal64 = Calibration::new(
                AccelCalibration::new(t.accel_matrix, t.accel_offset),
                MagCalibration::new(t.mag_matrix, t.mag_offset),
            )
            .with_reference(t.field, t.dip_deg.to_radians());
            let axes = (
                AxisMap::parse_mirrored("-x+y+z").unwrap(),
                AxisMap::parse("+x-y-z").unwrap(),
            );
            let (to_chip_a, to_chip_m) = (axes.0.inverse(), axes.1.inverse());
            let dance_step = data.dance.len() / 80;
            let raw: Vec<Raw> = data
                .test_poses
                .iter()
                .flat_map(|p| p.samples.iter().step_by(10))
                .chain(data.dance.iter().step_by(dance_step))
                .map(|s| {
                    (
                        to_chip_a.apply_array(&s.accel),
                        to_chip_m.apply_array(&s.mag),
                    )
                })
                .take(N)
                .collect();
            assert_eq!(raw.len(), N);
            let cal32 = to_f32(&cal64);
            let routes = Routes {
                compass32: Compass::new(cal32).with_axes(axes.0, axes.1),
                compass64: Compass::new(cal64).with_axes(axes.0, axes.1),
                plain: seed_plain::Cal {
                    accel_axes: axes.0,
                    mag_axes: axes.1,
                    pa: cal64.accel.matrix,
                    oa: cal64.accel.offset,
                    pm: cal64.mag.matrix,
                    om: cal64.mag.offset,
                },
                raw,
                cal32,
                cal64,
                axes,
            };
            routes.check();
            routes
        }

        /// The baseline agrees with the compass where the seed's asin form holds
        /// (|roll| < 90°): the routes compute the same thing.
        fn check(&self) {
            let tau = std::f64::consts::TAU;
            let mut upright = 0;
            for r in &self.raw {
                let att = self.compass64.attitude_from_counts(r.0, r.1).unwrap();
                if att.roll.abs() < std::f64::consts::FRAC_PI_2 {
                    let (_, _, h) = seed_plain::attitude(&self.plain, r);
                    let d = (att.heading - h).rem_euclid(tau);
                    assert!(d.min(tau - d) < 1e-9, "{r:?}");
                    upright += 1;
                }
            }
            assert!(upright > N / 2);
        }

        /// Route `route` (index into [`ROUTES`]) on reading `r`; the result goes to `black_box`.
        #[inline(always)]
        pub fn run(&self, route: usize, r: &Raw) {
            let (a, m) = black_box(*r);
            match route {
                0 => {
                    black_box(self.compass32.attitude_from_counts(a, m)).ok();
                }
                1 => {
                    black_box(self.compass64.attitude_from_counts(a, m)).ok();
                }
                2 => {
                    let (a, m) = calibrated(&self.cal32, self.axes, &(a, m));
                    black_box(heading_trig(&a, &m));
                }
                3 => {
                    let (a, m) = calibrated(&self.cal64, self.axes, &(a, m));
                    black_box(heading_trig(&a, &m));
                }
                4 => {
                    let (a, m) = calibrated(&self.cal32, self.axes, &(a, m));
                    black_box(heading_vector(&a, &m));
                }
                5 => {
                    let (a, m) = calibrated(&self.cal64, self.axes, &(a, m));
                    black_box(heading_vector(&a, &m));
                }
                _ => {
                    black_box(seed_plain::attitude(&self.plain, &(a, m)));
                }
            }
        }
    }

    impl Default for Routes {
        fn default() -> Self {
            Self::new()
        }
    }

    fn to_f32(cal: &Calibration<f64>) -> Calibration<f32> {
        let m = |m: [[f64; 3]; 3]| m.map(|r| r.map(|x| x as f32));
        let v = |v: [f64; 3]| v.map(|x| x as f32);
        let r = cal.reference.unwrap();
        Calibration::new(
            AccelCalibration::new(m(cal.accel.matrix), v(cal.accel.offset)),
            MagCalibration::new(m(cal.mag.matrix), v(cal.mag.offset)),
        )
        .with_reference(r.field as f32, r.dip as f32)
    }

    /// Axis maps and calibration, as a user of the free functions would apply them.
    #[inline(always)]
    fn calibrated<T: Real>(
        cal: &Calibration<T>,
        axes: (AxisMap, AxisMap),
        raw: &Raw,
    ) -> (Vector3<T>, Vector3<T>) {
        let v = |c: [i16; 3]| Vector3::new(T::from(c[0]), T::from(c[1]), T::from(c[2]));
        (
            cal.accel.apply(&axes.0.apply(&v(raw.0))),
            cal.mag.apply(&axes.1.apply(&v(raw.1))),
        )
    }

    /// The seed's formulas, written plainly in f64 with `std` math (the baseline).
    pub mod seed_plain {
        /// The calibration as plain arrays, with the axis maps.
        #[derive(Debug)]
        pub struct Cal {
            /// Accelerometer axis map.
            pub accel_axes: ecompass_core::AxisMap,
            /// Magnetometer axis map.
            pub mag_axes: ecompass_core::AxisMap,
            /// Accelerometer `P`.
            pub pa: [[f64; 3]; 3],
            /// Accelerometer `P0`.
            pub oa: [f64; 3],
            /// Magnetometer `P`.
            pub pm: [[f64; 3]; 3],
            /// Magnetometer `P0`.
            pub om: [f64; 3],
        }

        fn mat(p: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
            p.map(|row| row[0] * v[0] + row[1] * v[1] + row[2] * v[2])
        }

        /// (roll, pitch, heading) in radians: eq. 4 and 9, eq. 15-16 (asin) on the normalised
        /// acceleration, eq. 17 corrected, eq. 18 with atan2, wrapped to [0, 2π).
        #[inline(always)]
        pub fn attitude(cal: &Cal, raw: &super::Raw) -> (f64, f64, f64) {
            let ra = cal.accel_axes.apply_array(&raw.0).map(f64::from);
            let rm = cal.mag_axes.apply_array(&raw.1).map(f64::from);
            let a = mat(&cal.pa, ra);
            let a = [a[0] + cal.oa[0], a[1] + cal.oa[1], a[2] + cal.oa[2]];
            let m = mat(
                &cal.pm,
                [rm[0] - cal.om[0], rm[1] - cal.om[1], rm[2] - cal.om[2]],
            );
            let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
            let (ax, ay) = (a[0] / n, a[1] / n);
            let pitch = (-ax).asin();
            let roll = (ay / pitch.cos()).asin();
            let (sr, cr) = roll.sin_cos();
            let (sp, cp) = pitch.sin_cos();
            let xh = m[0] * cp + (m[1] * sr + m[2] * cr) * sp;
            let yh = m[1] * cr - m[2] * sr;
            let heading = (-yh).atan2(xh).rem_euclid(std::f64::consts::TAU);
            (roll, pitch, heading)
        }
    }
}
