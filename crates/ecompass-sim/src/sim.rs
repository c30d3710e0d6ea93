//! The simulator: physical readings and the motions that produce them.

use crate::math::{self, arr, dcm_m3, from_rows, v3, DEG, M3, V3};
use crate::params::{SensorParams, TrueCalibration};
use crate::rng::Rng;
use core::f64::consts::PI;

/// True attitude of the device, degrees (the README's conventions).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruePose {
    /// Roll γ, right side down positive, degrees in (−180, 180].
    pub roll_deg: f64,
    /// Pitch ρ, nose up positive, degrees in [−90, 90].
    pub pitch_deg: f64,
    /// Magnetic heading ψ, clockwise from magnetic north, degrees in [0, 360).
    pub heading_deg: f64,
}

impl TruePose {
    /// A pose from roll, pitch and heading in degrees (stored as given).
    pub fn new(roll_deg: f64, pitch_deg: f64, heading_deg: f64) -> Self {
        TruePose {
            roll_deg,
            pitch_deg,
            heading_deg,
        }
    }

    /// An orientation uniformly distributed over all of them (heading and roll uniform, the
    /// sine of pitch uniform), drawn from `rng`.
    pub fn uniform(rng: &mut Rng) -> Self {
        TruePose::new(
            rng.uniform_range(-180.0, 180.0),
            rng.uniform_range(-1.0, 1.0).asin().to_degrees(),
            rng.uniform_range(0.0, 360.0),
        )
    }

    /// C = Rγ·Rρ·Rψ (earth NED → body), row-major.
    pub fn dcm(&self) -> [[f64; 3]; 3] {
        math::dcm(
            self.roll_deg * DEG,
            self.pitch_deg * DEG,
            self.heading_deg * DEG,
        )
    }

    /// The Euler angles of a direction-cosine matrix C (earth → body, row-major). Roll and
    /// heading are not separable at pitch ±90°; some split is returned.
    pub fn from_dcm(c: &[[f64; 3]; 3]) -> Self {
        Self::from_m3(&from_rows(c))
    }

    pub(crate) fn from_m3(c: &M3) -> Self {
        let (r, p, h) = math::euler(c);
        let mut heading_deg = h / DEG;
        if heading_deg >= 360.0 {
            heading_deg -= 360.0;
        }
        TruePose {
            roll_deg: r / DEG,
            pitch_deg: p / DEG,
            heading_deg,
        }
    }
}

/// One simulated sample: raw counts in *body* axes (x forward, y right, z down), the
/// accelerometer gravity-positive (a level, still device reads about +1/lsb on z), plus truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Time, seconds from the start of the generated sequence.
    pub t: f64,
    /// Raw accelerometer counts, body axes, gravity-positive.
    pub accel: [i16; 3],
    /// Raw magnetometer counts, body axes.
    pub mag: [i16; 3],
    /// The seed's Table 1 position (1..=6) while held in it; `None` otherwise.
    pub position: Option<u8>,
    /// Truth: no hand motion (held still; mild tremor may still be present).
    pub still: bool,
    /// Truth: the magnetometer reading carries an outlier spike or a magnet disturbance.
    pub mag_disturbed: bool,
    /// Truth: the attitude at this instant (including tremor and placement error).
    pub pose: TruePose,
}

/// A static test pose with its true attitude and the samples taken in it.
#[derive(Debug, Clone, PartialEq)]
pub struct TestPose {
    /// The true (nominal) roll, pitch and heading.
    pub truth: TruePose,
    /// Raw readings taken while held in the pose.
    pub samples: Vec<Sample>,
}

/// Small involuntary motion of a hand-held (or table-bumped) device.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tremor {
    /// RMS angular jitter per axis, degrees.
    pub angle_deg: f64,
    /// RMS linear acceleration per earth axis, g.
    pub lin_acc_g: f64,
    /// Correlation time of the jitter, seconds.
    pub tau_s: f64,
}

impl Tremor {
    /// A steady hand: 0.1° RMS per axis, 2 mg RMS per axis, 0.15 s correlation time.
    pub fn hand() -> Self {
        Tremor {
            angle_deg: 0.1,
            lin_acc_g: 0.002,
            tau_s: 0.15,
        }
    }
}

