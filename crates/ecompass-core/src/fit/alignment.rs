//! Aligning the sensors to the device's own axes from rotation runs: rolls about the pointing
//! axis (body x) at one fixed target, and turns about body z on a level surface.
//!
//! The six positions align the accelerometer to the device's faces only when the faces are flat,
//! square to the board and placed exactly; the dip constraint aligns the magnetometer to the
//! accelerometer, not to the device; the |A| = 1 g sphere fit leaves the accelerometer's rotation
//! free altogether. A handheld pointer, a survey instrument, a board in a curved enclosure or a
//! robot pins its body axes instead by turning about one of them:
//!
//! - **Roll run** ([`RunKind::Roll`]): aim the device at one fixed target (a mark on a wall, a
//!   survey station) and take shots while rolling it about its pointing axis, body x, to several
//!   roll angles (ideally 6-8 spread over the whole turn; keep the aim while rolling: a sighting
//!   tube, a laser spot or a V-block helps). The direction of body x in the world does not change.
//! - **Level turn** ([`RunKind::Level`]): set the device flat on a table and take shots at several
//!   headings, turning it about body z without lifting it. The direction of body z in the world
//!   (the table normal) does not change; if the table is level, roll and pitch do not change.
//!
//! [`fit_runs`] takes calibrated `(a, m)` pairs (after the per-sensor calibrations) with a run
//! label and finds one rotation `R`, applied to both sensors' outputs (`A' = R·A`, `M' = R·M`),
//! that makes body x the axis of the roll runs and body z the axis of the level turns, plus,
//! where the runs and the dip allow, the residual rotation `Q` of the magnetometer against the
//! accelerometer. Both compose into the 12-parameter models (`docs/DESIGN.md`, *Models*;
//! [`RunAlignment::apply`]: `P_a' = R·P_a`, `P0_a' = R·P0_a`, `P_m' = R·Q·P_m`), so firmware
//! needs nothing new. The calibration pipeline ([`session`](crate::fit::session)) runs it after
//! the per-sensor fits, for sessions and for static shots
//! ([`calibrate_shots`](crate::fit::session::calibrate_shots)).
//!
//! ## When to use runs
//! - The device's axes are not faces you can lay flat and square (a pointer, a survey instrument,
//!   a board in a curved enclosure, a robot): runs replace the six positions for the rotation.
//! - Only static shots are possible, a few dozen of them:
//!   [`calibrate_shots`](crate::fit::session::calibrate_shots).
//! - After any calibration ([`calibrate`](crate::fit::session::calibrate) does it for the
//!   samples in runs),
//!   when the heading of a pointing axis matters: apply both calibrations to the run samples,
//!   call [`fit_runs`], and [`RunAlignment::apply`] the result to the calibration.
//!
//! Not needed when exact six positions on flat, square faces define the body axes, and of no use
//! for roll alone: a roll run fixes body x (heading and pitch), not the roll zero; a level turn
//! fixes the roll and pitch zero, not the heading reference. In the samples CSV, rows with the same
//! non-empty `run` id form one run (the CLI maps the ids to [`Run`]s and marks level turns).
//!
//! ## The math
//! For a calibrated shot let `d = a/|a|` (down, the accelerometer being gravity-positive) and
//! `m` the magnetometer vector, both in the *sensor* frame. The local north-east-down triad in
//! sensor coordinates is `e = d × m / |d × m|`, `n = e × d`, and `T = [nᵀ; eᵀ; dᵀ]` maps sensor
//! coordinates to world (NED) coordinates. If `u` is a body axis expressed in the sensor frame,
//! its world direction at shot `i` is `T_i·u`; its heading is `atan2(w_E, w_N)` and its
//! inclination `−asin(w_D)` (the pitch, for body x).
//!
//! Within run `k` that direction is constant, `T_i·u = w_k`. Least squares over `u` (unit) and the
//! free `w_k`: for fixed `u` the best `w_k` is the weighted mean of `T_i·u`, leaving
//!
//! ```text
//! cost(u) = Σ_k uᵀ M_k u,    M_k = Σ_i w_i (T_i − T̄_k)ᵀ(T_i − T̄_k) = W_k·I − S_kᵀS_k / W_k
//! ```
//!
//! with `S_k = Σ_i w_i T_i` and `W_k = Σ_i w_i` (`T_iᵀT_i = I`): nine sums per run, one pass.
//! The axis is the eigenvector of the smallest eigenvalue of `Σ_k M_k` (over the runs about the
//! same body axis), with the sign that keeps it near the nominal axis. For a pure rotation about
//! `u` by angles `γ_i`, `T_i = T_0·Rot_u(γ_i)ᵀ` and the eigenvalues of `M_k / W_k` are exactly
//! `0` (along `u`) and `1 − ρ²` twice, `ρ = |Σ w_i e^{iγ_i}| / W_k` the mean resultant length
//! of the roll angles. So each run says, by itself:
//! - its own axis (the smallest eigenvector of `M_k`), and the angle from the nominal axis to it
//!   ([`RunReport::own_angle`], "the rotation this run finds");
//! - how much it rotated: `√(λ₂/W)` is the RMS chord of the roll angles about their mean, reported
//!   as the angle `2·asin(√(λ₂/W)/2)` ([`RunReport::roll_spread`]: 60° for shots spread evenly
//!   over a whole turn, about span/√12 for a partial sweep);
//! - how consistent it is: `√(λ₁/W)` is the RMS scatter of the axis' world direction with the
//!   best axis for this run alone ([`RunReport::own_scatter`]): noise plus whatever is not a
//!   rotation about one axis (aim lost, a magnet nearby).
//!
//! With roll runs only, `R` is the smallest rotation taking the fitted `u_x` to `x`: heading and
//! pitch (which depend on body x only) are then aligned, the roll zero stays as it was. With
//! level turns only, `R` takes `u_z` to `z` (roll and pitch zero aligned, heading as it was).
//! With both, a weighted Procrustes of the two axes starts a Gauss-Newton on the whole cost.
//!
//! For a level turn `T_i·u_z` is the table normal: the method does not need the table to be
//! level (a tilted table only makes `w_k` non-vertical, reported as [`RunReport::table_tilt`]).
//!
//! **Residual misalignment.** A small rotation `φ` of the magnetometer (`m ← exp([φ]×)·m`) turns
//! the triad about `d` by `δα = gᵢ·φ`, `gᵢ = d − (d·m)·m_h/|m_h|²` (`m_h` the horizontal part of
//! `m`), which moves every world direction by `−δα·(e_D × w)`: the heading of body x changes
//! with the roll angle. Within a roll run that change is observable for the components of `φ`
//! across body x; a level turn sees (weakly) those across body z; the dip `d·m̂ = sin δ` over all
//! samples (free shots included) sees the rest. [`fit_runs`] minimises, by Gauss-Newton over the
//! rotation `R` (3 parameters, less the one the runs leave free), `φ` (3) and `sin δ` (1), with
//! the per-run means eliminated (variable projection: centring within each run),
//!
//! ```text
//! Σ_runs Σ_i w_i |T_i(φ)·Rᵀe_k − w̄_k|²  +  dip_weight · Σ_all w_i ((d_i·m̂_i(φ) − sin δ) / cos δ)²
//! ```
//!
//! both terms in radians. The run Jacobian is `[T_i Rᵀ[e_k]×, 0, −(e_D × w_i) g_iᵀ]`, the dip one
//! `[0, −1/cos δ, (m̂_i × d_i)ᵀ/cos δ]`. `φ` is estimated only along the eigenvectors of its Schur
//! complement in the normal matrix whose `3·λ / trace(H_φφ)` ≥ [`AlignOptions::min_observability`]
//! (all three with the dip of varied shots; the two across body x from roll runs alone); the
//! other components stay zero and the report says how many were estimated.
//!
//! ## Refusals
//! A run is refused, with the reason ([`RunRefusal`]), when it has fewer than
//! [`AlignOptions::min_shots`] shots, rotated less than [`AlignOptions::min_roll_spread`], scatters
//! more than [`AlignOptions::max_scatter`] about its own best axis (inconsistent: not one axis),
//! turned about an axis more than [`AlignOptions::max_axis_angle`] from the nominal one (wrong
//! axis, or wrong axis map), is a level turn on a surface tilted more than
//! [`AlignOptions::max_level_tilt`], or mixes run kinds under one id. After the joint fit a run
//! whose scatter exceeds `max_scatter` disagrees with the others and is refused, and the fit is
//! repeated without it (the worst first).
//!
//! ## Error bounds and cost
//! - Axis: with `σ` the per-shot angular noise of the triad (accelerometer tilt noise and
//!   magnetometer heading noise combined), the axis error is about `σ / √(Σ_k λ₂,k)` radians,
//!   i.e. `σ/√N` for `N` shots spread evenly over whole turns: 0.1° of noise and 16 shots give
//!   0.025°. A partial sweep of span `s` degrades it by `√12/s`.
//! - Headings of body x depend on its direction only: an axis error `ε` moves the heading by up
//!   to `ε / cos(inclination)`; the roll zero (left free by roll runs) does not enter.
//! - Numerics: `M_k` is formed as `W·I − SᵀS/W`, which loses `λ₁` (of order `W·σ²`) to
//!   cancellation in f32, but the eigenvector depends on the gap `λ₂ − λ₁ ≈ W·(1 − ρ²)` and is good
//!   to about `ε/(1 − ρ²)` radians. The Gauss-Newton residuals are taken about the previous pass'
//!   run means, so the gradients keep their digits; the normal matrix (7×7) is Jacobi-scaled and
//!   solved by Cholesky (checked). Spreads are accumulated about each run's first shot.
//! - Memory: fixed, [`MAX_RUNS`] runs of about 40 numbers each; no heap. Passes over the samples:
//!   one for the sums, one per Gauss-Newton iteration (typically 2-4, at most
//!   [`AlignOptions::max_iterations`], repeated per refused disagreeing run), one for the report
//!   (run samples only). Per sample and pass: three square roots, one division, about 150
//!   multiply-adds for a run sample and 30 for a free one (which is skipped once the
//!   misalignment is known not to be estimated). 300,000 samples take about 20 ms in f32 on a
//!   host core (release).
//!
//! ## Example
//! A sensor frame rotated 2° off the device about the y axis; one roll run of eight shots
//! pointing north-east and 20° up, synthesised from the equations of `docs/DESIGN.md` (*Frames
//! and signs*):
//! ```
//! use ecompass_core::fit::alignment::{fit_runs, AlignOptions, Run, RunKind, RunSample};
//! use ecompass_core::{Matrix3, Vector3};
//! use nalgebra::Rotation3;
//!
//! let off = Rotation3::from_axis_angle(&Vector3::y_axis(), 2f64.to_radians());
//! let dip = 66f64.to_radians();
//! let (pitch, heading) = (20f64.to_radians(), 45f64.to_radians());
//! let run = Run { id: 1, kind: RunKind::Roll };
//! let shots: Vec<RunSample<f64>> = (0..8)
//!     .map(|k| {
//!         let roll = k as f64 * std::f64::consts::TAU / 8.0;
//!         // C = Rγ·Rρ·Rψ maps earth (NED) vectors into the body frame.
//!         let c = Rotation3::from_axis_angle(&Vector3::x_axis(), -roll)
//!             * Rotation3::from_axis_angle(&Vector3::y_axis(), -pitch)
//!             * Rotation3::from_axis_angle(&Vector3::z_axis(), -heading);
//!         let a = off * c * Vector3::z();
//!         let m = off * c * Vector3::new(dip.cos(), 0.0, dip.sin());
//!         RunSample::new(a, m, Some(run))
//!     })
//!     .collect();
//! let fit = fit_runs(shots.as_slice(), &AlignOptions::default()).unwrap();
//! // Body x is recovered: R maps the sensor's view of body x back onto x.
//! let x = fit.rotation * off.into_inner() * Vector3::x();
//! assert!((x - Vector3::x()).norm() < 1e-9);
//! let report = fit.runs.get(1).unwrap();
//! assert!(report.before.heading.to_degrees() > 1.0); // the sensor's x wobbles by ±2°
//! assert!(report.after.heading.to_degrees() < 1e-6);
//! ```

