//! Where and when: the World Magnetic Model's declination, field strength and dip at a place
//! and date, and the check of a fitted calibration against them (issue 9).
//!
//! A heading relative to magnetic north becomes a true heading with the local declination
//! (`heading --location`), and a calibration whose field strength or dip disagrees with the
//! place it was made in is suspect. `ecompass-core` knows nothing of the model: the CLI passes
//! the model's dip and field to the core's verdict as its expected field, which decides (see
//! [`Judgement`]); [`compare_fitted`] is the diagnosis: the differences and their likely cause.
//! Firmware gets the declination as a number and the calibration's reference field and dip.
//!
//! ```
//! use ecompass_cli::location::{compare_fitted, model_at, Fitted, Judgement, Location, Thresholds};
//! let here: Location = "49.2231,17.6625,250".parse()?; // Zlín: north and east positive
//! let model = model_at(&here, "2026-06-01".parse()?)?;
//! assert!((model.declination_deg - 5.7).abs() < 0.5); // east of true north
//! let fitted = Fitted {
//!     dip_deg: model.inclination_deg + 0.3,
//!     dip_spread_deg: None,
//!     field_ut: Some(model.total_ut * 1.02),
//! };
//! // The core verdict found no mismatch: the comparison names no cause.
//! let check = compare_fitted(&model, &fitted, &Thresholds::default(), Judgement::Ok);
//! assert_eq!(check.cause, None);
//! assert!((check.dip_diff_deg - 0.3).abs() < 1e-9);
//! # Ok::<(), ecompass_cli::location::LocationError>(())
//! ```
//!
//! # The model crate: `world_magnetic_model`, not `wmm`
//!
//! Both crates were compared against NOAA's published WMM2025 test values
//! (`WMM2025_TestValues.txt`, shipped in NCEI's `WMM2025COF.zip`; ten rows from 2025.0 to
//! 2029.5, 8-74 km, latitudes −57° to 89°):
//!
//! | | `world_magnetic_model` 1.2025.0 | `wmm` 0.2.3 |
//! |---|---|---|
//! | model | WMM2025 (and WMM2020 for 2020-2024), chosen by date | WMM2020 only |
//! | dates | 2020-01-01 to 2029-12-31, error outside | 2020-2024, error outside: **every WMM2025 date is refused** |
//! | outputs | declination, inclination, X/Y/Z/H/F, their 1σ error model, blackout/caution zone | declination only |
//! | altitude | −1 km to 850 km above the WGS 84 ellipsoid | none (ellipsoid surface) |
//! | secular variation | yes | yes (of WMM2020) |
//! | against the ten rows | max error 0.005° declination, 0.005° inclination, 0.02 nT H, 0.11 nT F (f32; the F row off by 0.1 nT is 2027.5, which a whole day cannot hit exactly) | cannot evaluate them; its last day (2024-12-31) is 0.02-0.26° from the 2025-2029 declinations below 80° latitude and 1.06° off at 89° N |
//! | `no_std` | yes (libm, uom, time) | yes, but C code built by `cc`, a `spin` mutex and `unsafe` FFI |
//! | maintenance | released for WMM2025 with NCEI/BGS's test tables in its tests, bundles the next epoch ahead of time | README says "valid from 2020 until 2025"; not updated for WMM2025 |
//!
//! `wmm` cannot serve this issue at all (no WMM2025, no field strength, no dip); the choice is
//! `world_magnetic_model`. Its `f32` arithmetic is far below the model's own uncertainty.
//!
//! # Dates: no extrapolation
//!
//! The bundled models are valid from 2020-01-01 (WMM2020) through 2029-12-31 (WMM2025); a date
//! inside uses the model of its epoch (a 2023 recording gets WMM2020, not WMM2025 run backwards).
//! Outside, [`model_at`] returns [`LocationError::DateOutOfRange`] instead of warning and
//! extrapolating: the secular-variation terms are a five-year forecast whose error grows past
//! the epoch's end (that is why NOAA replaces the model), and the crate itself refuses such
//! dates. A silently extrapolated declination would print a true heading of unknown error; the
//! message says what to do instead (`--declination`, or a newer release with WMM2030).
//! The date is a civil UTC date (the model's resolution is a day: 1/365 year, < 0.3 nT of
//! secular change).
//!
//! Altitude is taken as height above the WGS 84 ellipsoid (what the model and a GPS's "HAE"
//! use). Mean-sea-level heights differ from it by at most about ±110 m, which moves the field
//! by under 3 nT: negligible here.
//!
//! # The check and its thresholds
//!
//! The verdict is the core's (`ecompass_core::fit::verdict`): the CLI gives it the model's dip
//! and, when the sensor scale is known, the model's field strength in the magnetometer's unit,
//! and its `Problem::ReferenceMismatch` is a limitation or a refusal by the core's
//! `Acceptance` thresholds (`warn_reference_*`, `max_reference_*`; `--accept-field-mismatch`
//! makes the refusal thresholds infinite, so a mismatch is a limitation). [`compare_fitted`]
//! puts the fitted dip (mean of `asin(a·m / |a||m|)` with a gravity-positive `a`, as the core
//! fit measures it) and the fitted field strength against the model's, records what the
//! verdict made of it ([`Judgement`]) and names the likely [`Cause`]. The core's defaults, which
//! [`Thresholds::default`] reports:
//!
//! | | a limitation beyond | refused beyond |
//! |---|---|---|
//! | dip (degrees) | 2° | 5° |
//! | field strength | 7 % | 15 % |
//!
//! Why: the model is far more accurate than these. The WMM2025 error model (1σ, WMM2025
//! technical report §3.4, as carried by the crate) is 0.20° in inclination, 138 nT (0.3 % of a
//! 48 µT field) in total intensity and √(0.26² + (5417 nT / H)²) degrees in declination
//! (0.3-0.5° at mid-latitudes), crustal anomalies included. A good calibration of an LSM303
//! measures its dip to a few tenths of a degree (simulated LSM303AGR noise spreads single
//! samples by 0.34°) and its field to the datasheet's sensitivity tolerance. What is left is
//! the place: indoors,
//! reinforced concrete, desks, radiators and cars bend the local field by a few degrees and
//! 5-10 % of its strength. So 2° / 7 % flags a calibration made in a disturbed spot (usable,
//! but say so), and 5° / 15 % refuses one whose reference field would make the firmware's
//! disturbance check reject good readings (or accept bad ones) where it is used. For scale,
//! ArduPilot's compass calibrator refuses a fit whose radius needs a scale correction beyond
//! 1.5× or 1/1.5× against the WMM intensity (`COMPASS_MAX_SCALE_FACTOR`, `BAD_RADIUS`); it
//! has to allow for uncalibrated chips of unknown gain, where this project converts counts
//! with the datasheet's sensitivity, so it can be much stricter.
//!
//! # Naming the likely cause
//!
//! The three usual causes change the dip and the field strength in different ways:
//!
//! - **Wrong axis mapping** ([`Cause::AxisMapping`]). The dip is measured between the two
//!   sensors, `asin(a·S·m)` for a wrong relative map `S`. A reversed accelerometer sign
//!   (specific force instead of gravity-positive) or all three magnetometer axes reversed
//!   (`S = −I`) reverse the dip's sign exactly. A single mirrored axis or two swapped axes (a
//!   reflection, which no misalignment rotation can undo) make the dip depend on the attitude:
//!   on the simulator with a 66° dip, flipping the magnetometer's z gives a mean of −37° over
//!   near-level poses and 22° over the six positions (4 of them read +66°, 2 read −66°), with a
//!   spread of 18-46° where a correct map spreads 0.3°; swapping x and y gives 54° (spread 24°)
//!   near level. Over uniformly spread attitudes the mean of `sin(dip)` under a signed
//!   permutation `S` is `sin δ · trace(S)/3`. So a dip of the wrong sign, one off by more
//!   than [`Thresholds::axis_dip_deg`] (15°), or a dip spread beyond
//!   [`Thresholds::axis_spread_deg`] (8°) names the axis mapping. A steady
//!   disturbance cannot do this: a field fixed in the room turns the field the sensor sees by
//!   the same angle at every attitude, and turning it by 15° takes a disturbance of over a
//!   quarter of the earth's field.
//! - **Wrong sensor scale** ([`Cause::SensorScale`]). A scale error multiplies every reading by
//!   a constant, so the ellipsoid fit removes it from the dip: the field strength is off by a
//!   constant ratio and the dip is normal. A ratio near 10, 100, 1000 (or their inverses) is a
//!   unit mix-up (1 µT = 10 mG = 1000 nT, 1 G = 100 µT); one near a ratio of two LSM303 gains
//!   (DLHC 1100/855/670/450/400/330/230 LSB/G, AGR 1.5 mG/LSB) is a gain setting converted with
//!   the wrong sensitivity. A unit mix-up is named whatever the dip; otherwise a field off (beyond
//!   [`Thresholds::field_suspect`]) with the dip within [`Thresholds::dip_suspect_deg`] names the
//!   scale: a disturbance that changes the strength by 10 % without turning the field by 2° must
//!   lie within about 19° of the field's own direction, which about 5 % of random directions do.
//! - **A magnet or steel nearby** ([`Cause::MagnetOrSteel`]): everything else, a moderately off
//!   dip with or without an off field. Nearby iron adds a field fixed in the room, which turns
//!   and stretches the earth's field the sensor sees (a magnet fixed to the device is hard iron,
//!   which the calibration removes).
//!
//! A cause is named when the verdict found a mismatch, or when the dip spread is beyond
//! [`Thresholds::axis_spread_deg`] (the verdict refuses that spread itself, as
//! `Problem::DipSpread`, from 3°). A calibration the verdict refused for the mismatch
//! ([`Comparison::refusal`]) can be kept with [`OVERRIDE_FLAG`].