/// Options of [`Simulator::six_positions`].
#[derive(Debug, Clone, PartialEq)]
pub struct PositionOptions {
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// Samples recorded while held in each position.
    pub samples_per_position: usize,
    /// Placement error: each position is rotated by exactly this angle (degrees) about a random
    /// axis. 0 = exact placement.
    pub placement_error_deg: f64,
    /// Each position gets a uniformly random heading (rotation about the vertical); else 0.
    pub random_heading: bool,
    /// Optional tremor while held.
    pub tremor: Option<Tremor>,
    /// Duration of the moving transition between consecutive positions, seconds (0 = none).
    /// Transition samples have `position: None` and `still: false`.
    pub transition_s: f64,
    /// RMS linear acceleration per earth axis during transitions, g.
    pub transition_lin_acc_g: f64,
    /// White linear acceleration on every sample (held and transition), g RMS per earth axis:
    /// a hand-held device (0 = none). Drawn from a stream of its own, as
    /// [`DanceOptions::jitter_g`].
    pub jitter_g: f64,
}

impl Default for PositionOptions {
    /// 50 Hz, 100 samples per position, exact placement, random headings, no tremor, no
    /// transitions (0.03 g hand motion if they are enabled).
    fn default() -> Self {
        PositionOptions {
            rate_hz: 50.0,
            samples_per_position: 100,
            placement_error_deg: 0.0,
            random_heading: true,
            tremor: None,
            transition_s: 0.0,
            transition_lin_acc_g: 0.03,
            jitter_g: 0.0,
        }
    }
}

/// Which orientations the rotation dance reaches.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Coverage {
    /// A free tumble over all orientations.
    Full,
    /// |roll| ≤ max_roll_deg and |pitch| ≤ max_pitch_deg, heading free (e.g. a device that cannot
    /// be turned over). Limits below 90°.
    RollPitchLimit {
        /// Largest |roll|, degrees.
        max_roll_deg: f64,
        /// Largest |pitch|, degrees (< 90).
        max_pitch_deg: f64,
    },
    /// The tilt (angle between body z and down) stays ≤ max_tilt_deg, heading free; 90 = the
    /// upper hemisphere only.
    MaxTilt {
        /// Largest tilt, degrees.
        max_tilt_deg: f64,
    },
}

/// A magnet (or steel object) near the sensor for a stretch of the dance: an extra field, fixed
/// in earth axes but slowly turning, whose strength rises and falls as sin² over the window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MagnetEvent {
    /// Start of the disturbance, seconds from the start of the dance.
    pub start_s: f64,
    /// Duration, seconds.
    pub duration_s: f64,
    /// Peak extra field, field units (e.g. mG).
    pub peak: f64,
    /// Rate at which the extra field's direction turns, rad/s.
    pub turn_rate: f64,
}

/// Options of [`Simulator::rotation_dance`].
#[derive(Debug, Clone, PartialEq)]
pub struct DanceOptions {
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// Duration, seconds.
    pub duration_s: f64,
    /// RMS magnitude of the random part of the angular velocity while moving, rad/s.
    pub angular_rate_rms: f64,
    /// Correlation time of the angular velocity (Ornstein-Uhlenbeck), seconds.
    pub angular_tau_s: f64,
    /// Deliberate sweeping, rad/s: the operator also turns the device at about this rate
    /// towards the nearest reachable direction of gravity not yet visited (on a 40-cell grid),
    /// as someone following a coverage display does. 0 = a pure random walk, which covers the
    /// sphere much more slowly.
    pub guidance_rate: f64,
    /// RMS linear acceleration per earth axis while moving, g; the RMS deviation of |A| from 1 g
    /// is about this value.
    pub lin_acc_g: f64,
    /// Correlation time of the linear acceleration, seconds.
    pub lin_tau_s: f64,
    /// Fraction of the time held still (0 ≤ f ≤ 0.9), in pauses of random length.
    pub pause_fraction: f64,
    /// Mean pause length, seconds.
    pub pause_mean_s: f64,
    /// Tremor while paused (and, negligibly, while moving).
    pub pause_tremor: Option<Tremor>,
    /// Which orientations are reached.
    pub coverage: Coverage,
    /// Optional magnet disturbance.
    pub magnet: Option<MagnetEvent>,
    /// White linear acceleration on every sample, g RMS per earth axis (hand jitter that no
    /// window averages away completely; 0 = none). Drawn from a stream of its own, so turning it
    /// on changes nothing else of the recording.
    pub jitter_g: f64,
}