use crate::fit::procrustes::{rotation_angle, Procrustes};
use crate::fit::Source;
use crate::{c, degrees, radians, AccelCalibration, Calibration, MagCalibration, Real};
use core::fmt;
use nalgebra::{Matrix3, Rotation3, SMatrix, SVector, Vector3};

/// Largest number of runs [`fit_runs`] holds.
pub const MAX_RUNS: usize = 16;

/// How a run was taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RunKind {
    /// Rolled about the pointing axis, body x, while aimed at one fixed target.
    Roll,
    /// Turned about body z while resting on a (nominally level) surface.
    Level,
}

impl RunKind {
    /// The body axis the run turns about: x for a roll run, z for a level turn.
    pub fn axis<T: Real>(self) -> Vector3<T> {
        match self {
            RunKind::Roll => Vector3::x(),
            RunKind::Level => Vector3::z(),
        }
    }

    /// `"roll"` or `"level"`.
    pub const fn name(self) -> &'static str {
        match self {
            RunKind::Roll => "roll",
            RunKind::Level => "level",
        }
    }
}

impl fmt::Display for RunKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A run label: samples with the same `id` belong to one run of kind `kind`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Run {
    /// The run's id (the CLI maps the CSV's `run` strings to ids).
    pub id: u8,
    /// How it was taken.
    pub kind: RunKind,
}

/// One calibrated sample or shot: accelerometer (gravity-positive, any scale) and magnetometer
/// (any scale) in the sensor frame, a weight, and the run it belongs to (`None`: a free shot,
/// used only for the dip constraint of the residual misalignment).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunSample<T> {
    /// Calibrated accelerometer vector.
    pub accel: Vector3<T>,
    /// Calibrated magnetometer vector.
    pub mag: Vector3<T>,
    /// Weight ≥ 0 (1 for equal shots; a stillness weight for continuous samples).
    pub weight: T,
    /// The run, or `None` for a free shot.
    pub run: Option<Run>,
}

impl<T: Real> RunSample<T> {
    /// A sample of weight 1.
    pub fn new(accel: Vector3<T>, mag: Vector3<T>, run: Option<Run>) -> Self {
        RunSample {
            accel,
            mag,
            weight: T::one(),
            run,
        }
    }
}

/// A set of run samples that [`fit_runs`] may visit several times, in the same order each time:
/// any [`Source`] of them (a slice, or raw samples calibrated on the fly with
/// [`Source::map`]).
pub trait RunSamples<T>: Source<Item = RunSample<T>> {}

impl<T, S: Source<Item = RunSample<T>> + ?Sized> RunSamples<T> for S {}

/// Settings of [`fit_runs`]. Angles in radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlignOptions<T> {
    /// Fewest shots (samples) in a run (default 4).
    pub min_shots: usize,
    /// Smallest [`RunReport::roll_spread`] (default 10°: a sweep of about 35°, or shots at three
    /// roll angles 25° apart; 60° is a whole turn).
    pub min_roll_spread: T,
    /// Largest RMS scatter of a run's axis direction, about the run's own best axis and under
    /// the joint fit (default 2°).
    pub max_scatter: T,
    /// Largest angle between a run's own axis and the nominal body axis (default 20°: more means
    /// a roll about another axis, or a wrong axis map).
    pub max_axis_angle: T,
    /// Largest tilt of the surface of a level turn (default 5°).
    pub max_level_tilt: T,
    /// Estimate the residual magnetometer-to-accelerometer rotation (default `true`).
    pub misalignment: bool,
    /// Smallest observability of that rotation for it to be estimated (default 0.05).
    pub min_observability: T,
    /// Weight of the dip residuals against the run residuals (default 1: both in radians).
    pub dip_weight: T,
    /// Samples whose gravity and field are closer than this angle are skipped (default 6°: the
    /// heading is undefined there).
    pub min_field_angle: T,
    /// Bound on the Gauss-Newton iterations of one fit (default 20).
    pub max_iterations: u32,
    /// Convergence: the last step rotated by less than this (default `max(1e-9, 100·ε)` rad).
    pub tolerance: T,
}