use crate::date::{Date, DateError};
use crate::error::{CliError, ErrorKind};
use ecompass_core::fit::session::{Acceptance, Problem, Verdict};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;
use world_magnetic_model::uom::si::angle::degree;
use world_magnetic_model::uom::si::f32::{Angle, Length};
use world_magnetic_model::uom::si::length::meter;
use world_magnetic_model::uom::si::magnetic_flux_density::nanotesla;
use world_magnetic_model::{GeomagneticField, WarningZone};

/// The command-line flag that keeps a calibration the verdict refused for disagreeing with the
/// model (the CLI defines it).
pub const OVERRIDE_FLAG: &str = "--accept-field-mismatch";

/// Lowest altitude the model accepts, metres above the WGS 84 ellipsoid.
pub const MIN_ALT_M: f64 = -1_000.0;
/// Highest altitude the model accepts, metres above the WGS 84 ellipsoid.
pub const MAX_ALT_M: f64 = 850_000.0;

/// What went wrong with a location, a date or the model.
#[derive(Debug, Clone, PartialEq)]
pub enum LocationError {
    /// The location text does not have two or three comma-separated values.
    Format {
        /// The text given.
        text: String,
        /// How many values it had.
        values: usize,
    },
    /// A value of the location is not a (finite) number.
    NotANumber {
        /// `latitude`, `longitude` or `altitude`.
        what: &'static str,
        /// The text given for it.
        text: String,
    },
    /// Latitude outside −90..=90 degrees.
    Latitude(f64),
    /// Longitude outside −180..=180 degrees.
    Longitude(f64),
    /// Altitude outside the model's [`MIN_ALT_M`]..=[`MAX_ALT_M`].
    Altitude(f64),
    /// The date text is not a date `YYYY-MM-DD`.
    DateFormat(String),
    /// The date is outside the bundled models' validity.
    DateOutOfRange {
        /// The date asked for.
        date: Date,
        /// First valid day.
        first: Date,
        /// Last valid day.
        last: Date,
    },
    /// The model failed for another reason (its message).
    Model(String),
}