impl Default for DanceOptions {
    /// 50 Hz for 60 s, random angular velocity 0.6 rad/s RMS with 1 s correlation plus 1.0 rad/s
    /// of guided sweeping (about 1.2 rad/s in all), 0.03 g per axis with 0.3 s correlation, 25 % of the time in pauses of
    /// about 1.5 s with [`Tremor::hand`], full coverage, no magnet.
    fn default() -> Self {
        DanceOptions {
            rate_hz: 50.0,
            duration_s: 60.0,
            angular_rate_rms: 0.6,
            angular_tau_s: 1.0,
            guidance_rate: 1.0,
            lin_acc_g: 0.03,
            lin_tau_s: 0.3,
            pause_fraction: 0.25,
            pause_mean_s: 1.5,
            pause_tremor: Some(Tremor::hand()),
            coverage: Coverage::Full,
            magnet: None,
            jitter_g: 0.0,
        }
    }
}

/// How static shots are recorded.
#[derive(Debug, Clone, PartialEq)]
pub struct ShotOptions {
    /// Samples per shot.
    pub samples: usize,
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// Optional tremor (none: sensor noise only).
    pub tremor: Option<Tremor>,
}

impl Default for ShotOptions {
    /// 50 samples at 50 Hz, no tremor.
    fn default() -> Self {
        ShotOptions {
            samples: 50,
            rate_hz: 50.0,
            tremor: None,
        }
    }
}

/// Options of [`Simulator::test_poses`].
#[derive(Debug, Clone, PartialEq)]
pub struct TestPoseOptions {
    /// Number of poses; headings are stratified: pose i has heading (i + u)·360/count, u ∈ [0, 1).
    pub count: usize,
    /// Roll uniform in ±max_roll_deg.
    pub max_roll_deg: f64,
    /// Pitch uniform in ±max_pitch_deg.
    pub max_pitch_deg: f64,
    /// How each pose is recorded.
    pub shot: ShotOptions,
}

impl Default for TestPoseOptions {
    /// 36 poses, |roll|, |pitch| ≤ 35°, 50 samples each at 50 Hz, no tremor.
    fn default() -> Self {
        TestPoseOptions {
            count: 36,
            max_roll_deg: 35.0,
            max_pitch_deg: 35.0,
            shot: ShotOptions::default(),
        }
    }
}

/// First-order Gauss-Markov (Ornstein-Uhlenbeck) vector process with stationary σ per axis.
struct Ou3 {
    x: V3,
    a: f64,
    b: f64,
}

impl Ou3 {
    fn new(rng: &mut Rng, sigma: f64, tau: f64, dt: f64) -> Self {
        let a = if tau > 0.0 { libm::exp(-dt / tau) } else { 0.0 };
        let b = sigma * libm::sqrt(1.0 - a * a);
        Ou3 {
            x: v3(rng.normal3()) * sigma,
            a,
            b,
        }
    }

    fn step(&mut self, rng: &mut Rng) -> V3 {
        self.x = self.x * self.a + v3(rng.normal3()) * self.b;
        self.x
    }
}

/// Tremor as a rotation perturbation and a linear acceleration.
struct TremorState(Option<(Ou3, Ou3)>);

impl TremorState {
    fn new(rng: &mut Rng, t: Option<Tremor>, dt: f64) -> Self {
        TremorState(t.map(|t| {
            (
                Ou3::new(rng, t.angle_deg * DEG, t.tau_s, dt),
                Ou3::new(rng, t.lin_acc_g, t.tau_s, dt),
            )
        }))
    }