impl<T: Real> Default for AlignOptions<T> {
    fn default() -> Self {
        AlignOptions {
            min_shots: 4,
            min_roll_spread: radians(c(10.0)),
            max_scatter: radians(c(2.0)),
            max_axis_angle: radians(c(20.0)),
            max_level_tilt: radians(c(5.0)),
            misalignment: true,
            min_observability: c(0.05),
            dip_weight: T::one(),
            min_field_angle: radians(c(6.0)),
            max_iterations: 20,
            tolerance: c::<T>(1e-9).max(T::default_epsilon() * c(100.0)),
        }
    }
}

/// Why a run was not used.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RunRefusal<T> {
    /// Samples of this id carry both kinds.
    MixedKinds,
    /// Too few shots.
    TooFewShots {
        /// Shots in the run (valid ones).
        shots: usize,
        /// Required ([`AlignOptions::min_shots`]).
        needed: usize,
    },
    /// Not rotated enough about one axis.
    TooLittleRotation {
        /// [`RunReport::roll_spread`], radians.
        spread: T,
        /// Required ([`AlignOptions::min_roll_spread`]).
        needed: T,
    },
    /// The run's axis does not keep one direction even with its own best axis.
    Inconsistent {
        /// RMS scatter, radians.
        scatter: T,
        /// Limit ([`AlignOptions::max_scatter`]).
        limit: T,
    },
    /// The run turned about an axis far from the nominal one.
    WrongAxis {
        /// Angle from the nominal axis, radians.
        angle: T,
        /// Limit ([`AlignOptions::max_axis_angle`]).
        limit: T,
    },
    /// A level turn on a surface that is not level.
    NotLevel {
        /// Tilt of the surface, radians.
        tilt: T,
        /// Limit ([`AlignOptions::max_level_tilt`]).
        limit: T,
    },
    /// Consistent by itself, but not with the other runs under one rotation.
    Disagrees {
        /// RMS scatter under the joint fit, radians.
        scatter: T,
        /// Limit ([`AlignOptions::max_scatter`]).
        limit: T,
    },
}

impl<T: Real + fmt::Display> fmt::Display for RunRefusal<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            RunRefusal::MixedKinds => f.write_str("mixes roll and level samples under one run id"),
            RunRefusal::TooFewShots { shots, needed } => {
                write!(f, "too short: {shots} shots, need at least {needed}")
            }
            RunRefusal::TooLittleRotation { spread, needed } => write!(
                f,
                "not rotated enough about one axis: roll spread {:.1}° RMS, need {:.1}° \
                 (spread the shots over the whole turn)",
                degrees(spread),
                degrees(needed)
            ),
            RunRefusal::Inconsistent { scatter, limit } => write!(
                f,
                "inconsistent: the axis scatters by {:.2}° RMS even about its own best fit \
                 (limit {:.2}°): aim lost, rotated about another axis, or a magnet nearby",
                degrees(scatter),
                degrees(limit)
            ),
            RunRefusal::WrongAxis { angle, limit } => write!(
                f,
                "turned about an axis {:.1}° from the nominal one (limit {:.1}°): another axis, \
                 or a wrong axis map",
                degrees(angle),
                degrees(limit)
            ),
            RunRefusal::NotLevel { tilt, limit } => write!(
                f,
                "the surface is tilted by {:.1}° (limit {:.1}°)",
                degrees(tilt),
                degrees(limit)
            ),
            RunRefusal::Disagrees { scatter, limit } => write!(
                f,
                "disagrees with the other runs: {:.2}° RMS scatter under the joint fit \
                 (limit {:.2}°)",
                degrees(scatter),
                degrees(limit)
            ),
        }
    }
}

/// Spreads over the shots of one run, sample standard deviations (n − 1) in radians, about the
/// run's mean; 0 for a single shot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spread<T> {
    /// Heading of body x. Constant in a roll run (meaningless in a level turn, which turns it;
    /// large near vertical, where the heading is undefined).
    pub heading: T,
    /// Inclination of body x (its elevation, i.e. the pitch). Constant in both kinds of run.
    pub inclination: T,
    /// Roll, `atan2(a_y, a_z)`. Constant in a level turn on a level surface (a roll run turns it).
    pub roll: T,
    /// The run axis' world direction (body x for a roll run, z for a level turn): RMS angle about
    /// its mean, the norm of the per-component standard deviations. Defined at any attitude.
    pub direction: T,
    /// Circular mean heading of body x, radians in `[0, 2π)`.
    pub mean_heading: T,
    /// Mean inclination of body x, radians.
    pub mean_inclination: T,
}

/// What one run says and what became of it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunReport<T> {
    /// The run.
    pub run: Run,
    /// Valid samples in it.
    pub shots: usize,
    /// Their total weight.
    pub weight: T,
    /// How much the run rotated about its axis: `2·asin(√(λ₂/W)/2)`, radians (60° for shots
    /// spread evenly over whole turns, about span/√12 for a partial sweep).
    pub roll_spread: T,
    /// The run's own axis in the sensor frame (unit), before alignment.
    pub own_axis: Vector3<T>,
    /// Angle from the nominal body axis to `own_axis`, radians: the rotation this run alone finds.
    pub own_angle: T,
    /// RMS scatter of the axis direction about this run's own best axis, radians.
    pub own_scatter: T,
    /// RMS scatter of the axis direction under the joint fit, radians (the population RMS, as
    /// minimised; `own_scatter` when the run was not fitted).
    pub scatter: T,
    /// Level turns: the tilt of the surface (angle from the vertical to the axis' mean world
    /// direction, the surface normal).
    pub table_tilt: Option<T>,
    /// Spreads with the input calibration.
    pub before: Spread<T>,
    /// Spreads with the alignment applied.
    pub after: Spread<T>,
    /// Why the run was not used, if it was not.
    pub refusal: Option<RunRefusal<T>>,
}

impl<T: Real> RunReport<T> {
    /// `true` when the run was used.
    pub fn used(&self) -> bool {
        self.refusal.is_none()
    }
}

impl<T: Real + fmt::Display> fmt::Display for RunReport<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let deg = |x: T| degrees(x);
        write!(
            f,
            "run {} ({}, {} shots, roll spread {:.1}°): ",
            self.run.id,
            self.run.kind,
            self.shots,
            deg(self.roll_spread)
        )?;
        match self.run.kind {
            RunKind::Roll => write!(
                f,
                "heading spread {:.2}° → {:.2}°, inclination {:.2}° → {:.2}° (body x at {:.1}°, {:+.1}°)",
                deg(self.before.heading),
                deg(self.after.heading),
                deg(self.before.inclination),
                deg(self.after.inclination),
                deg(self.after.mean_heading),
                deg(self.after.mean_inclination)
            )?,
            RunKind::Level => write!(
                f,
                "roll spread {:.2}° → {:.2}°, pitch {:.2}° → {:.2}°",
                deg(self.before.roll),
                deg(self.after.roll),
                deg(self.before.inclination),
                deg(self.after.inclination)
            )?,
        }
        write!(f, "; this run alone: {:.2}°", deg(self.own_angle))?;
        if let Some(tilt) = self.table_tilt {
            write!(f, ", surface tilt {:.2}°", deg(tilt))?;
        }
        if let Some(refusal) = &self.refusal {
            write!(f, " — REFUSED: {refusal}")?;
        }
        Ok(())
    }
}