impl fmt::Display for LocationError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LocationError::Format { text, values } => write!(
                f,
                "location {text:?} has {values} value{}: expected LAT,LON or LAT,LON,ALT_M \
                 (degrees, metres; negative = south, west)",
                if *values == 1 { "" } else { "s" }
            ),
            LocationError::NotANumber { what, text } => {
                write!(f, "{what} {text:?} is not a number")
            }
            LocationError::Latitude(v) => write!(
                f,
                "latitude {v} is outside -90..90 degrees (negative = south)"
            ),
            LocationError::Longitude(v) => write!(
                f,
                "longitude {v} is outside -180..180 degrees (negative = west)"
            ),
            LocationError::Altitude(v) => write!(
                f,
                "altitude {v} m is outside the model's {} m to {} m",
                fmt_num(MIN_ALT_M),
                fmt_num(MAX_ALT_M)
            ),
            LocationError::DateFormat(text) => DateError(text.clone()).fmt(f),
            LocationError::DateOutOfRange { date, first, last } => write!(
                f,
                "date {date} is outside the World Magnetic Model's validity ({first} to {last})"
            ),
            LocationError::Model(message) => write!(f, "the magnetic model failed: {message}"),
        }
    }
}

impl std::error::Error for LocationError {}

impl LocationError {
    /// What to try, where something helps.
    pub fn hint(&self) -> Option<String> {
        match self {
            LocationError::Format { values, .. } if *values >= 4 => {
                Some("use a dot as the decimal separator, e.g. --location 49.22,17.66,250".into())
            }
            LocationError::Format { .. } | LocationError::NotANumber { .. } => {
                Some("e.g. --location 49.22,17.66,250 or --location -33.87,151.21".into())
            }
            LocationError::Longitude(v) if *v > 180.0 && *v <= 360.0 => {
                Some(format!("for {v}° east write {}", fmt_num(v - 360.0)))
            }
            LocationError::Altitude(_) => {
                Some("the altitude is in metres, e.g. 49.22,17.66,250".into())
            }
            LocationError::DateFormat(_) => Some("e.g. --date 2026-06-01".into()),
            LocationError::DateOutOfRange { date, last, .. } => Some(if date > last {
                "the bundled WMM2025 expires at the end of 2029 and is not extrapolated: give \
                 --declination DEG (east positive) from a current source, or use an ecompass \
                 release with a newer model"
                    .into()
            } else {
                "the bundled models start in 2020: give --declination DEG (east positive) for \
                 older recordings"
                    .into()
            }),
            _ => None,
        }
    }
}

impl From<DateError> for LocationError {
    fn from(e: DateError) -> Self {
        LocationError::DateFormat(e.0)
    }
}

impl From<LocationError> for CliError {
    fn from(e: LocationError) -> Self {
        let hint = e.hint();
        let error = CliError::new(ErrorKind::Usage, e.to_string());
        match hint {
            Some(h) => error.hint(h),
            None => error,
        }
    }
}

/// A place: WGS 84 latitude and longitude in degrees (negative = south, west) and altitude in
/// metres above the ellipsoid.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Location {
    /// Latitude, degrees, −90..=90, north positive.
    pub lat_deg: f64,
    /// Longitude, degrees, −180..=180, east positive.
    pub lon_deg: f64,
    /// Altitude, metres above the WGS 84 ellipsoid.
    pub alt_m: f64,
}