    /// (perturbed C, linear acceleration in earth axes).
    fn apply(&mut self, rng: &mut Rng, c: &M3) -> (M3, V3) {
        match &mut self.0 {
            None => (*c, V3::zeros()),
            Some((ang, lin)) => {
                let d = ang.step(rng);
                (math::exp_so3(&d) * c, lin.step(rng))
            }
        }
    }
}

/// Whether attitude C is inside the region the dance may reach.
fn allowed(coverage: &Coverage, c: &M3) -> bool {
    match *coverage {
        Coverage::Full => true,
        Coverage::RollPitchLimit {
            max_roll_deg,
            max_pitch_deg,
        } => {
            let (roll, pitch, _) = math::euler(c);
            roll.abs() <= max_roll_deg * DEG && pitch.abs() <= max_pitch_deg * DEG
        }
        // Tilt is the angle between body z and down: cos tilt = C[2][2].
        Coverage::MaxTilt { max_tilt_deg } => c[(2, 2)] >= libm::cos(max_tilt_deg * DEG),
    }
}

/// Whether a gravity direction d (body axes, unit) is inside the region.
fn allowed_gravity(coverage: &Coverage, d: &V3) -> bool {
    match *coverage {
        Coverage::Full => true,
        Coverage::RollPitchLimit {
            max_roll_deg,
            max_pitch_deg,
        } => {
            // d = (−sin ρ, cos ρ sin γ, cos ρ cos γ).
            let pitch = libm::asin((-d.x).clamp(-1.0, 1.0));
            let roll = libm::atan2(d.y, d.z);
            roll.abs() <= max_roll_deg * DEG && pitch.abs() <= max_pitch_deg * DEG
        }
        Coverage::MaxTilt { max_tilt_deg } => d.z >= libm::cos(max_tilt_deg * DEG),
    }
}

/// The operator's coverage guide: which cells of an equal-area grid body-frame gravity has
/// visited, and the nearest reachable unvisited cell centre as the next target (given up after
/// `patience` seconds of motion).
struct Guide {
    visited: Vec<bool>,
    reachable: Vec<bool>,
    centres: Vec<V3>,
    current: Option<usize>,
    elapsed: f64,
    patience: f64,
}

impl Guide {
    const BANDS: usize = 5;
    const SECTORS: usize = 8;

    fn new(coverage: &Coverage, patience: f64) -> Self {
        let mut centres = Vec::new();
        for b in 0..Self::BANDS {
            let z = -1.0 + (b as f64 + 0.5) * 2.0 / Self::BANDS as f64;
            let r = libm::sqrt(1.0 - z * z);
            for k in 0..Self::SECTORS {
                let az = (k as f64 + 0.5) * 2.0 * PI / Self::SECTORS as f64;
                centres.push(V3::new(r * libm::cos(az), r * libm::sin(az), z));
            }
        }
        let reachable: Vec<bool> = centres
            .iter()
            .map(|d| allowed_gravity(coverage, d))
            .collect();
        Guide {
            visited: reachable.iter().map(|r| !r).collect(),
            reachable,
            centres,
            current: None,
            elapsed: 0.0,
            patience,
        }
    }

    /// The target for the current gravity direction `d`, after `dt` seconds of motion.
    fn target(&mut self, d: &V3, dt: f64) -> V3 {
        let cell = crate::score::sphere_cell(arr(d), Self::BANDS, Self::SECTORS);
        self.visited[cell] = true;
        self.elapsed += dt;
        if let Some(c) = self.current {
            if self.elapsed > self.patience {
                self.visited[c] = true;
            }
        }
        if self.current.is_none_or(|c| self.visited[c]) {
            if self.visited.iter().all(|&v| v) {
                for (v, r) in self.visited.iter_mut().zip(&self.reachable) {
                    *v = !r;
                }
                self.visited[cell] = true;
            }
            self.current = (0..self.centres.len())
                .filter(|&i| !self.visited[i])
                .max_by(|&i, &j| self.centres[i].dot(d).total_cmp(&self.centres[j].dot(d)));
            self.elapsed = 0.0;
        }
        self.current.map_or(*d, |c| self.centres[c])
    }
}