/// The per-run reports, in the order the runs first appeared.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunReports<T> {
    reports: [Option<RunReport<T>>; MAX_RUNS],
}

impl<T: Real> RunReports<T> {
    /// All runs.
    pub fn iter(&self) -> impl Iterator<Item = &RunReport<T>> + '_ {
        self.reports.iter().flatten()
    }

    /// The report of run `id`.
    pub fn get(&self, id: u8) -> Option<&RunReport<T>> {
        self.iter().find(|r| r.run.id == id)
    }

    /// Number of runs.
    pub fn len(&self) -> usize {
        self.iter().count()
    }

    /// `true` when there are no runs.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Number of runs used.
    pub fn used(&self) -> usize {
        self.iter().filter(|r| r.used()).count()
    }

    /// The median of the heading spreads of body x after alignment over the roll runs used
    /// (radians; `None` without one).
    pub fn median_heading_spread(&self) -> Option<T> {
        let mut values = [T::zero(); MAX_RUNS];
        let mut n = 0usize;
        for r in self
            .iter()
            .filter(|r| r.used() && r.run.kind == RunKind::Roll)
        {
            if let Some(slot) = values.get_mut(n) {
                *slot = r.after.heading;
                n += 1;
            }
        }
        let used = values.get_mut(..n)?;
        if used.is_empty() {
            return None;
        }
        used.sort_unstable_by(|a, b| a.partial_cmp(b).unwrap_or(core::cmp::Ordering::Equal));
        let mid = n / 2;
        let upper = *used.get(mid)?;
        if n % 2 == 1 {
            Some(upper)
        } else {
            Some((*used.get(mid - 1)? + upper) * c(0.5))
        }
    }
}

impl<T: Real + fmt::Display> fmt::Display for RunReports<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for r in self.iter() {
            writeln!(f, "  {r}")?;
        }
        Ok(())
    }
}

/// Which body axes the runs determined.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Determined {
    /// Roll runs only: body x (heading and pitch); the roll zero is as before.
    BodyX,
    /// Level turns only: body z (roll and pitch zero); the heading reference is as before.
    BodyZ,
    /// Both: the whole rotation.
    Full,
}

impl fmt::Display for Determined {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Determined::BodyX => {
                "body x from roll runs (heading and pitch; the roll zero is not determined)"
            }
            Determined::BodyZ => {
                "body z from level turns (roll and pitch zero; the heading reference is not determined)"
            }
            Determined::Full => "body x from roll runs and body z from level turns",
        })
    }
}

/// The residual magnetometer-to-accelerometer rotation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ResidualMisalignment<T> {
    /// Estimated: `Q` is applied to the magnetometer before `R`.
    Estimated {
        /// Its angle, radians.
        angle: T,
        /// The observability of its weakest estimated direction, in [0, 1].
        observability: T,
        /// How many of its three components were observable and estimated (3 with the dip of
        /// varied shots; 2 from roll runs alone, the one about body x staying zero).
        components: u8,
    },
    /// Not observable from these runs and samples in any direction; `Q = I`.
    Unobservable {
        /// The best observability found.
        observability: T,
        /// The minimum ([`AlignOptions::min_observability`]).
        required: T,
    },
    /// Not asked for ([`AlignOptions::misalignment`] is off).
    Disabled,
}

/// Why [`fit_runs`] found no rotation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AlignError<T> {
    /// No sample carries a run label.
    NoRuns,
    /// More distinct run ids than [`MAX_RUNS`].
    TooManyRuns,
    /// Every run was refused; the reports say why.
    NoUsableRun(RunReports<T>),
    /// The Gauss-Newton iterations did not converge.
    NotConverged {
        /// The last step, radians.
        last_step: T,
    },
    /// A decomposition failed or produced a non-finite value.
    Numerical,
}

impl<T: Real + fmt::Display> fmt::Display for AlignError<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            AlignError::NoRuns => f.write_str("no sample belongs to a run"),
            AlignError::TooManyRuns => write!(f, "more than {MAX_RUNS} runs"),
            AlignError::NoUsableRun(reports) => {
                writeln!(f, "no usable run:")?;
                write!(f, "{reports}")
            }
            AlignError::NotConverged { last_step } => write!(
                f,
                "the alignment fit did not converge (last step {:.5}°)",
                degrees(*last_step)
            ),
            AlignError::Numerical => f.write_str("the alignment fit failed numerically"),
        }
    }
}

/// The rotation found by [`fit_runs`], with the per-run reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunAlignment<T> {
    /// `R`: sensor frame → body frame, applied to both sensors (`A' = R·A`, `M' = R·Q·M`).
    pub rotation: Matrix3<T>,
    /// The angle of `R`, radians.
    pub angle: T,
    /// The unit axis of `R` (zero for the identity).
    pub axis: Vector3<T>,
    /// Which body axes the runs pinned.
    pub determined: Determined,
    /// `Q`: the residual rotation of the magnetometer into the accelerometer frame (sensor
    /// frame), applied before `R`; the identity unless estimated.
    pub mag_rotation: Matrix3<T>,
    /// What became of the residual misalignment.
    pub misalignment: ResidualMisalignment<T>,
    /// The dip fitted with it (radians), when estimated.
    pub dip: Option<T>,
    /// The runs.
    pub runs: RunReports<T>,
    /// Free samples (no run) seen.
    pub free_samples: usize,
    /// Samples skipped (non-finite, zero weight, or field within
    /// [`AlignOptions::min_field_angle`] of gravity).
    pub skipped: usize,
    /// Gauss-Newton passes over the samples, all fits included.
    pub iterations: u32,
}

impl<T: Real> RunAlignment<T> {
    /// The angle of `R` in degrees.
    pub fn angle_deg(&self) -> T {
        degrees(self.angle)
    }

    /// The angle of `Q` in degrees (0 when not estimated).
    pub fn misalignment_deg(&self) -> T {
        match self.misalignment {
            ResidualMisalignment::Estimated { angle, .. } => degrees(angle),
            _ => T::zero(),
        }
    }

    /// The aligned calibration: `P_a' = R·P_a`, `P0_a' = R·P0_a`, `P_m' = R·Q·P_m` (the hard-iron
    /// offset is unchanged); the reference dip is replaced by the fitted one when estimated.
    pub fn apply(&self, calibration: &Calibration<T>) -> Calibration<T> {
        let r = self.rotation;
        let accel = AccelCalibration::from_parts(
            &(r * calibration.accel.matrix()),
            &(r * calibration.accel.offset()),
        );
        let mag = MagCalibration::from_parts(
            &(r * self.mag_rotation * calibration.mag.matrix()),
            &calibration.mag.offset(),
        );
        let mut out = Calibration::new(accel, mag);
        out.reference = calibration.reference.map(|mut reference| {
            if let Some(dip) = self.dip {
                reference.dip = dip;
            }
            reference
        });
        out
    }
}

impl<T: Real + fmt::Display> fmt::Display for RunAlignment<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "run alignment: {}", self.determined)?;
        writeln!(
            f,
            "  rotation {:.3}° about ({:.3}, {:.3}, {:.3})",
            self.angle_deg(),
            self.axis.x,
            self.axis.y,
            self.axis.z
        )?;
        match self.misalignment {
            ResidualMisalignment::Estimated {
                angle,
                observability,
                components,
            } => writeln!(
                f,
                "  residual magnetometer misalignment {:.3}° ({components} of 3 components, observability {:.2})",
                degrees(angle),
                observability
            )?,
            ResidualMisalignment::Unobservable {
                observability,
                required,
            } => writeln!(
                f,
                "  residual magnetometer misalignment not observable (observability {observability:.3}, need {required:.3})"
            )?,
            ResidualMisalignment::Disabled => {}
        }
        if let Some(median) = self.runs.median_heading_spread() {
            writeln!(
                f,
                "  median heading spread of body x over the roll runs {:.2}°",
                degrees(median)
            )?;
        }
        write!(f, "{}", self.runs)
    }
}

