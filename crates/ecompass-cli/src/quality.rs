//! The quality record of a calibration: the `quality` object of the calibration JSON, and what
//! `fit --json` and `calibrate --json` print.
//!
//! [`Quality::of_session`] and [`Quality::of_shots`] build it from the core fit's report (a
//! session, or static shots); the checks after the fit add their findings to it
//! (`unit_refusal`, `suggested_mag_axes`, `model_comparison`, ...). Every field is optional:
//! a record read from a file may hold any of them, and an absent one is not written.
//!
//! The JSON is written with its keys in alphabetical order, nested objects too (as every
//! version has written it). Reading is tolerant: a key this version does not know, or a known
//! key whose value is not of its type (or would not be written back the same), is kept in
//! [`Quality::extra`] and written back as it was, so `report` and `export --format json` read
//! and keep files of other versions.

use crate::location::Comparison;
use ecompass_core::fit::session::{Quality as FitQuality, Report, Verdict};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

/// A value the record may state as unknown: `None` is not in the record, `Some(None)` is
/// written as `null`, `Some(Some(v))` as the value.
pub type Nullable<T> = Option<Option<T>>;

/// The accelerometer fit of a session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AccelQuality {
    /// How it was fitted (the core's `AccelMethod`, as text).
    pub method: String,
    /// RMS of |A| − 1 g over the still samples (over the quasi-static blocks when the
    /// recording has no still pose), mg.
    pub magnitude_rms_mg: f64,
    /// The six positions (or still blocks) used.
    pub positions: Vec<PositionQuality>,
}

/// One position (or still block) of the accelerometer fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PositionQuality {
    /// The Table 1 position, 1-6; `null` for an unlabelled still block.
    pub position: Option<u8>,
    /// Samples in it.
    pub samples: usize,
    /// Its residual |A| − 1 g, mg.
    pub residual_mg: f64,
    /// Its noise, mg.
    pub noise_mg: f64,
}

/// The field strength expected with `--field-ut`, against the fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExpectedField {
    /// The expected field, µT.
    pub expected_ut: f64,
    /// Fitted / expected − 1, percent; `null` when the sensor scale is unknown.
    pub difference_percent: Option<f64>,
}

/// The run alignment: whether it was applied (shots), or its report (a session whose runs
/// aligned the body axes).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum RunAlignment {
    /// Shots: whether the runs aligned the body axes.
    Applied(bool),
    /// A session: the alignment's report.
    Report(String),
}