/// Seeded physical simulator of a triaxial accelerometer and magnetometer.
///
/// Two independent random streams are derived from the seed: one drives the motions (poses,
/// angular velocity, hand acceleration, tremor), the other the sensor (noise, spikes). So the
/// same seed gives the same trajectory whatever the sensor parameters.
#[derive(Debug, Clone)]
pub struct Simulator {
    /// The physical parameters; may be changed between calls.
    pub params: SensorParams,
    motion: Rng,
    sensor: Rng,
    jitter: Rng,
}

/// Round to nearest and saturate at ±full scale (and the i16 range).
fn quantise(v: &V3, lsb: f64, full_scale: f64) -> [i16; 3] {
    let limit = libm::round(full_scale / lsb).clamp(0.0, 32767.0);
    let q = |x: f64| libm::round(x / lsb).clamp(-limit, limit) as i16;
    [q(v.x), q(v.y), q(v.z)]
}

impl Simulator {
    /// A simulator for a device with `params`, seeded by `seed`.
    pub fn new(params: SensorParams, seed: u64) -> Self {
        let mut root = Rng::new(seed);
        let motion = root.fork();
        let sensor = root.fork();
        let jitter = root.fork();
        Simulator {
            params,
            motion,
            sensor,
            jitter,
        }
    }

    /// The exact calibration implied by [`params`](Self::params) (see [`TrueCalibration`]).
    pub fn truth(&self) -> TrueCalibration {
        self.params.true_calibration()
    }

    /// One raw reading (accelerometer, magnetometer counts in body axes) at attitude
    /// (roll, pitch, heading) in radians with the linear acceleration `lin_acc_earth_g` (earth
    /// NED axes, g): the accelerometer senses C·(g_down − a_lin) gravity-positive. Includes noise
    /// and spikes; draws from the sensor stream.
    pub fn reading(
        &mut self,
        attitude: (f64, f64, f64),
        lin_acc_earth_g: [f64; 3],
    ) -> ([i16; 3], [i16; 3]) {
        let c = dcm_m3(attitude.0, attitude.1, attitude.2);
        let (a, m, _) = self.measure(&c, &v3(lin_acc_earth_g), &V3::zeros());
        (a, m)
    }

    /// Like [`reading`](Self::reading) for a direction-cosine matrix C (earth → body, row-major),
    /// plus an extra field in earth axes (field units) and whether a spike was added.
    pub fn reading_dcm(
        &mut self,
        c: &[[f64; 3]; 3],
        lin_acc_earth_g: [f64; 3],
        extra_field_earth: [f64; 3],
    ) -> ([i16; 3], [i16; 3], bool) {
        self.measure(&from_rows(c), &v3(lin_acc_earth_g), &v3(extra_field_earth))
    }

    fn measure(&mut self, c: &M3, lin: &V3, extra_field: &V3) -> ([i16; 3], [i16; 3], bool) {
        let p = &self.params;
        let rng = &mut self.sensor;
        // Accelerometer, seed eq. 1/2 in g.
        let a_true = c * (V3::new(0.0, 0.0, 1.0) - lin);
        let a_out =
            p.accel_gain() * a_true + v3(p.accel.bias_g) + v3(rng.normal3()) * p.accel.noise_g;
        let accel = quantise(&a_out, p.accel.lsb_g, p.accel.full_scale_g);
        // Magnetometer, seed eq. 7.
        let mut b_body = c * (v3(p.field.ned()) + extra_field);
        // Spikes: a momentary extra field at the sensor, in body axes. Always draw the spike
        // variables so the stream does not depend on the spike fraction.
        let u = rng.uniform();
        let dir = v3(rng.unit_vector());
        let size = rng.uniform_range(p.spike_range[0], p.spike_range[1]) * p.field.strength;
        let spiked = u < p.spike_fraction;
        if spiked {
            b_body += dir * size;
        }
        let m_out = p.mag_gain() * (from_rows(&p.mag.soft_iron) * b_body + v3(p.mag.hard_iron))
            + v3(rng.normal3()) * p.mag.noise;
        let mag = quantise(&m_out, p.mag.lsb, p.mag.full_scale);
        (accel, mag, spiked)
    }