// ---------------------------------------------------------------------------------------------
// Geometry helpers
// ---------------------------------------------------------------------------------------------

/// The sensor→world (NED) triad of a shot and the heading sensitivity `g` of its magnetometer.
struct Triad<T> {
    /// Rows n, e, d (sensor coordinates): `world = t · sensor`.
    t: Matrix3<T>,
    /// Down, unit (sensor frame).
    d: Vector3<T>,
    /// Unit magnetometer vector.
    m: Vector3<T>,
    /// `d − (d·m)·m_h/|m_h|²`: a rotation φ of the magnetometer turns the triad by `g·φ` about d.
    g: Vector3<T>,
}

fn triad<T: Real>(a: &Vector3<T>, m: &Vector3<T>, min_sin: T) -> Option<Triad<T>> {
    let (an, mn) = (a.norm(), m.norm());
    if !(an.is_finite() && mn.is_finite() && an > T::zero() && mn > T::zero()) {
        return None;
    }
    let d = a / an;
    let mu = m / mn;
    let dm = d.dot(&mu);
    let mh = mu - d * dm;
    let h2 = mh.norm_squared();
    if !(h2 > min_sin * min_sin) {
        return None;
    }
    let east = d.cross(&mu) / h2.sqrt();
    let north = east.cross(&d);
    let t = Matrix3::from_rows(&[north.transpose(), east.transpose(), d.transpose()]);
    let g = d - mh * (dm / h2);
    Some(Triad { t, d, m: mu, g })
}

use crate::fit::rotation::{angle_axis, angle_between, eigen_sorted, exp_so3, skew, wrap_pi};

// ---------------------------------------------------------------------------------------------
// First pass: per-run sums
// ---------------------------------------------------------------------------------------------

#[derive(Debug, Clone, Copy)]
struct Slot<T> {
    run: Run,
    mixed: bool,
    count: usize,
    weight: T,
    /// Σ w T_i.
    sum_t: Matrix3<T>,
    /// Σ w d_i.
    sum_d: Vector3<T>,
}

/// Run id → slot index (255: none).
struct Index([u8; 256]);

impl Index {
    fn get(&self, id: u8) -> Option<usize> {
        match self.0.get(usize::from(id)) {
            Some(&i) if (i as usize) < MAX_RUNS => Some(i as usize),
            _ => None,
        }
    }
}

struct First<T> {
    slots: [Option<Slot<T>>; MAX_RUNS],
    index: Index,
    free: usize,
    skipped: usize,
    /// Σ w (d·m̂) and Σ w over all valid samples: the start of sin δ.
    dip_sum: T,
    dip_weight: T,
}

fn valid_weight<T: Real>(w: T) -> bool {
    w.is_finite() && w > T::zero()
}

fn first_pass<T: Real, S: RunSamples<T> + ?Sized>(
    samples: &S,
    min_sin: T,
) -> Result<First<T>, AlignError<T>> {
    let mut first = First {
        slots: [None; MAX_RUNS],
        index: Index([u8::MAX; 256]),
        free: 0,
        skipped: 0,
        dip_sum: T::zero(),
        dip_weight: T::zero(),
    };
    let mut overflow = false;
    let mut n_slots = 0usize;
    samples.for_each(|s| {
        let tr = match triad(&s.accel, &s.mag, min_sin) {
            Some(tr) if valid_weight(s.weight) => tr,
            _ => {
                first.skipped += 1;
                return;
            }
        };
        first.dip_sum += s.weight * tr.d.dot(&tr.m);
        first.dip_weight += s.weight;
        let Some(run) = s.run else {
            first.free += 1;
            return;
        };
        let i = match first.index.get(run.id) {
            Some(i) => i,
            None => {
                if n_slots >= MAX_RUNS {
                    overflow = true;
                    return;
                }
                if let Some(entry) = first.index.0.get_mut(usize::from(run.id)) {
                    *entry = n_slots as u8;
                }
                if let Some(slot) = first.slots.get_mut(n_slots) {
                    *slot = Some(Slot {
                        run,
                        mixed: false,
                        count: 0,
                        weight: T::zero(),
                        sum_t: Matrix3::zeros(),
                        sum_d: Vector3::zeros(),
                    });
                }
                n_slots += 1;
                n_slots - 1
            }
        };
        if let Some(Some(slot)) = first.slots.get_mut(i) {
            if slot.run.kind != run.kind {
                slot.mixed = true;
            }
            slot.count += 1;
            slot.weight += s.weight;
            slot.sum_t += tr.t * s.weight;
            slot.sum_d += tr.d * s.weight;
        }
    });
    if overflow {
        return Err(AlignError::TooManyRuns);
    }
    if n_slots == 0 {
        return Err(AlignError::NoRuns);
    }
    Ok(first)
}

/// `M = W·I − SᵀS/W` of a slot.
fn scatter_matrix<T: Real>(slot: &Slot<T>) -> Matrix3<T> {
    Matrix3::identity() * slot.weight - slot.sum_t.transpose() * slot.sum_t / slot.weight
}

fn zero_spread<T: Real>() -> Spread<T> {
    let z = T::zero();
    Spread {
        heading: z,
        inclination: z,
        roll: z,
        direction: z,
        mean_heading: z,
        mean_inclination: z,
    }
}

/// The run's own analysis: axis, roll spread, scatter, and the checks that need no fit.
fn analyse<T: Real>(slot: &Slot<T>, options: &AlignOptions<T>) -> Option<RunReport<T>> {
    let m = scatter_matrix(slot);
    let [(l1, v1), (l2, _), _] = eigen_sorted(&m)?;
    let w = slot.weight;
    let nominal: Vector3<T> = slot.run.kind.axis();
    let mean_d = slot.sum_d / w;
    // Sign: towards the nominal axis (a roll run), towards the mean gravity (a level turn).
    let reference = match slot.run.kind {
        RunKind::Roll => nominal,
        RunKind::Level => mean_d,
    };
    let axis = if v1.dot(&reference) < T::zero() {
        -v1
    } else {
        v1
    };
    let chord2 = (l2 / w).max(T::zero()).min(T::one());
    let roll_spread = (chord2.sqrt() * c(0.5)).asin() * c(2.0);
    let own_scatter = (l1.max(T::zero()) / w).sqrt();
    let own_angle = angle_between(&axis, &nominal);
    // The axis' mean world direction: for a level turn the table normal, whose angle from the
    // vertical is the tilt of the surface.
    let world = slot.sum_t * axis / w;
    let table_tilt = match slot.run.kind {
        RunKind::Level => Some(world.xy().norm().atan2(world.z)),
        RunKind::Roll => None,
    };
    let refusal = if slot.mixed {
        Some(RunRefusal::MixedKinds)
    } else if slot.count < options.min_shots.max(2) {
        Some(RunRefusal::TooFewShots {
            shots: slot.count,
            needed: options.min_shots.max(2),
        })
    } else if !(roll_spread >= options.min_roll_spread) {
        Some(RunRefusal::TooLittleRotation {
            spread: roll_spread,
            needed: options.min_roll_spread,
        })
    } else if !(own_scatter <= options.max_scatter) {
        Some(RunRefusal::Inconsistent {
            scatter: own_scatter,
            limit: options.max_scatter,
        })
    } else if !(own_angle <= options.max_axis_angle) {
        Some(RunRefusal::WrongAxis {
            angle: own_angle,
            limit: options.max_axis_angle,
        })
    } else {
        match table_tilt {
            Some(tilt) if !(tilt <= options.max_level_tilt) => Some(RunRefusal::NotLevel {
                tilt,
                limit: options.max_level_tilt,
            }),
            _ => None,
        }
    };
    Some(RunReport {
        run: slot.run,
        shots: slot.count,
        weight: w,
        roll_spread,
        own_axis: axis,
        own_angle,
        own_scatter,
        scatter: own_scatter,
        table_tilt,
        before: zero_spread(),
        after: zero_spread(),
        refusal,
    })
}