impl Location {
    /// A checked location.
    pub fn new(lat_deg: f64, lon_deg: f64, alt_m: f64) -> Result<Self, LocationError> {
        if !(lat_deg.is_finite() && (-90.0..=90.0).contains(&lat_deg)) {
            return Err(LocationError::Latitude(lat_deg));
        }
        if !(lon_deg.is_finite() && (-180.0..=180.0).contains(&lon_deg)) {
            return Err(LocationError::Longitude(lon_deg));
        }
        if !(alt_m.is_finite() && (MIN_ALT_M..=MAX_ALT_M).contains(&alt_m)) {
            return Err(LocationError::Altitude(alt_m));
        }
        Ok(Location {
            lat_deg,
            lon_deg,
            alt_m,
        })
    }
}

impl FromStr for Location {
    type Err = LocationError;

    /// `LAT,LON` or `LAT,LON,ALT_M`: decimal degrees (negative = south, west) and metres;
    /// spaces around the values are allowed. The altitude defaults to 0.
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let parts: Vec<&str> = text.split(',').map(str::trim).collect();
        if !(2..=3).contains(&parts.len()) {
            return Err(LocationError::Format {
                text: text.to_string(),
                values: parts.len(),
            });
        }
        let number = |what: &'static str, s: &str| {
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| LocationError::NotANumber {
                    what,
                    text: s.to_string(),
                })
        };
        let lat = number("latitude", parts[0])?;
        let lon = number("longitude", parts[1])?;
        let alt = match parts.get(2) {
            Some(s) => number("altitude", s)?,
            None => 0.0,
        };
        Location::new(lat, lon, alt)
    }
}

impl fmt::Display for Location {
    /// `49.2231°N 17.6625°E 250 m`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let ns = if self.lat_deg < 0.0 { 'S' } else { 'N' };
        let ew = if self.lon_deg < 0.0 { 'W' } else { 'E' };
        write!(
            f,
            "{:.4}°{ns} {:.4}°{ew} {} m",
            self.lat_deg.abs(),
            self.lon_deg.abs(),
            fmt_num(self.alt_m)
        )
    }
}

/// The WMM's warning zones around the magnetic poles (WMM2025 technical report §1.8).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Zone {
    /// Horizontal field below 2 µT: compass headings are unreliable.
    Blackout,
    /// Horizontal field 2-6 µT: use the compass with caution.
    Caution,
}

/// The model's field at a place and date.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FieldModel {
    /// The model used, `WMM2025` (2025-2029) or `WMM2020` (2020-2024).
    pub model: String,
    /// Where.
    pub location: Location,
    /// When.
    pub date: Date,
    /// Declination D, degrees east of true north (true heading = magnetic heading + D).
    pub declination_deg: f64,
    /// Inclination (dip) I, degrees, positive when the field points below the horizon.
    pub inclination_deg: f64,
    /// Total intensity F, µT.
    pub total_ut: f64,
    /// Horizontal intensity H, µT.
    pub horizontal_ut: f64,
    /// The model's 1σ uncertainty of D here, degrees (grows as H falls).
    pub declination_sigma_deg: f64,
    /// The model's 1σ uncertainty of I, degrees (global RMS).
    pub inclination_sigma_deg: f64,
    /// The model's 1σ uncertainty of F, µT (global RMS).
    pub total_sigma_ut: f64,
    /// Blackout or caution zone near a magnetic pole, if here.
    pub zone: Option<Zone>,
}

impl FieldModel {
    /// A warning for the user near a magnetic pole, where headings are unreliable.
    pub fn warning(&self) -> Option<String> {
        let h = fmt_fixed(self.horizontal_ut, 2);
        self.zone.map(|zone| match zone {
            Zone::Blackout => format!(
                "horizontal field {h} µT is below 2 µT (WMM blackout zone near a magnetic \
                 pole): compass headings are unreliable here"
            ),
            Zone::Caution => format!(
                "horizontal field {h} µT is below 6 µT (WMM caution zone near a magnetic \
                 pole): use compass headings with caution"
            ),
        })
    }
}

impl fmt::Display for FieldModel {
    /// One line, e.g. `WMM2025 at 49.2231°N 17.6625°E 250 m, 2026-06-01: declination +5.73° ±
    /// 0.37°, dip 65.77°, field 49.55 µT (horizontal 20.33 µT)`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} at {}, {}: declination {}° ± {}°, dip {}°, field {} µT (horizontal {} µT)",
            self.model,
            self.location,
            self.date,
            fmt_signed(self.declination_deg, 2),
            fmt_fixed(self.declination_sigma_deg, 2),
            fmt_fixed(self.inclination_deg, 2),
            fmt_fixed(self.total_ut, 2),
            fmt_fixed(self.horizontal_ut, 2),
        )
    }
}

/// First and last day the bundled models cover (2020-01-01, 2029-12-31).
pub fn validity() -> (Date, Date) {
    const FIRST: Date = match Date::new(2020, 1, 1) {
        Some(date) => date,
        None => panic!("2020-01-01 is a date"),
    };
    const LAST: Date = match Date::new(2029, 12, 31) {
        Some(date) => date,
        None => panic!("2029-12-31 is a date"),
    };
    (FIRST, LAST)
}