    #[allow(clippy::too_many_arguments)]
    fn sample(
        &mut self,
        t: f64,
        c: &M3,
        lin: &V3,
        extra: &V3,
        position: Option<u8>,
        still: bool,
        magnet: bool,
    ) -> Sample {
        let (accel, mag, spiked) = self.measure(c, lin, extra);
        Sample {
            t,
            accel,
            mag,
            position,
            still,
            mag_disturbed: spiked || magnet,
            pose: TruePose::from_m3(c),
        }
    }

    /// The seed's six stationary positions (Table 1), in order: gravity-positive reading along
    /// 1: +z (level), 2: −z (upside down), 3: +y (right side down), 4: −y (left side down),
    /// 5: +x (nose down), 6: −x (nose up); each rotated by a random heading and by the placement
    /// error if configured, with optional transitions between them.
    pub fn six_positions(&mut self, opts: &PositionOptions) -> Vec<Sample> {
        let dt = 1.0 / opts.rate_hz;
        let nominal = [
            (0.0, 0.0),
            (PI, 0.0),
            (PI / 2.0, 0.0),
            (-PI / 2.0, 0.0),
            (0.0, -PI / 2.0),
            (0.0, PI / 2.0),
        ];
        let mut out = Vec::new();
        let mut k_sample = 0usize;
        let mut prev: Option<M3> = None;
        for (idx, (roll, pitch)) in nominal.into_iter().enumerate() {
            let rng = &mut self.motion;
            let heading = if opts.random_heading {
                rng.uniform_range(0.0, 2.0 * PI)
            } else {
                0.0
            };
            let mut c = dcm_m3(roll, pitch, heading);
            if opts.placement_error_deg != 0.0 {
                c = math::random_rotation_by(rng, opts.placement_error_deg * DEG) * c;
            }
            if let (Some(c0), true) = (prev, opts.transition_s > 0.0) {
                let m = libm::round(opts.transition_s * opts.rate_hz) as usize;
                let v = math::log_so3(&(c * c0.transpose()));
                let mut hand = Ou3::new(&mut self.motion, opts.transition_lin_acc_g, 0.3, dt);
                for j in 0..m {
                    let s = (j + 1) as f64 / (m + 1) as f64;
                    let smooth = s * s * (3.0 - 2.0 * s);
                    let cj = math::exp_so3(&(v * smooth)) * c0;
                    let mut lin = hand.step(&mut self.motion) * libm::sin(PI * s);
                    if opts.jitter_g > 0.0 {
                        lin += v3(self.jitter.normal3()) * opts.jitter_g;
                    }
                    let t = k_sample as f64 * dt;
                    out.push(self.sample(t, &cj, &lin, &V3::zeros(), None, false, false));
                    k_sample += 1;
                }
            }
            let mut tremor = TremorState::new(&mut self.motion, opts.tremor, dt);
            for _ in 0..opts.samples_per_position {
                let (cj, mut lin) = tremor.apply(&mut self.motion, &c);
                if opts.jitter_g > 0.0 {
                    lin += v3(self.jitter.normal3()) * opts.jitter_g;
                }
                let t = k_sample as f64 * dt;
                let pos = Some(idx as u8 + 1);
                out.push(self.sample(t, &cj, &lin, &V3::zeros(), pos, true, false));
                k_sample += 1;
            }
            prev = Some(c);
        }
        out
    }