/// The quality record (see the [module documentation](self)).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(from = "Map<String, Value>", into = "Map<String, Value>")]
pub struct Quality {
    /// Whether the core's verdict accepts the fit (a later check may set it to `false`).
    pub accepted: Option<bool>,
    /// Why the verdict refuses the fit.
    pub refusals: Option<Vec<String>>,
    /// What the fit cannot determine from these data.
    pub limitations: Option<Vec<String>>,
    /// Shots fitted (a fit of static shots).
    pub shots: Option<usize>,
    /// Mean calibrated |M|, in the calibration's unit.
    pub field: Option<f64>,
    /// The field in µT, when the sensor scale is known.
    pub field_ut: Nullable<f64>,
    /// RMS of |M| / field − 1, percent.
    pub field_rms_percent: Option<f64>,
    /// Mean dip, degrees (unknown without gravity).
    pub dip_deg: Nullable<f64>,
    /// Spread of the dip over the samples, degrees.
    pub dip_spread_deg: Nullable<f64>,
    /// Field directions covered, percent of the cells.
    pub coverage_percent: Option<f64>,
    /// Estimated heading uncertainty from the calibration, degrees.
    pub heading_uncertainty_deg: Option<f64>,
    /// The magnetometer model fitted.
    pub mag_model: Option<String>,
    /// Why that model (a session).
    pub mag_model_reason: Option<String>,
    /// Magnetometer samples used (a session).
    pub mag_samples_used: Option<usize>,
    /// Magnetometer samples rejected as outliers (a session).
    pub mag_samples_rejected: Option<usize>,
    /// The misalignment between the sensors, degrees, when determined.
    pub misalignment_deg: Nullable<f64>,
    /// The accelerometer fit (a session; `null` when the accelerometer was given).
    pub accel: Nullable<AccelQuality>,
    /// The `--field-ut` comparison (a session; `null` without one).
    pub expected_field: Nullable<ExpectedField>,
    /// The comparison with the World Magnetic Model (`--location`).
    pub model_comparison: Option<Comparison>,
    /// The run alignment.
    pub run_alignment: Option<RunAlignment>,
    /// The run alignment's rotation, degrees (a session whose runs aligned it).
    pub run_alignment_deg: Option<f64>,
    /// Why the runs of a session did not align the body axes.
    pub run_alignment_error: Option<String>,
    /// The magnetometer axis map that makes the dip constant, when the given one does not.
    pub suggested_mag_axes: Option<String>,
    /// Why the field strength was refused (not Earth's in the unit the file states).
    pub unit_refusal: Option<String>,
    /// Why the accelerometer was refused (an offset no accelerometer has).
    pub accel_refusal: Option<String>,
    /// Reads that failed on the bus and were retried (`calibrate`).
    pub failed_reads: Option<u64>,
    /// The report as text (a fit of static shots).
    pub report: Option<String>,
    /// Keys this version does not know, or whose values are not of their type: kept as read.
    pub extra: Map<String, Value>,
}

impl Quality {
    /// The figures every fit reports, from the core's verdict and quality.
    fn common(verdict: &Verdict<f64>, q: &FitQuality<f64>, field_ut: Option<f64>) -> Self {
        Quality {
            accepted: Some(verdict.accepted()),
            refusals: Some(verdict.refusals().map(|p| p.to_string()).collect()),
            limitations: Some(verdict.limitations().map(|p| p.to_string()).collect()),
            field: Some(q.field),
            field_ut: Some(field_ut),
            field_rms_percent: Some(q.field_rms * 100.0),
            coverage_percent: Some(q.coverage * 100.0),
            heading_uncertainty_deg: Some(q.heading_uncertainty.to_degrees()),
            ..Quality::default()
        }
    }

    /// The record of a session fit (with its run alignment when it had runs); `field_ut` is the
    /// field in µT when the sensor scale is known, `expected_ut` the `--field-ut` given.
    pub fn of_session(
        report: &Report<f64>,
        field_ut: Option<f64>,
        expected_ut: Option<f64>,
    ) -> Self {
        let q = &report.quality;
        // No dip without gravity (a magnetometer-only file).
        let dip_known = report.calibration.reference.is_some();
        let accel = report.accel.as_ref().map(|fit| AccelQuality {
            method: fit.method.to_string(),
            // With no static pose (a tumble that never pauses), the quasi-static blocks'.
            magnitude_rms_mg: match &fit.sphere {
                Ok(sphere) if fit.position_count + fit.poses_used == 0 => sphere.rms * 1e3,
                _ => fit.magnitude_rms * 1e3,
            },
            positions: fit
                .positions()
                .map(|p| PositionQuality {
                    position: p.label.map(|l| l.number()),
                    samples: p.count,
                    residual_mg: p.residual_mg,
                    noise_mg: p.noise_mg,
                })
                .collect(),
        });
        let (run_alignment, run_alignment_deg, run_alignment_error) = match &report.runs {
            Some(Ok(alignment)) => (
                Some(RunAlignment::Report(alignment.to_string())),
                Some(alignment.angle_deg()),
                None,
            ),
            Some(Err(e)) => (None, None, Some(e.to_string())),
            None => (None, None, None),
        };
        let expected_field = expected_ut.map(|expected| ExpectedField {
            expected_ut: expected,
            difference_percent: field_ut.map(|f| (f / expected - 1.0) * 100.0),
        });
        Quality {
            dip_deg: Some(dip_known.then(|| q.dip.to_degrees())),
            dip_spread_deg: Some(dip_known.then(|| q.dip_spread.to_degrees())),
            mag_model: Some(report.mag.fit.model.to_string()),
            mag_model_reason: Some(report.mag.reason.to_string()),
            mag_samples_used: Some(q.mag_used),
            mag_samples_rejected: Some(q.mag_rejected),
            misalignment_deg: Some(report.misalignment.as_ref().ok().map(|m| m.angle_deg())),
            accel: Some(accel),
            expected_field: Some(expected_field),
            run_alignment,
            run_alignment_deg,
            run_alignment_error,
            ..Quality::common(&report.verdict, q, field_ut)
        }
    }