/// The World Magnetic Model at `location` on `date`: WMM2025 from 2025, WMM2020 for 2020-2024,
/// an error outside (see the module docs: no extrapolation).
pub fn model_at(location: &Location, date: Date) -> Result<FieldModel, LocationError> {
    let location = Location::new(location.lat_deg, location.lon_deg, location.alt_m)?;
    let (first, last) = validity();
    if date < first || date > last {
        return Err(LocationError::DateOutOfRange { date, first, last });
    }
    let wmm_date = world_magnetic_model::time::Date::from_ordinal_date(date.year(), date.ordinal())
        .map_err(|e| LocationError::Model(e.to_string()))?;
    let field = GeomagneticField::new(
        Length::new::<meter>(location.alt_m as f32),
        Angle::new::<degree>(location.lat_deg as f32),
        Angle::new::<degree>(location.lon_deg as f32),
        wmm_date,
    )
    .map_err(|e| match e {
        world_magnetic_model::Error::DateOutsideOfValidityRange { .. } => {
            LocationError::DateOutOfRange { date, first, last }
        }
        world_magnetic_model::Error::InvalidLatitude => LocationError::Latitude(location.lat_deg),
        world_magnetic_model::Error::InvalidLongitude => LocationError::Longitude(location.lon_deg),
        world_magnetic_model::Error::HeightOutsideOfValidityRange { .. } => {
            LocationError::Altitude(location.alt_m)
        }
    })?;
    let ut = |b: world_magnetic_model::uom::si::f32::MagneticFluxDensity| {
        f64::from(b.get::<nanotesla>()) / 1000.0
    };
    Ok(FieldModel {
        model: if date.year() >= 2025 {
            "WMM2025"
        } else {
            "WMM2020"
        }
        .to_string(),
        location,
        date,
        declination_deg: f64::from(field.declination().get::<degree>()),
        inclination_deg: f64::from(field.inclination().get::<degree>()),
        total_ut: ut(field.f()),
        horizontal_ut: ut(field.h()),
        declination_sigma_deg: f64::from(field.declination_uncertainty().get::<degree>()),
        inclination_sigma_deg: f64::from(field.inclination_uncertainty().get::<degree>()),
        total_sigma_ut: ut(field.f_uncertainty()),
        zone: field.declination_warning().map(|w| match w {
            WarningZone::BlackoutZone => Zone::Blackout,
            WarningZone::CautionZone => Zone::Caution,
        }),
    })
}

/// The numbers the comparison reports and names a cause by (see the module docs for why these
/// defaults). The first four are the core verdict's ([`Acceptance`]: `warn_reference_dip`,
/// `max_reference_dip`, `warn_reference_field`, `max_reference_field`), which the verdict
/// applies; here they are reported, and tell which of the dip and the field is off for the
/// cause. The last two name a cause only (diagnosis).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Thresholds {
    /// The verdict lists a limitation beyond this |fitted − model dip|, degrees (default 2).
    pub dip_suspect_deg: f64,
    /// The verdict refuses beyond this |fitted − model dip|, degrees (default 5), unless
    /// [`OVERRIDE_FLAG`].
    pub dip_refuse_deg: f64,
    /// The verdict lists a limitation beyond this |fitted / model field − 1| (default 0.07).
    pub field_suspect: f64,
    /// The verdict refuses beyond this |fitted / model field − 1| (default 0.15), unless
    /// [`OVERRIDE_FLAG`].
    pub field_refuse: f64,
    /// A dip off by more than this (degrees, default 15) names a wrong axis mapping.
    pub axis_dip_deg: f64,
    /// A dip spread (standard deviation over attitudes) above this names a wrong axis mapping,
    /// degrees (default 8).
    pub axis_spread_deg: f64,
}

impl Thresholds {
    /// The reference thresholds of `acceptance`, with the default axis ones.
    pub fn of(acceptance: &Acceptance<f64>) -> Self {
        Thresholds {
            dip_suspect_deg: acceptance.warn_reference_dip.to_degrees(),
            dip_refuse_deg: acceptance.max_reference_dip.to_degrees(),
            field_suspect: acceptance.warn_reference_field,
            field_refuse: acceptance.max_reference_field,
            axis_dip_deg: 15.0,
            axis_spread_deg: 8.0,
        }
    }
}

impl Default for Thresholds {
    /// [`Thresholds::of`] the core's default [`Acceptance`].
    fn default() -> Self {
        Thresholds::of(&Acceptance::default())
    }
}

/// What the calibration's verdict (the core's, with the model as its expected field) made of
/// the difference from the model: read from the verdict, not decided here.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Judgement {
    /// No mismatch: the dip and the field agree with the model.
    Ok,
    /// A limitation: made in a disturbed place or with a doubtful setting, usable.
    Limitation,
    /// A refusal: not written unless overridden ([`OVERRIDE_FLAG`]).
    Refused,
}

impl Judgement {
    /// Where `verdict` lists its `Problem::ReferenceMismatch`: among the refusals, the
    /// limitations, or nowhere.
    pub fn of(verdict: &Verdict<f64>) -> Self {
        let mismatch = |p: &Problem<f64>| matches!(p, Problem::ReferenceMismatch { .. });
        if verdict.refusals().any(mismatch) {
            Judgement::Refused
        } else if verdict.limitations().any(mismatch) {
            Judgement::Limitation
        } else {
            Judgement::Ok
        }
    }
}

impl fmt::Display for Judgement {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Judgement::Ok => "ok",
            Judgement::Limitation => "a limitation",
            Judgement::Refused => "refused",
        })
    }
}

