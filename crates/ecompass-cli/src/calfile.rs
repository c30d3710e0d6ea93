//! The calibration file: JSON, `"format": "ecompass-calibration/1"`, matrices row-major.
//!
//! ```json
//! { "format": "ecompass-calibration/1",
//!   "accel": { "matrix": [[..],[..],[..]], "offset": [..] },   // A = matrix·R + offset
//!   "mag":   { "matrix": [[..],[..],[..]], "offset": [..] },   // M = matrix·(R − offset)
//!   "field": 48.1, "field_unit": "uT", "dip_deg": 66.2, ... }
//! ```
//! Readers refuse an unknown `format`, wrong shapes, non-finite or singular matrices, files
//! over [`MAX_CALIBRATION_BYTES`], and any field that is not what it claims (axis maps that do
//! not parse, dates that are not dates, free text with control characters).
//! Writers replace the file atomically (temporary file, then rename) and keep the previous
//! file as `NAME.bak` (a hard link renamed into place: atomic too; see [`crate::atomic`]).

use crate::cli_err;
use crate::error::CliResult;
use ecompass_core::{AccelCalibration, AxisMap, Calibration, MagCalibration};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The only format this version reads and writes.
pub const FORMAT: &str = "ecompass-calibration/1";

/// Chip-to-body axis maps the calibration was made with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AxesRecord {
    /// Accelerometer map, e.g. `-x+y+z`.
    pub accel: String,
    /// Magnetometer map, e.g. `+x-y-z`.
    pub mag: String,
}

/// A calibration file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationFile {
    /// Always [`FORMAT`].
    pub format: String,
    /// Accelerometer model, `A = matrix·R + offset` (g).
    pub accel: AccelCalibration<f64>,
    /// Magnetometer model, `M = matrix·(R − offset)`.
    pub mag: MagCalibration<f64>,
    /// Mean |M| after calibration, in `field_unit`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub field: Option<f64>,
    /// Unit of `field`: `uT` when the sensor scale was known, else `raw`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub field_unit: Option<String>,
    /// Mean dip (inclination) in degrees, positive down.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dip_deg: Option<f64>,
    /// Axis maps applied to the raw readings before the models.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axes: Option<AxesRecord>,
    /// Axis maps the fit applied to the columns of its sample files, when not `axes`:
    /// `calibrate` and `record` save samples already in body axes (`+x+y+z`), while `axes` is
    /// the chip's map. `heading --input` applies these (else `axes`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input_axes: Option<AxesRecord>,
    /// Sensor name, e.g. `LSM303AGR`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor: Option<String>,
    /// UTC date the calibration was made, `YYYY-MM-DD`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub created: Option<String>,
    /// The quality report of the fit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quality: Option<crate::quality::Quality>,
    /// Where and when the calibration was made, with the World Magnetic Model's field there.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub location: Option<crate::location::FieldModel>,
}

impl CalibrationFile {
    /// A file holding `accel` and `mag` and nothing else yet.
    pub fn new(accel: AccelCalibration<f64>, mag: MagCalibration<f64>) -> Self {
        CalibrationFile {
            format: FORMAT.to_string(),
            accel,
            mag,
            field: None,
            field_unit: None,
            dip_deg: None,
            axes: None,
            input_axes: None,
            sensor: None,
            created: Some(crate::date::Date::today_utc().to_string()),
            quality: None,
            location: None,
        }
    }

    /// The core's calibration, with the reference field and dip when recorded.
    pub fn calibration(&self) -> Calibration<f64> {
        let calibration = Calibration::new(self.accel, self.mag);
        match (self.field, self.dip_deg) {
            (Some(field), Some(dip)) => calibration.with_reference(field, dip.to_radians()),
            _ => calibration,
        }
    }