// ---------------------------------------------------------------------------------------------
// The joint fit
// ---------------------------------------------------------------------------------------------

/// Parameter layout of the Gauss-Newton: θ (3, body-frame rotation of R), sin δ, φ (3).
const NP: usize = 7;
type Mat7<T> = SMatrix<T, NP, NP>;
type Vec7<T> = SVector<T, NP>;

/// The state of the fit: `R`, `Q`, `sin δ`.
#[derive(Clone, Copy)]
struct State<T> {
    r: Matrix3<T>,
    q: Matrix3<T>,
    s: T,
}

/// Which runs take part (by slot).
type Used = [bool; MAX_RUNS];

/// One Gauss-Newton pass: normal equations (centred per run) and the per-run costs.
struct Pass<T> {
    h: Mat7<T>,
    g: Vec7<T>,
    /// Per run: Σw|r − r̄|² (population), the weight and the mean residual (world direction).
    cost: [T; MAX_RUNS],
    weight: [T; MAX_RUNS],
    mean: [Vector3<T>; MAX_RUNS],
}

#[derive(Clone, Copy)]
struct RunAcc<T> {
    w: T,
    sum_j: SMatrix<T, 3, NP>,
    sum_r: Vector3<T>,
    sum_rr: T,
}

#[allow(clippy::too_many_arguments)]
fn gn_pass<T: Real, S: RunSamples<T> + ?Sized>(
    samples: &S,
    first: &First<T>,
    used: &Used,
    state: &State<T>,
    centres: &[Vector3<T>; MAX_RUNS],
    options: &AlignOptions<T>,
    min_sin: T,
    with_dip: bool,
) -> Pass<T> {
    let zero_acc = RunAcc {
        w: T::zero(),
        sum_j: SMatrix::zeros(),
        sum_r: Vector3::zeros(),
        sum_rr: T::zero(),
    };
    let mut acc = [zero_acc; MAX_RUNS];
    let mut h = Mat7::<T>::zeros();
    let mut g = Vec7::<T>::zeros();
    let mut h_dip = SMatrix::<T, 4, 4>::zeros();
    let mut g_dip = SVector::<T, 4>::zeros();
    let cos_dip = (T::one() - state.s * state.s).max(c(0.0025)).sqrt();
    let inv_cos = T::one() / cos_dip;
    let rt = state.r.transpose();
    samples.for_each(|sample| {
        if !valid_weight(sample.weight) {
            return;
        }
        let slot = sample.run.and_then(|run| first.index.get(run.id));
        // Samples of refused runs are left out altogether.
        let in_run = match slot {
            Some(i) => {
                if !used.get(i).copied().unwrap_or(false) {
                    return;
                }
                true
            }
            // Free samples carry only the dip.
            None if with_dip => false,
            None => return,
        };
        let m = state.q * sample.mag;
        let Some(tr) = triad(&sample.accel, &m, min_sin) else {
            return;
        };
        // Dip residual (radians of dip); its Jacobian has only the sin δ and φ entries.
        let w_dip = sample.weight * options.dip_weight;
        if with_dip && w_dip > T::zero() {
            let rho = (tr.d.dot(&tr.m) - state.s) * inv_cos;
            let jm = tr.m.cross(&tr.d) * inv_cos;
            let j = SVector::<T, 4>::new(-inv_cos, jm.x, jm.y, jm.z);
            let wj = j * w_dip;
            h_dip += wj * j.transpose();
            g_dip += wj * rho;
        }
        if !in_run {
            return;
        }
        let Some(i) = slot else { return };
        let Some(Some(run_slot)) = first.slots.get(i) else {
            return;
        };
        let e: Vector3<T> = run_slot.run.kind.axis();
        let u = rt * e;
        let world = tr.t * u;
        let centre = centres.get(i).copied().unwrap_or_else(Vector3::zeros);
        let r = world - centre;
        let j_theta = tr.t * rt * skew(&e);
        let turn = Vector3::new(-world.y, world.x, T::zero());
        let j_phi = -(turn * tr.g.transpose());
        let mut j = SMatrix::<T, 3, NP>::zeros();
        j.fixed_view_mut::<3, 3>(0, 0).copy_from(&j_theta);
        j.fixed_view_mut::<3, 3>(0, 4).copy_from(&j_phi);
        let w = sample.weight;
        h += j.transpose() * j * w;
        g += j.transpose() * r * w;
        if let Some(a) = acc.get_mut(i) {
            a.w += w;
            a.sum_j += j * w;
            a.sum_r += r * w;
            a.sum_rr += r.norm_squared() * w;
        }
    });
    // The dip block sits at (sin δ, φ) = rows and columns 3..7.
    let block = h.fixed_view::<4, 4>(3, 3) + h_dip;
    h.fixed_view_mut::<4, 4>(3, 3).copy_from(&block);
    let block = g.fixed_rows::<4>(3) + g_dip;
    g.fixed_rows_mut::<4>(3).copy_from(&block);
    let mut cost = [T::zero(); MAX_RUNS];
    let mut weight = [T::zero(); MAX_RUNS];
    let mut mean = [Vector3::zeros(); MAX_RUNS];
    for (k, a) in acc.iter().enumerate() {
        if !(a.w > T::zero()) {
            continue;
        }
        h -= a.sum_j.transpose() * a.sum_j / a.w;
        g -= a.sum_j.transpose() * a.sum_r / a.w;
        let centre = centres.get(k).copied().unwrap_or_else(Vector3::zeros);
        if let (Some(cst), Some(wt), Some(mn)) =
            (cost.get_mut(k), weight.get_mut(k), mean.get_mut(k))
        {
            *cst = (a.sum_rr - a.sum_r.norm_squared() / a.w).max(T::zero());
            *wt = a.w;
            *mn = centre + a.sum_r / a.w;
        }
    }
    Pass {
        h,
        g,
        cost,
        weight,
        mean,
    }
}

/// Solves `H δ = −g` over the free parameters (`mask` 1) after Jacobi scaling, by Cholesky.
fn masked_solve<T: Real>(h: &Mat7<T>, g: &Vec7<T>, mask: &Vec7<T>) -> Option<Vec7<T>> {
    let d = Mat7::from_diagonal(mask);
    let hm = d * h * d + (Mat7::identity() - d);
    let gm = g.component_mul(mask);
    let scale = hm.diagonal().map(|x| {
        if x > T::zero() && x.is_finite() {
            T::one() / x.sqrt()
        } else {
            T::one()
        }
    });
    let s = Mat7::from_diagonal(&scale);
    let hs = s * hm * s;
    let y = hs.cholesky()?.solve(&(-(s * gm)));
    let step = s * y;
    if step.iter().all(|x| x.is_finite()) {
        Some(step)
    } else {
        None
    }
}

/// The observable directions of φ: eigenpairs of the Schur complement `S_φ` of φ given the free
/// other parameters (ascending), each eigenvalue as the ratio `3·λ/trace(H_φφ)` (1 for a
/// direction as well determined as the average of an isotropic set).
fn phi_directions<T: Real>(
    h: &Mat7<T>,
    mask_others: &SVector<T, 4>,
) -> Option<[(T, Vector3<T>); 3]> {
    let hoo = h.fixed_view::<4, 4>(0, 0).into_owned();
    let hop = h.fixed_view::<4, 3>(0, 4).into_owned();
    let hpp = h.fixed_view::<3, 3>(4, 4).into_owned();
    let d = SMatrix::<T, 4, 4>::from_diagonal(mask_others);
    let hoo = d * hoo * d + (SMatrix::<T, 4, 4>::identity() - d);
    let hop = d * hop;
    let inv = hoo.cholesky()?.inverse();
    let schur = hpp - hop.transpose() * inv * hop;
    let trace = hpp.trace();
    if !(trace > T::zero() && trace.is_finite()) {
        return None;
    }
    let pairs = eigen_sorted(&schur)?;
    Some(pairs.map(|(l, v)| (c::<T>(3.0) * l.max(T::zero()) / trace, v)))
}