    /// The record of a fit of static shots, with its text `report`; `field_ut` is the field
    /// in µT when the sensor scale is known.
    pub fn of_shots(result: &Report<f64>, report: &str, field_ut: Option<f64>) -> Self {
        let q = &result.quality;
        Quality {
            shots: Some(result.inputs),
            dip_deg: Some(Some(q.dip.to_degrees())),
            dip_spread_deg: Some(Some(q.dip_spread.to_degrees())),
            mag_model: Some(result.mag.fit.model.to_string()),
            misalignment_deg: Some(result.misalignment.as_ref().ok().map(|m| m.angle_deg())),
            run_alignment: Some(RunAlignment::Applied(matches!(result.runs, Some(Ok(_))))),
            report: Some(report.to_string()),
            ..Quality::common(&result.verdict, q, field_ut)
        }
    }

    /// Marks the fit refused by a check after the core's verdict.
    pub fn refuse(&mut self) {
        self.accepted = Some(false);
    }

    /// The record as a JSON object (the keys in alphabetical order).
    pub fn to_json(&self) -> Map<String, Value> {
        self.clone().into()
    }
}

/// Adds `value` under `key` when it is there.
fn put<T: Serialize>(map: &mut Map<String, Value>, key: &str, value: &Option<T>) {
    // A value of these types always converts; non-finite numbers become `null`.
    if let Some(json) = value.as_ref().and_then(|v| serde_json::to_value(v).ok()) {
        map.insert(key.to_string(), json);
    }
}

/// Takes `key` out of `map` when it holds a `T` that writes back as the same JSON; any other
/// value (another type, keys `T` does not know, `48` for a float that would be `48.0`) stays
/// in `map`, to be written back as it was.
fn take<T: Serialize + DeserializeOwned>(map: &mut Map<String, Value>, key: &str) -> Option<T> {
    let value = map.remove(key)?;
    match T::deserialize(&value) {
        Ok(typed) if serde_json::to_value(&typed).is_ok_and(|v| v == value) => Some(typed),
        _ => {
            map.insert(key.to_string(), value);
            None
        }
    }
}

impl From<Quality> for Map<String, Value> {
    fn from(q: Quality) -> Self {
        let mut map = q.extra;
        put(&mut map, "accepted", &q.accepted);
        put(&mut map, "refusals", &q.refusals);
        put(&mut map, "limitations", &q.limitations);
        put(&mut map, "shots", &q.shots);
        put(&mut map, "field", &q.field);
        put(&mut map, "field_ut", &q.field_ut);
        put(&mut map, "field_rms_percent", &q.field_rms_percent);
        put(&mut map, "dip_deg", &q.dip_deg);
        put(&mut map, "dip_spread_deg", &q.dip_spread_deg);
        put(&mut map, "coverage_percent", &q.coverage_percent);
        put(
            &mut map,
            "heading_uncertainty_deg",
            &q.heading_uncertainty_deg,
        );
        put(&mut map, "mag_model", &q.mag_model);
        put(&mut map, "mag_model_reason", &q.mag_model_reason);
        put(&mut map, "mag_samples_used", &q.mag_samples_used);
        put(&mut map, "mag_samples_rejected", &q.mag_samples_rejected);
        put(&mut map, "misalignment_deg", &q.misalignment_deg);
        put(&mut map, "accel", &q.accel);
        put(&mut map, "expected_field", &q.expected_field);
        put(&mut map, "model_comparison", &q.model_comparison);
        put(&mut map, "run_alignment", &q.run_alignment);
        put(&mut map, "run_alignment_deg", &q.run_alignment_deg);
        put(&mut map, "run_alignment_error", &q.run_alignment_error);
        put(&mut map, "suggested_mag_axes", &q.suggested_mag_axes);
        put(&mut map, "unit_refusal", &q.unit_refusal);
        put(&mut map, "accel_refusal", &q.accel_refusal);
        put(&mut map, "failed_reads", &q.failed_reads);
        put(&mut map, "report", &q.report);
        map
    }
}