/// The likely cause of a mismatch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Cause {
    /// The accelerometer's and magnetometer's axis maps disagree (mirrored, swapped or reversed).
    AxisMapping,
    /// The magnetometer's counts were converted with the wrong sensitivity or unit.
    SensorScale,
    /// The field where the calibration was made was disturbed by iron or a magnet.
    MagnetOrSteel,
}

impl Cause {
    /// Short name for reports: `wrong axis mapping`, `wrong sensor scale`, `a magnet or steel
    /// nearby`.
    pub fn name(&self) -> &'static str {
        match self {
            Cause::AxisMapping => "wrong axis mapping",
            Cause::SensorScale => "wrong sensor scale",
            Cause::MagnetOrSteel => "a magnet or steel nearby",
        }
    }
}

impl fmt::Display for Cause {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// What the fit found, for [`compare_fitted`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Fitted {
    /// Mean dip, degrees (gravity-positive accelerometer, positive down).
    pub dip_deg: f64,
    /// Spread of the dip over the samples (standard deviation, degrees), when known.
    pub dip_spread_deg: Option<f64>,
    /// Mean field strength, µT, when the sensor scale is known.
    pub field_ut: Option<f64>,
}

/// The fitted calibration against the model: the differences, what the verdict made of them
/// and the likely cause.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    /// The model compared with (`WMM2025`).
    pub model: String,
    /// Where the model was evaluated.
    pub location: Location,
    /// When.
    pub date: Date,
    /// The model's dip, degrees.
    pub model_dip_deg: f64,
    /// The fitted dip, degrees.
    pub fitted_dip_deg: f64,
    /// Fitted − model dip, degrees.
    pub dip_diff_deg: f64,
    /// The fitted dip's spread, degrees, when known.
    pub dip_spread_deg: Option<f64>,
    /// The model's field, µT.
    pub model_field_ut: f64,
    /// The fitted field, µT, when the sensor scale is known.
    pub fitted_field_ut: Option<f64>,
    /// Fitted / model field.
    pub field_ratio: Option<f64>,
    /// What the core verdict made of the difference.
    pub verdict: Judgement,
    /// The likely cause, when the verdict found a mismatch or the dip spread names one.
    pub cause: Option<Cause>,
    /// Why that cause, and what to check; empty without one.
    pub explanation: String,
    /// The limits reported and used to name the cause.
    pub thresholds: Thresholds,
}

/// Compares a fitted dip (degrees), its spread over the samples when the fit knows it, and,
/// when the sensor scale is known, a fitted field strength (µT) with the model's, given what
/// the verdict made of them (`verdict`, [`Judgement::of`] the core's); see the module docs for
/// the rules. A cause is named when the verdict found a mismatch, or when the spread is beyond
/// [`Thresholds::axis_spread_deg`] (a wrong axis mapping, which a mean alone can miss: two
/// swapped horizontal axes barely move the mean near level).
pub fn compare_fitted(
    model: &FieldModel,
    fitted: &Fitted,
    t: &Thresholds,
    verdict: Judgement,
) -> Comparison {
    let model_dip = model.inclination_deg;
    let dip = fitted.dip_deg;
    let diff = dip - model_dip;
    let spread = fitted.dip_spread_deg.filter(|s| s.is_finite());
    let spread_bad = spread.is_some_and(|s| s > t.axis_spread_deg);
    let fitted_field = fitted.field_ut.filter(|f| f.is_finite());
    let ratio = fitted_field.map(|f| f / model.total_ut);

    let (cause, explanation) = if verdict == Judgement::Ok && !spread_bad {
        (None, String::new())
    } else {
        let (c, e) = name_cause(model_dip, dip, diff, spread, ratio, t);
        (Some(c), e)
    };

    Comparison {
        model: model.model.clone(),
        location: model.location,
        date: model.date,
        model_dip_deg: model_dip,
        fitted_dip_deg: dip,
        dip_diff_deg: diff,
        dip_spread_deg: spread,
        model_field_ut: model.total_ut,
        fitted_field_ut: fitted_field,
        field_ratio: ratio,
        verdict,
        cause,
        explanation,
        thresholds: *t,
    }
}