/// The closed-form start: the axes from the summed scatter matrices.
fn start_rotation<T: Real>(first: &First<T>, used: &Used) -> Option<(Matrix3<T>, Determined)> {
    let mut mx = Matrix3::<T>::zeros();
    let mut mz = Matrix3::<T>::zeros();
    let (mut has_x, mut has_z) = (false, false);
    for (slot, _) in first.slots.iter().zip(used.iter()).filter(|(_, &u)| u) {
        let Some(slot) = slot else { continue };
        match slot.run.kind {
            RunKind::Roll => {
                mx += scatter_matrix(slot);
                has_x = true;
            }
            RunKind::Level => {
                mz += scatter_matrix(slot);
                has_z = true;
            }
        }
    }
    let axis = |m: &Matrix3<T>, nominal: Vector3<T>| -> Option<(Vector3<T>, T)> {
        let [(_, v), (l2, _), _] = eigen_sorted(m)?;
        let v = if v.dot(&nominal) < T::zero() { -v } else { v };
        Some((v, l2))
    };
    let minimal = |from: &Vector3<T>, to: &Vector3<T>| -> Matrix3<T> {
        Rotation3::rotation_between(from, to)
            .map(|r| r.into_inner())
            .unwrap_or_else(Matrix3::identity)
    };
    match (has_x, has_z) {
        (true, false) => {
            let (ux, _) = axis(&mx, Vector3::x())?;
            Some((minimal(&ux, &Vector3::x()), Determined::BodyX))
        }
        (false, true) => {
            let (uz, _) = axis(&mz, Vector3::z())?;
            Some((minimal(&uz, &Vector3::z()), Determined::BodyZ))
        }
        (true, true) => {
            let (ux, wx) = axis(&mx, Vector3::x())?;
            let (uz, wz) = axis(&mz, Vector3::z())?;
            let mut p = Procrustes::new();
            p.add_weighted(&ux, &Vector3::x(), wx.max(T::zero()));
            p.add_weighted(&uz, &Vector3::z(), wz.max(T::zero()));
            let fit = p.solve().ok()?;
            Some((fit.rotation, Determined::Full))
        }
        (false, false) => None,
    }
}

struct Solution<T> {
    state: State<T>,
    determined: Determined,
    misalignment: ResidualMisalignment<T>,
    pass: Pass<T>,
    iterations: u32,
}

fn solve<T: Real, S: RunSamples<T> + ?Sized>(
    samples: &S,
    first: &First<T>,
    used: &Used,
    options: &AlignOptions<T>,
    min_sin: T,
) -> Result<Solution<T>, AlignError<T>> {
    let (r0, determined) = start_rotation(first, used).ok_or(AlignError::Numerical)?;
    let s0 = if first.dip_weight > T::zero() {
        (first.dip_sum / first.dip_weight)
            .max(-T::one())
            .min(T::one())
    } else {
        T::zero()
    };
    let mut state = State {
        r: r0,
        q: Matrix3::identity(),
        s: s0,
    };
    // Run means of the start, so the first pass' residuals are already small.
    let mut centres = [Vector3::zeros(); MAX_RUNS];
    for ((centre, slot), _) in centres
        .iter_mut()
        .zip(first.slots.iter())
        .zip(used.iter())
        .filter(|(_, &u)| u)
    {
        if let Some(slot) = slot {
            let e: Vector3<T> = slot.run.kind.axis();
            *centre = slot.sum_t * (r0.transpose() * e) / slot.weight;
        }
    }
    let (o, l) = (T::zero(), T::one());
    let (tx, tz) = match determined {
        Determined::BodyX => (o, l),
        Determined::BodyZ => (l, o),
        Determined::Full => (l, l),
    };
    let mut mask = Vec7::from_column_slice(&[tx, l, tz, o, o, o, o]);
    // φ is solved in the eigenbasis of its Schur complement, only along observable directions.
    let mut basis = Mat7::<T>::identity();
    let mut misalignment = ResidualMisalignment::Disabled;
    let mut last_step = T::zero();
    for it in 0..options.max_iterations.max(1) {
        // The dip matters only while the misalignment may be estimated.
        let with_dip = options.misalignment
            && options.dip_weight > T::zero()
            && (it == 0 || matches!(misalignment, ResidualMisalignment::Estimated { .. }));
        let pass = gn_pass(
            samples, first, used, &state, &centres, options, min_sin, with_dip,
        );
        let iterations = it + 1;
        if it == 0 && options.misalignment {
            // sin δ is free only when the dip residuals are there to determine it.
            let s_free = if options.dip_weight > T::zero() { l } else { o };
            let others = SVector::<T, 4>::from_column_slice(&[tx, l, tz, s_free]);
            let directions = phi_directions(&pass.h, &others);
            let best = directions.map_or(T::zero(), |[_, _, (l3, _)]| l3);
            let mut kept = 0u8;
            let mut weakest = T::zero();
            if let Some(directions) = directions {
                let mut keep = [o; 3];
                for ((k, (ratio, v)), keep) in directions.iter().enumerate().zip(keep.iter_mut()) {
                    basis.fixed_view_mut::<3, 1>(4, 4 + k).copy_from(v);
                    if *ratio >= options.min_observability {
                        *keep = l;
                        if kept == 0 {
                            weakest = *ratio;
                        }
                        kept += 1;
                    }
                }
                let [k1, k2, k3] = keep;
                let any = if kept > 0 { s_free } else { o };
                mask = Vec7::from_column_slice(&[tx, l, tz, any, k1, k2, k3]);
            }
            misalignment = if kept > 0 {
                ResidualMisalignment::Estimated {
                    angle: T::zero(),
                    observability: weakest,
                    components: kept,
                }
            } else {
                ResidualMisalignment::Unobservable {
                    observability: best,
                    required: options.min_observability,
                }
            };
        }
        let h = basis.transpose() * pass.h * basis;
        let g = basis.transpose() * pass.g;
        let step = basis * masked_solve(&h, &g, &mask).ok_or(AlignError::Numerical)?;
        let theta = step.fixed_rows::<3>(0).into_owned();
        let phi = step.fixed_rows::<3>(4).into_owned();
        let ds = step.fixed_rows::<1>(3).x;
        state.r = exp_so3(&theta) * state.r;
        state.q = exp_so3(&phi) * state.q;
        state.s = (state.s + ds).max(-T::one()).min(T::one());
        for (centre, mean) in centres.iter_mut().zip(pass.mean.iter()) {
            *centre = *mean;
        }
        last_step = theta.norm().max(phi.norm()).max(ds.abs());
        if !last_step.is_finite() {
            return Err(AlignError::Numerical);
        }
        if last_step <= options.tolerance {
            if let ResidualMisalignment::Estimated {
                observability,
                components,
                ..
            } = misalignment
            {
                misalignment = ResidualMisalignment::Estimated {
                    angle: rotation_angle(&state.q),
                    observability,
                    components,
                };
            }
            return Ok(Solution {
                state,
                determined,
                misalignment,
                pass,
                iterations,
            });
        }
    }
    Err(AlignError::NotConverged { last_step })
}

// ---------------------------------------------------------------------------------------------
// Spreads
// ---------------------------------------------------------------------------------------------

#[derive(Clone, Copy)]
struct SpreadAcc<T> {
    n: usize,
    h0: T,
    i0: T,
    r0: T,
    w0: Vector3<T>,
    sh: T,
    shh: T,
    si: T,
    sii: T,
    sr: T,
    srr: T,
    sw: Vector3<T>,
    sww: T,
}