impl From<Map<String, Value>> for Quality {
    fn from(mut map: Map<String, Value>) -> Self {
        let m = &mut map;
        Quality {
            accepted: take(m, "accepted"),
            refusals: take(m, "refusals"),
            limitations: take(m, "limitations"),
            shots: take(m, "shots"),
            field: take(m, "field"),
            field_ut: take(m, "field_ut"),
            field_rms_percent: take(m, "field_rms_percent"),
            dip_deg: take(m, "dip_deg"),
            dip_spread_deg: take(m, "dip_spread_deg"),
            coverage_percent: take(m, "coverage_percent"),
            heading_uncertainty_deg: take(m, "heading_uncertainty_deg"),
            mag_model: take(m, "mag_model"),
            mag_model_reason: take(m, "mag_model_reason"),
            mag_samples_used: take(m, "mag_samples_used"),
            mag_samples_rejected: take(m, "mag_samples_rejected"),
            misalignment_deg: take(m, "misalignment_deg"),
            accel: take(m, "accel"),
            expected_field: take(m, "expected_field"),
            model_comparison: take(m, "model_comparison"),
            run_alignment: take(m, "run_alignment"),
            run_alignment_deg: take(m, "run_alignment_deg"),
            run_alignment_error: take(m, "run_alignment_error"),
            suggested_mag_axes: take(m, "suggested_mag_axes"),
            unit_refusal: take(m, "unit_refusal"),
            accel_refusal: take(m, "accel_refusal"),
            failed_reads: take(m, "failed_reads"),
            report: take(m, "report"),
            extra: map,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_keys_and_values_of_other_types_are_kept_as_read() {
        let text = concat!(
            r#"{"accel":null,"accepted":"yes","dip_deg":null,"expected_field":{"expected_ut":48.0,"#,
            r#""new":1},"field":48,"field_rms_percent":0.5,"padding":"x","run_alignment":true,"#,
            r#""shots":3}"#
        );
        let q: Quality = serde_json::from_str(text).unwrap();
        assert_eq!(q.accel, Some(None));
        assert_eq!(q.dip_deg, Some(None));
        assert_eq!(q.field_rms_percent, Some(0.5));
        assert_eq!(q.run_alignment, Some(RunAlignment::Applied(true)));
        assert_eq!(q.shots, Some(3));
        // Not of their types, or not written back the same: kept as read.
        assert_eq!(
            (q.accepted, q.field, &q.expected_field),
            (None, None, &None)
        );
        assert_eq!(q.extra.len(), 4);
        // Written back the same, the keys in alphabetical order.
        assert_eq!(serde_json::to_string(&q).unwrap(), text);
        // A session's run alignment is its report.
        let q: Quality = serde_json::from_str(r#"{"run_alignment":"rotation 0.04°"}"#).unwrap();
        assert_eq!(
            q.run_alignment,
            Some(RunAlignment::Report("rotation 0.04°".into()))
        );
    }
}