    /// A hand-held rotation dance: smooth random angular velocity (Ornstein-Uhlenbeck), hand
    /// linear acceleration, still pauses, the configured [`Coverage`] and optional magnet event.
    pub fn rotation_dance(&mut self, opts: &DanceOptions) -> Vec<Sample> {
        let dt = 1.0 / opts.rate_hz;
        let n = libm::round(opts.duration_s * opts.rate_hz).max(0.0) as usize;
        let (envelope, still) = self.motion_envelope(n, dt, opts);
        let rng = &mut self.motion;
        let w_sigma = opts.angular_rate_rms / libm::sqrt(3.0);
        let mut omega = Ou3::new(rng, w_sigma, opts.angular_tau_s, dt);
        let mut lin_acc = Ou3::new(rng, opts.lin_acc_g, opts.lin_tau_s, dt);
        let mut tremor = TremorState::new(rng, opts.pause_tremor, dt);
        let heading0 = rng.uniform_range(0.0, 2.0 * PI);
        let magnet = opts.magnet.map(|m| {
            let u0 = v3(rng.unit_vector());
            let axis = v3(rng.unit_vector());
            (m, u0, axis)
        });
        // Integrate a body rotation matrix; a step that would leave the allowed region is
        // refused and the motion bounces (random and steering parts reversed).
        let mut c = dcm_m3(0.0, 0.0, heading0);
        let mut guide = Guide::new(&opts.coverage, 6.0);
        let mut steer = V3::zeros();
        let steer_a = libm::exp(-dt / 0.5);
        let mut out = Vec::with_capacity(n);
        for k in 0..n {
            let t = k as f64 * dt;
            let env = envelope[k];
            let (mut extra, mut in_magnet) = (V3::zeros(), false);
            if let Some((m, u0, axis)) = &magnet {
                let s = (t - m.start_s) / m.duration_s;
                if (0.0..=1.0).contains(&s) && m.duration_s > 0.0 {
                    let w = libm::sin(PI * s);
                    let dir = math::axis_angle(axis, m.turn_rate * (t - m.start_s)) * u0;
                    extra = dir * (m.peak * w * w);
                    in_magnet = true;
                }
            }
            let (ct, tl) = tremor.apply(&mut self.motion, &c);
            let mut lin = lin_acc.step(&mut self.motion) * env + tl;
            if opts.jitter_g > 0.0 {
                lin += v3(self.jitter.normal3()) * opts.jitter_g;
            }
            out.push(self.sample(t, &ct, &lin, &extra, None, still[k], in_magnet));
            // Propagate.
            let mut w = omega.step(&mut self.motion) * env;
            if opts.guidance_rate > 0.0 {
                // Body-frame gravity d moves as d' = −ω × d; turning about −(d × u) moves it
                // towards the target u. Low-passed so it starts and turns smoothly.
                let d = c * V3::new(0.0, 0.0, 1.0);
                let u = guide.target(&d, dt * env);
                let axis = d.cross(&u);
                let an = math::norm(&axis);
                let want = if an > 1e-9 {
                    -axis * (opts.guidance_rate / an)
                } else {
                    V3::zeros()
                };
                steer = steer * steer_a + want * (1.0 - steer_a);
                w += steer * env;
            }
            // dC/dt = −[ω]× C, ω in body axes.
            let mut next = math::exp_so3(&(-w * dt)) * c;
            if k % 64 == 63 {
                next = math::orthonormalize(&next);
            }
            if allowed(&opts.coverage, &next) || !allowed(&opts.coverage, &c) {
                c = next;
            } else {
                omega.x = -omega.x;
                steer = -steer;
            }
        }
        out
    }

    /// Per-sample motion envelope in [0, 1] (0 while paused) and the still flags.
    fn motion_envelope(&mut self, n: usize, dt: f64, opts: &DanceOptions) -> (Vec<f64>, Vec<bool>) {
        let f = opts.pause_fraction.clamp(0.0, 0.9);
        let mut env = vec![1.0; n];
        let mut still = vec![false; n];
        if f <= 0.0 || n == 0 {
            return (env, still);
        }
        let rng = &mut self.motion;
        let total = n as f64 * dt;
        let mean_pause = opts.pause_mean_s.max(dt);
        let mean_move = mean_pause * (1.0 - f) / f;
        let ramp = 0.3f64;
        let mut t0 = 0.0;
        let mut moving = true;
        while t0 < total {
            let dur = if moving {
                mean_move * rng.uniform_range(0.5, 1.5)
            } else {
                mean_pause * rng.uniform_range(0.6, 1.4)
            };
            let t1 = t0 + dur;
            let k0 = libm::ceil(t0 / dt) as usize;
            let k1 = (libm::ceil(t1 / dt) as usize).min(n);
            let r = ramp.min(dur / 2.0);
            for k in k0..k1 {
                let t = k as f64 * dt;
                if moving {
                    // Start the dance already moving; ramp down into and up out of pauses.
                    let up = if t0 == 0.0 { 1.0 } else { (t - t0) / r };
                    env[k] = up.min((t1 - t) / r).clamp(0.0, 1.0);
                } else {
                    env[k] = 0.0;
                    still[k] = true;
                }
            }
            t0 = t1;
            moving = !moving;
        }
        (env, still)
    }