impl<T: Real> SpreadAcc<T> {
    fn new() -> Self {
        let z = T::zero();
        SpreadAcc {
            n: 0,
            h0: z,
            i0: z,
            r0: z,
            w0: Vector3::zeros(),
            sh: z,
            shh: z,
            si: z,
            sii: z,
            sr: z,
            srr: z,
            sw: Vector3::zeros(),
            sww: z,
        }
    }

    /// Adds a shot: world direction of body x, of the run axis, and the body-frame gravity.
    fn add(&mut self, x_world: &Vector3<T>, axis_world: &Vector3<T>, a_body: &Vector3<T>) {
        let heading = x_world.y.atan2(x_world.x);
        let horizontal = (x_world.x * x_world.x + x_world.y * x_world.y).sqrt();
        let inclination = (-x_world.z).atan2(horizontal);
        let roll = a_body.y.atan2(a_body.z);
        if self.n == 0 {
            self.h0 = heading;
            self.i0 = inclination;
            self.r0 = roll;
            self.w0 = *axis_world;
        }
        let dh = wrap_pi(heading - self.h0);
        let di = inclination - self.i0;
        let dr = wrap_pi(roll - self.r0);
        let dw = axis_world - self.w0;
        self.n += 1;
        self.sh += dh;
        self.shh += dh * dh;
        self.si += di;
        self.sii += di * di;
        self.sr += dr;
        self.srr += dr * dr;
        self.sw += dw;
        self.sww += dw.norm_squared();
    }

    fn spread(&self) -> Spread<T> {
        if self.n == 0 {
            return zero_spread();
        }
        let n = c::<T>(self.n as f64);
        let std = |s: T, ss: T| -> T {
            if self.n < 2 {
                return T::zero();
            }
            ((ss - s * s / n).max(T::zero()) / (n - T::one())).sqrt()
        };
        let direction = if self.n < 2 {
            T::zero()
        } else {
            ((self.sww - self.sw.norm_squared() / n).max(T::zero()) / (n - T::one())).sqrt()
        };
        let mut mean_heading = wrap_pi(self.h0 + self.sh / n);
        if mean_heading < T::zero() {
            mean_heading += T::two_pi();
        }
        Spread {
            heading: std(self.sh, self.shh),
            inclination: std(self.si, self.sii),
            roll: std(self.sr, self.srr),
            direction,
            mean_heading,
            mean_inclination: self.i0 + self.si / n,
        }
    }
}

/// The report pass: spreads before (input calibration) and after (`state`) for every run.
fn spreads<T: Real, S: RunSamples<T> + ?Sized>(
    samples: &S,
    first: &First<T>,
    state: &State<T>,
    min_sin: T,
) -> [(Spread<T>, Spread<T>); MAX_RUNS] {
    let mut before = [SpreadAcc::new(); MAX_RUNS];
    let mut after = [SpreadAcc::new(); MAX_RUNS];
    let rt = state.r.transpose();
    samples.for_each(|s| {
        if !valid_weight(s.weight) {
            return;
        }
        let Some(i) = s.run.and_then(|run| first.index.get(run.id)) else {
            return;
        };
        let Some(Some(slot)) = first.slots.get(i) else {
            return;
        };
        let e: Vector3<T> = slot.run.kind.axis();
        if let (Some(tr), Some(acc)) = (triad(&s.accel, &s.mag, min_sin), before.get_mut(i)) {
            acc.add(&(tr.t * Vector3::x()), &(tr.t * e), &s.accel);
        }
        let m = state.q * s.mag;
        if let (Some(tr), Some(acc)) = (triad(&s.accel, &m, min_sin), after.get_mut(i)) {
            let t_body = tr.t * rt;
            acc.add(
                &(t_body * Vector3::x()),
                &(t_body * e),
                &(state.r * s.accel),
            );
        }
    });
    core::array::from_fn(|i| {
        let b = before.get(i).map_or_else(zero_spread, |a| a.spread());
        let a = after.get(i).map_or_else(zero_spread, |a| a.spread());
        (b, a)
    })
}

/// Aligns the body axes to the rotation runs in `samples` (see the module documentation).
///
/// `samples` holds calibrated `(a, m)` pairs (both sensors' calibrations applied; the
/// magnetometer's misalignment to the accelerometer already fitted if possible) with their run
/// labels; free samples (no run) only feed the dip constraint of the residual misalignment. It is
/// visited `2 + iterations` times.
///
/// # Errors
/// No run at all, more than [`MAX_RUNS`] runs, every run refused ([`AlignError::NoUsableRun`]
/// with the reasons), or a numerical failure. Never returns a non-finite rotation.
pub fn fit_runs<T: Real, S: RunSamples<T> + ?Sized>(
    samples: &S,
    options: &AlignOptions<T>,
) -> Result<RunAlignment<T>, AlignError<T>> {
    let min_sin = options.min_field_angle.sin().abs();
    let first = first_pass(samples, min_sin)?;
    let mut reports: [Option<RunReport<T>>; MAX_RUNS] = [None; MAX_RUNS];
    for (report, slot) in reports.iter_mut().zip(first.slots.iter()) {
        if let Some(slot) = slot {
            *report = Some(analyse(slot, options).ok_or(AlignError::Numerical)?);
        }
    }
    let mut used: Used = [false; MAX_RUNS];
    for (u, r) in used.iter_mut().zip(reports.iter()) {
        *u = r.as_ref().is_some_and(|r| r.refusal.is_none());
    }
    let identity = State {
        r: Matrix3::identity(),
        q: Matrix3::identity(),
        s: T::zero(),
    };
    let finish = |reports: &mut [Option<RunReport<T>>; MAX_RUNS], state: &State<T>| {
        let spread = spreads(samples, &first, state, min_sin);
        for (report, (before, after)) in reports.iter_mut().zip(spread.iter()) {
            if let Some(report) = report {
                report.before = *before;
                report.after = *after;
            }
        }
    };
    let mut iterations = 0u32;
    loop {
        if !used.iter().any(|&u| u) {
            finish(&mut reports, &identity);
            return Err(AlignError::NoUsableRun(RunReports { reports }));
        }
        let solution = solve(samples, &first, &used, options, min_sin)?;
        iterations += solution.iterations;
        // Scatter of each used run under the joint fit; the worst offender is refused.
        let mut worst: Option<(usize, T)> = None;
        for (k, report) in reports.iter_mut().enumerate() {
            let (Some(report), Some(&true)) = (report.as_mut(), used.get(k)) else {
                continue;
            };
            let w = solution.pass.weight.get(k).copied().unwrap_or_else(T::zero);
            let cost = solution.pass.cost.get(k).copied().unwrap_or_else(T::zero);
            if w > T::zero() {
                report.scatter = (cost / w).sqrt();
            }
            if !(report.scatter <= options.max_scatter)
                && worst.is_none_or(|(_, s)| report.scatter > s)
            {
                worst = Some((k, report.scatter));
            }
        }
        let n_used = used.iter().filter(|&&u| u).count();
        match worst {
            Some((k, scatter)) if n_used > 1 => {
                if let (Some(Some(report)), Some(u)) = (reports.get_mut(k), used.get_mut(k)) {
                    report.refusal = Some(RunRefusal::Disagrees {
                        scatter,
                        limit: options.max_scatter,
                    });
                    *u = false;
                }
                continue;
            }
            _ => {}
        }
        let state = solution.state;
        if !(state.r.iter().chain(state.q.iter()).all(|x| x.is_finite())) {
            return Err(AlignError::Numerical);
        }
        finish(&mut reports, &state);
        let (angle, axis) = angle_axis(&state.r);
        let dip = match solution.misalignment {
            ResidualMisalignment::Estimated { .. } => Some(state.s.asin()),
            _ => None,
        };
        return Ok(RunAlignment {
            rotation: state.r,
            angle,
            axis,
            determined: solution.determined,
            mag_rotation: state.q,
            misalignment: solution.misalignment,
            dip,
            runs: RunReports { reports },
            free_samples: first.free,
            skipped: first.skipped,
            iterations,
        });
    }
}