/// The cause of a mismatch, with its explanation.
fn name_cause(
    model_dip: f64,
    dip: f64,
    diff: f64,
    spread: Option<f64>,
    ratio: Option<f64>,
    t: &Thresholds,
) -> (Cause, String) {
    const CHECK_AXES: &str = "check --accel-axes and --mag-axes against the board (the \
        accelerometer's map must make a level device read z = +1 g; LSM303DLHC headers differ \
        on the order of the magnetometer's Y and Z registers)";
    let opposite =
        model_dip.abs() >= 10.0 && dip.abs() >= 2.0 && dip.signum() != model_dip.signum();
    let reversed = opposite && (dip + model_dip).abs() <= t.dip_refuse_deg;
    let spread_bad = spread.is_some_and(|s| s > t.axis_spread_deg);

    if opposite || !diff.is_finite() || diff.abs() > t.axis_dip_deg || spread_bad {
        let what = if reversed {
            format!(
                "the dip has the opposite sign ({}° where the model says {}°), steadily: the \
                 accelerometer is read as specific force instead of gravity-positive, or all \
                 three magnetometer axes are reversed",
                fmt_fixed(dip, 1),
                fmt_fixed(model_dip, 1)
            )
        } else if opposite {
            format!(
                "the dip has the opposite sign ({}° where the model says {}°): an axis of one \
                 sensor is mirrored (typically z mapped the wrong way)",
                fmt_fixed(dip, 1),
                fmt_fixed(model_dip, 1)
            )
        } else if spread_bad {
            format!(
                "the dip changes with the attitude (spread {}°, a consistent map gives under \
                 {}°): an axis of one sensor is mirrored or two axes are swapped",
                fmt_fixed(spread.unwrap_or(f64::NAN), 1),
                fmt_num(t.axis_spread_deg)
            )
        } else {
            format!(
                "the dip is {}° off, more than a disturbance of the local field explains \
                 ({}°): an axis of one sensor is mirrored or two axes are swapped",
                fmt_fixed(diff.abs(), 1),
                fmt_num(t.axis_dip_deg)
            )
        };
        return (Cause::AxisMapping, format!("{what}; {CHECK_AXES}"));
    }

    if let Some(r) = ratio {
        let off = (r - 1.0).abs();
        if let Some(unit) = unit_factor(r) {
            return (Cause::SensorScale, unit);
        }
        if off > t.field_suspect && diff.abs() <= t.dip_suspect_deg {
            let mut e = format!(
                "the field is {}× the model's with a normal dip: a constant scale error, not a \
                 disturbance (which would turn the field too); check the magnetometer's \
                 sensitivity (--mag-scale, the chip's gain setting)",
                fmt_fixed(r, 3)
            );
            if let Some(gain) = gain_ratio(r) {
                e.push_str("; the ratio matches ");
                e.push_str(&gain);
            }
            return (Cause::SensorScale, e);
        }
    }

    let field = match ratio {
        Some(r) => format!(" and the field {}", fmt_ratio(r)),
        None => String::new(),
    };
    (
        Cause::MagnetOrSteel,
        format!(
            "the dip is {}° off{field}, steadily: the local field was disturbed where the \
             calibration was made; calibrate away from steel (desks, reinforced floors, cars, \
             radiators), magnets, speakers and motors",
            fmt_signed(diff, 1)
        ),
    )
}

/// A unit mix-up: the ratio within 10 % of 10^k, k ≠ 0.
fn unit_factor(ratio: f64) -> Option<String> {
    if ratio.is_nan() || ratio <= 0.0 {
        return None;
    }
    let k = ratio.log10().round() as i32;
    if k == 0 || !(-4..=4).contains(&k) || (ratio / 10f64.powi(k) - 1.0).abs() > 0.10 {
        return None;
    }
    let fix = 10f64.powi(-k);
    Some(format!(
        "the field is {}× the model's: a unit mix-up by a factor {} (1 µT = 10 mG = 1000 nT, \
         1 G = 100 µT); multiply --mag-scale by {}",
        fmt_sig(ratio),
        fmt_sig(10f64.powi(k)),
        fmt_sig(fix)
    ))
}

/// LSM303 magnetometer sensitivities in LSB per gauss (DLHC Table 75 by gain; AGR 1.5 mG/LSB).
const GAINS: [(f64, &str); 8] = [
    (1100.0, "LSM303DLHC ±1.3 G (1100 LSB/G)"),
    (855.0, "LSM303DLHC ±1.9 G (855 LSB/G)"),
    (670.0, "LSM303DLHC ±2.5 G (670 LSB/G)"),
    (2000.0 / 3.0, "LSM303AGR (1.5 mG/LSB)"),
    (450.0, "LSM303DLHC ±4.0 G (450 LSB/G)"),
    (400.0, "LSM303DLHC ±4.7 G (400 LSB/G)"),
    (330.0, "LSM303DLHC ±5.6 G (330 LSB/G)"),
    (230.0, "LSM303DLHC ±8.1 G (230 LSB/G)"),
];

/// The pair of LSM303 gains whose ratio is nearest `ratio` (fitted / model), within 3 %.
fn gain_ratio(ratio: f64) -> Option<String> {
    let mut best: Option<(f64, usize, usize)> = None;
    for (i, (actual, _)) in GAINS.iter().enumerate() {
        for (j, (assumed, _)) in GAINS.iter().enumerate() {
            if i == j {
                continue;
            }
            // Counts converted with `assumed` LSB/G from a chip at `actual` LSB/G read
            // actual/assumed times the true field.
            let err = (ratio / (actual / assumed)).ln().abs();
            if err < 0.03f64.ln_1p() && best.is_none_or(|(e, _, _)| err < e) {
                best = Some((err, i, j));
            }
        }
    }
    best.map(|(_, i, j)| format!("a chip set to {} converted as {}", GAINS[i].1, GAINS[j].1))
}