    /// Static shots at the given true poses, each recorded per `shot` (times run on across shots).
    pub fn static_poses(&mut self, poses: &[TruePose], shot: &ShotOptions) -> Vec<TestPose> {
        let dt = 1.0 / shot.rate_hz;
        let mut k = 0usize;
        poses
            .iter()
            .map(|truth| {
                let c = from_rows(&truth.dcm());
                let mut tremor = TremorState::new(&mut self.motion, shot.tremor, dt);
                let samples = (0..shot.samples)
                    .map(|_| {
                        let (cj, lin) = tremor.apply(&mut self.motion, &c);
                        let t = k as f64 * dt;
                        k += 1;
                        self.sample(t, &cj, &lin, &V3::zeros(), None, true, false)
                    })
                    .collect();
                TestPose {
                    truth: *truth,
                    samples,
                }
            })
            .collect()
    }

    /// Static test poses with |roll| ≤ max_roll, |pitch| ≤ max_pitch (uniform) and headings
    /// spread over 360° (stratified), with their true roll, pitch and heading.
    pub fn test_poses(&mut self, opts: &TestPoseOptions) -> Vec<TestPose> {
        let rng = &mut self.motion;
        let n = opts.count.max(1) as f64;
        let poses: Vec<TruePose> = (0..opts.count)
            .map(|i| {
                let heading = (i as f64 + rng.uniform()) * 360.0 / n;
                let roll = rng.uniform_range(-opts.max_roll_deg, opts.max_roll_deg);
                let pitch = rng.uniform_range(-opts.max_pitch_deg, opts.max_pitch_deg);
                TruePose::new(roll, pitch, heading)
            })
            .collect();
        self.static_poses(&poses, &opts.shot)
    }

    /// A roll run: `shots` static shots rotating about body x while the x axis keeps pointing
    /// at (heading_deg, pitch_deg); roll k·360/shots, wrapped to (−180, 180]. The true heading is
    /// the same in every shot.
    pub fn roll_run(
        &mut self,
        shots: usize,
        pitch_deg: f64,
        heading_deg: f64,
        shot: &ShotOptions,
    ) -> Vec<TestPose> {
        let poses: Vec<TruePose> = (0..shots)
            .map(|k| {
                let mut roll = k as f64 * 360.0 / shots as f64;
                if roll > 180.0 {
                    roll -= 360.0;
                }
                TruePose::new(roll, pitch_deg, heading_deg.rem_euclid(360.0))
            })
            .collect();
        self.static_poses(&poses, shot)
    }

    /// A level turn: `shots` static shots on a level table at headings
    /// start_heading_deg + k·360/shots.
    pub fn level_turn(
        &mut self,
        shots: usize,
        start_heading_deg: f64,
        shot: &ShotOptions,
    ) -> Vec<TestPose> {
        let poses: Vec<TruePose> = (0..shots)
            .map(|k| {
                let h = (start_heading_deg + k as f64 * 360.0 / shots as f64).rem_euclid(360.0);
                TruePose::new(0.0, 0.0, h)
            })
            .collect();
        self.static_poses(&poses, shot)
    }
}

/// The gravity-positive acceleration (g) a still device reads at `pose` (closed form helper for
/// tests and scoring): C·(0, 0, 1).
pub fn gravity_body(pose: &TruePose) -> [f64; 3] {
    arr(&(from_rows(&pose.dcm()) * V3::new(0.0, 0.0, 1.0)))
}