    /// Checks every number: finite, invertible matrices, a positive field.
    pub fn validate(&self) -> Result<(), String> {
        if self.format != FORMAT {
            return Err(format!(
                "unknown format {:?} (this version reads {FORMAT:?})",
                self.format
            ));
        }
        for (name, matrix, offset) in [
            ("accel", &self.accel.matrix, &self.accel.offset),
            ("mag", &self.mag.matrix, &self.mag.offset),
        ] {
            if !matrix
                .iter()
                .flatten()
                .chain(offset.iter())
                .all(|x| x.is_finite())
            {
                return Err(format!("{name}: a matrix or offset entry is not finite"));
            }
            let m = nalgebra::Matrix3::from_fn(|i, j| matrix[i][j]);
            let scale = m.abs().max();
            if scale == 0.0 || m.determinant().abs() <= 1e-12 * scale.powi(3) {
                return Err(format!("{name}: the matrix is singular"));
            }
        }
        if let Some(field) = self.field {
            if !(field.is_finite() && field > 0.0) {
                return Err(format!("field {field} is not a positive number"));
            }
        }
        if let Some(dip) = self.dip_deg {
            if !(dip.is_finite() && dip.abs() <= 90.0) {
                return Err(format!("dip_deg {dip} is not an angle in [-90, 90]"));
            }
        }
        if let Some(unit) = &self.field_unit {
            if !FIELD_UNITS.contains(&unit.as_str()) {
                return Err(format!(
                    "field_unit {} is not one of {}",
                    quoted(unit),
                    FIELD_UNITS.join(", ")
                ));
            }
        }
        for axes in [&self.axes, &self.input_axes].into_iter().flatten() {
            axes.maps()?;
        }
        if let Some(created) = &self.created {
            created
                .parse::<crate::date::Date>()
                .map_err(|_| format!("created {} is not a date YYYY-MM-DD", quoted(created)))?;
        }
        if let Some(sensor) = &self.sensor {
            if sensor.chars().count() > MAX_TEXT_CHARS || sensor.chars().any(char::is_control) {
                return Err(format!(
                    "sensor {} is not a name (at most {MAX_TEXT_CHARS} characters, no control characters)",
                    quoted(sensor)
                ));
            }
        }
        if let Some(model) = &self.location {
            check_model(model)?;
        }
        Ok(())
    }
}

/// Units `field` may be stated in.
pub const FIELD_UNITS: [&str; 8] = ["uT", "nT", "mT", "gauss", "G", "mG", "raw", "counts"];

/// Longest free-text field (the sensor's name), characters.
pub const MAX_TEXT_CHARS: usize = 200;

/// Text for a message: quoted and escaped, cut to 60 characters.
fn quoted(text: &str) -> String {
    let short: String = text.chars().take(60).collect();
    let more = if short.len() < text.len() { "…" } else { "" };
    format!("{short:?}{more}")
}

/// Checks the World Magnetic Model record: a known model, a place on Earth, finite numbers.
fn check_model(model: &crate::location::FieldModel) -> Result<(), String> {
    if !(model.model.len() <= 16 && model.model.chars().all(|c| c.is_ascii_alphanumeric())) {
        return Err(format!(
            "location.model {} is not a model name",
            quoted(&model.model)
        ));
    }
    let place = &model.location;
    crate::location::Location::new(place.lat_deg, place.lon_deg, place.alt_m)
        .map_err(|e| format!("location.location: {e}"))?;
    for (name, value) in [
        ("declination_deg", model.declination_deg),
        ("inclination_deg", model.inclination_deg),
        ("total_ut", model.total_ut),
        ("horizontal_ut", model.horizontal_ut),
        ("declination_sigma_deg", model.declination_sigma_deg),
        ("inclination_sigma_deg", model.inclination_sigma_deg),
        ("total_sigma_ut", model.total_sigma_ut),
    ] {
        if !value.is_finite() {
            return Err(format!("location.{name} {value} is not finite"));
        }
    }
    Ok(())
}

impl AxesRecord {
    /// The (accelerometer, magnetometer) maps; either may be mirrored (a magnetometer die
    /// left-handed relative to the accelerometer needs a mirrored map).
    pub fn maps(&self) -> Result<(AxisMap, AxisMap), String> {
        let accel = AxisMap::parse_mirrored(&self.accel)
            .map_err(|e| format!("axes.accel {} is not an axis map: {e}", quoted(&self.accel)))?;
        let mag = AxisMap::parse_mirrored(&self.mag)
            .map_err(|e| format!("axes.mag {} is not an axis map: {e}", quoted(&self.mag)))?;
        Ok((accel, mag))
    }
}

/// Largest calibration file read, bytes (a calibration is a few KB): a bigger file, or an
/// endless stream such as `/dev/zero`, is refused after this many bytes.
pub const MAX_CALIBRATION_BYTES: u64 = 4 << 20;