impl Comparison {
    /// When the verdict refused the calibration for this mismatch: the error naming the
    /// differences, the cause and the override.
    pub fn refusal(&self) -> Option<CliError> {
        if self.verdict != Judgement::Refused {
            return None;
        }
        let cause = self.cause.map_or("unknown", |c| c.name());
        Some(
            CliError::new(
                ErrorKind::Refused,
                format!(
                    "the calibration disagrees with the {} field at {} on {}: {}; likely cause: {cause}",
                    self.model,
                    self.location,
                    self.date,
                    self.differences()
                ),
            )
            .hint(format!(
                "{}; to keep this calibration anyway pass {OVERRIDE_FLAG}",
                self.explanation
            )),
        )
    }

    /// `dip +0.3°, field +2.0 %` (or `field not checked`).
    fn differences(&self) -> String {
        let field = match self.field_ratio {
            Some(r) => format!("field {}", fmt_ratio(r)),
            None => "field not checked".to_string(),
        };
        format!("dip {}°, {field}", fmt_signed(self.dip_diff_deg, 2))
    }
}

impl fmt::Display for Comparison {
    /// A few report lines:
    ///
    /// ```text
    /// location check: WMM2025 at 49.2231°N 17.6625°E 250 m, 2026-06-01
    ///   dip:     66.07° fitted, 65.77° expected: +0.30° (a limitation beyond 2°, refused beyond 5°)
    ///   field:   50.54 µT fitted, 49.55 µT expected: +2.0 % (a limitation beyond 7 %, refused beyond 15 %)
    ///   verdict: ok
    /// ```
    ///
    /// or, refused (or a limitation), with the cause and what to check:
    ///
    /// ```text
    ///   verdict: refused — likely cause: wrong sensor scale: the field is 10× the model's: a unit
    ///   mix-up by a factor 10 (1 µT = 10 mG = 1000 nT, 1 G = 100 µT); multiply --mag-scale by 0.1
    /// ```
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let t = &self.thresholds;
        writeln!(
            f,
            "location check: {} at {}, {}",
            self.model, self.location, self.date
        )?;
        let spread = match self.dip_spread_deg {
            Some(s) => format!(", spread {}°", fmt_fixed(s, 2)),
            None => String::new(),
        };
        writeln!(
            f,
            "  dip:     {}° fitted, {}° expected: {}°{spread} (a limitation beyond {}°, refused beyond {}°)",
            fmt_fixed(self.fitted_dip_deg, 2),
            fmt_fixed(self.model_dip_deg, 2),
            fmt_signed(self.dip_diff_deg, 2),
            fmt_num(t.dip_suspect_deg),
            fmt_num(t.dip_refuse_deg),
        )?;
        match (self.fitted_field_ut, self.field_ratio) {
            (Some(fitted), Some(r)) => writeln!(
                f,
                "  field:   {} µT fitted, {} µT expected: {} (a limitation beyond {} %, refused beyond {} %)",
                fmt_fixed(fitted, 2),
                fmt_fixed(self.model_field_ut, 2),
                fmt_ratio(r),
                fmt_num(t.field_suspect * 100.0),
                fmt_num(t.field_refuse * 100.0),
            )?,
            _ => writeln!(
                f,
                "  field:   not checked (sensor scale unknown), {} µT expected",
                fmt_fixed(self.model_field_ut, 2)
            )?,
        }
        match (self.verdict, self.cause) {
            (verdict, None) => write!(f, "  verdict: {verdict}"),
            (Judgement::Ok, Some(cause)) => write!(
                f,
                "  verdict: ok; the dip spread's likely cause: {cause}: {}",
                self.explanation
            ),
            (verdict, Some(cause)) => write!(
                f,
                "  verdict: {verdict} — likely cause: {cause}: {}",
                self.explanation
            ),
        }
    }
}

/// `12.345` with `digits` decimals (no `-0.00`).
fn fmt_fixed(v: f64, digits: usize) -> String {
    let s = format!("{v:.digits$}");
    match s.strip_prefix('-') {
        Some(rest) if !rest.bytes().any(|b| (b'1'..=b'9').contains(&b)) => rest.to_string(),
        _ => s,
    }
}

/// `+1.25` / `-1.25` / `0.00`.
fn fmt_signed(v: f64, digits: usize) -> String {
    let s = fmt_fixed(v, digits);
    if s.starts_with('-') || !s.bytes().any(|b| (b'1'..=b'9').contains(&b)) {
        s
    } else {
        format!("+{s}")
    }
}

/// `+2.0 %`.
fn fmt_percent(fraction: f64) -> String {
    format!("{} %", fmt_signed(fraction * 100.0, 1))
}

/// A field ratio as a difference: `+2.0 %` near 1, `10×` (of the model's) beyond 2 or 1/2.
fn fmt_ratio(ratio: f64) -> String {
    if (0.5..=2.0).contains(&ratio) {
        fmt_percent(ratio - 1.0)
    } else {
        format!("{}×", fmt_sig(ratio))
    }
}

/// A number with no trailing zeros: `2`, `0.07`, `850000`, `-120`.
fn fmt_num(v: f64) -> String {
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".to_string()
    } else {
        s.to_string()
    }
}

/// Three significant figures: `10.1`, `0.001`, `1000`.
fn fmt_sig(v: f64) -> String {
    if v >= 100.0 {
        format!("{v:.0}")
    } else if v >= 1.0 {
        let s = format!("{v:.2}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        let digits = (2 - v.log10().floor() as i32).max(0) as usize;
        let s = format!("{v:.digits$}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}