/// Reads and validates a calibration file (at most [`MAX_CALIBRATION_BYTES`]).
pub fn read(path: &Path) -> CliResult<CalibrationFile> {
    use std::io::Read;
    let cannot =
        |e: std::io::Error| cli_err!(Input, "cannot read calibration {}: {e}", path.display());
    let file = std::fs::File::open(path).map_err(cannot)?;
    let mut bytes = Vec::new();
    file.take(MAX_CALIBRATION_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(cannot)?;
    if bytes.len() as u64 > MAX_CALIBRATION_BYTES {
        return Err(cli_err!(
            Input,
            "{} is not a usable calibration: it is longer than {} MiB (a calibration is a few KB)",
            path.display(),
            MAX_CALIBRATION_BYTES >> 20
        )
        .hint("give the JSON file that `fit` or `calibrate` wrote"));
    }
    let text = String::from_utf8(bytes).map_err(|e| {
        cli_err!(
            Input,
            "{} is not a usable calibration: not UTF-8 text (byte {})",
            path.display(),
            e.utf8_error().valid_up_to() + 1
        )
    })?;
    parse(&text).map_err(|message| {
        cli_err!(
            Input,
            "{} is not a usable calibration: {message}",
            path.display()
        )
    })
}

/// Parses and validates calibration JSON text.
pub fn parse(text: &str) -> Result<CalibrationFile, String> {
    let value: serde_json::Value =
        serde_json::from_str(text).map_err(|e| format!("not JSON ({e})"))?;
    match value.get("format").and_then(|f| f.as_str()) {
        Some(FORMAT) => {}
        Some(other) => {
            return Err(format!(
                "unknown format {other:?} (this version reads {FORMAT:?})"
            ))
        }
        None => return Err(format!("no \"format\" field (expected {FORMAT:?})")),
    }
    check_shapes(&value)?;
    let file: CalibrationFile = serde_json::from_value(value).map_err(|e| e.to_string())?;
    file.validate()?;
    Ok(file)
}

/// What a JSON value is, for messages.
fn kind_of(value: &serde_json::Value) -> String {
    use serde_json::Value;
    match value {
        Value::Null => "null".into(),
        Value::Bool(_) => "a boolean".into(),
        Value::Number(_) => "a number".into(),
        Value::String(_) => "a string".into(),
        Value::Array(a) => format!("an array of {}", a.len()),
        Value::Object(_) => "an object".into(),
    }
}

/// Checks that `accel` and `mag` hold a 3×3 `matrix` and a 3-vector `offset` of numbers,
/// naming the field that does not (serde's own message names no field).
fn check_shapes(value: &serde_json::Value) -> Result<(), String> {
    let three = |v: &serde_json::Value, what: &str| -> Result<(), String> {
        match v.as_array() {
            Some(items) if items.len() == 3 => match items.iter().position(|x| !x.is_number()) {
                Some(k) => Err(format!(
                    "{what}: entry {} is {}, not a number",
                    k + 1,
                    items.get(k).map_or_else(String::new, kind_of)
                )),
                None => Ok(()),
            },
            _ => Err(format!("{what}: expected 3 numbers, found {}", kind_of(v))),
        }
    };
    for name in ["accel", "mag"] {
        let part = value
            .get(name)
            .ok_or_else(|| format!("no \"{name}\" field"))?;
        let matrix = part
            .get("matrix")
            .ok_or_else(|| format!("{name}: no \"matrix\" field"))?;
        match matrix.as_array() {
            Some(rows) if rows.len() == 3 => {
                for (i, row) in rows.iter().enumerate() {
                    three(row, &format!("{name}.matrix row {}", i + 1))?;
                }
            }
            _ => {
                return Err(format!(
                    "{name}.matrix: expected 3 rows of 3 numbers, found {}",
                    kind_of(matrix)
                ))
            }
        }
        let offset = part
            .get("offset")
            .ok_or_else(|| format!("{name}: no \"offset\" field"))?;
        three(offset, &format!("{name}.offset"))?;
    }
    Ok(())
}

/// The chip a sensor description names (`LSM303AGR` or `LSM303DLHC`), if any.
pub fn chip_named(sensor: &str) -> Option<&'static str> {
    let upper = sensor.to_ascii_uppercase();
    ["LSM303DLHC", "LSM303AGR"]
        .into_iter()
        .find(|chip| upper.contains(chip))
}

impl CalibrationFile {
    /// Checks that the calibration was made for the chip `live` describes (e.g. `LSM303AGR on
    /// /dev/i2c-1`): the chips' counts have different scales and axes, so another chip's
    /// calibration gives wrong vectors. Passes when either side names no known chip.
    pub fn check_sensor(&self, live: &str) -> Result<(), String> {
        let made = self.sensor.as_deref().and_then(chip_named);
        match (made, chip_named(live)) {
            (Some(made), Some(now)) if made != now => Err(format!(
                "the calibration was made for an {made}, but this is an {now}: its counts have another scale"
            )),
            _ => Ok(()),
        }
    }
}

/// Writes `file` to `path` atomically; an existing file is kept as `path.bak`.
pub fn write(path: &Path, file: &CalibrationFile) -> CliResult<()> {
    file.validate()
        .map_err(|m| cli_err!(Output, "refusing to write an invalid calibration: {m}"))?;
    let mut text = serde_json::to_string_pretty(file)
        .map_err(|e| cli_err!(Output, "cannot encode the calibration: {e}"))?;
    text.push('\n');
    crate::atomic::write_atomic(path, text.as_bytes(), true)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> CalibrationFile {
        let mut f = CalibrationFile::new(
            AccelCalibration::new(
                [[1e-3, 0.0, 0.0], [0.0, 1e-3, 0.0], [0.0, 0.0, 1e-3]],
                [0.01, 0.0, 0.0],
            ),
            MagCalibration::new(
                [[1.0, 0.1, 0.0], [0.1, 1.0, 0.0], [0.0, 0.0, 1.0]],
                [5.0, 6.0, 7.0],
            ),
        );
        f.field = Some(48.0);
        f.dip_deg = Some(66.0);
        f
    }

    #[test]
    fn round_trips_and_keeps_the_reference() {
        let text = serde_json::to_string(&sample()).unwrap();
        let back = parse(&text).unwrap();
        assert_eq!(back, sample());
        let reference = back.calibration().reference.unwrap();
        assert!((reference.dip - 66f64.to_radians()).abs() < 1e-12);
    }

    #[test]
    fn refuses_bad_files() {
        let good = serde_json::to_value(sample()).unwrap();
        let with = |key: &str, value: serde_json::Value| {
            let mut v = good.clone();
            v[key] = value;
            parse(&v.to_string())
        };
        assert!(with("format", "ecompass-calibration/2".into())
            .unwrap_err()
            .contains("unknown format"));
        let mut no_format = good.clone();
        no_format.as_object_mut().unwrap().remove("format");
        assert!(parse(&no_format.to_string())
            .unwrap_err()
            .contains("no \"format\""));
        assert!(with(
            "accel",
            serde_json::json!({"matrix": [[1, 0], [0, 1]], "offset": [0, 0, 0]})
        )
        .is_err());
        let singular =
            serde_json::json!({"matrix": [[1, 2, 3], [2, 4, 6], [0, 0, 1]], "offset": [0, 0, 0]});
        assert!(with("mag", singular).unwrap_err().contains("singular"));
        assert!(with("field", (-3.0).into())
            .unwrap_err()
            .contains("positive"));
        assert!(parse("{not json").unwrap_err().contains("not JSON"));
        // JSON has no NaN; a huge exponent overflows to infinity and is refused.
        let text = good.to_string().replacen("0.01", "1e999", 1);
        assert!(parse(&text).is_err());
    }

    #[test]
    fn atomic_write_keeps_a_backup() {
        let dir = std::env::temp_dir().join(format!("ecompass-calfile-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("cal.json");
        write(&path, &sample()).unwrap();
        let mut second = sample();
        second.field = Some(50.0);
        write(&path, &second).unwrap();
        assert_eq!(read(&path).unwrap().field, Some(50.0));
        assert_eq!(read(&dir.join("cal.json.bak")).unwrap().field, Some(48.0));
        // An invalid calibration is never written, and the existing file is untouched.
        let mut bad = sample();
        bad.mag.matrix = [[0.0; 3]; 3];
        assert!(write(&path, &bad).is_err());
        assert_eq!(read(&path).unwrap().field, Some(50.0));
        // A missing folder gives a clear error.
        let e = write(&dir.join("no/such/dir/cal.json"), &sample()).unwrap_err();
        assert!(e.to_string().contains("cannot write"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
