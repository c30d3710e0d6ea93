//! Sample files: CSV with a header, columns `ax,ay,az,mx,my,mz` (raw readings in body axes),
//! optional `t` (seconds), `position` (1-6, seed Table 1) and `run`; other columns are ignored.
//!
//! A column may carry its unit as a suffix: `ax_g`, `ax_mg`, `ax_mps2`; `mx_uT`, `mx_nT`,
//! `mx_gauss` (or `mx_G`), `mx_mG`, `mx_counts`. The unit lets the quality report state the field
//! in µT; without one the readings are taken as raw counts of unknown scale.

use crate::cli_err;
use crate::error::{CliError, CliResult};
use std::fs::File;
use std::io::{BufReader, Read, Write};
use std::path::Path;

/// Largest sample file read (bytes): bigger files are refused with a message, not half-read.
pub const MAX_FILE_BYTES: u64 = 2 << 30;

/// Most data rows read (about 11 hours at 50 Hz): a longer stream (a pipe has no size to check)
/// is refused at that row, so memory stays bounded (about 250 MB of rows).
pub const MAX_ROWS: usize = 2_000_000;

/// Longest line accepted (bytes): a longer one is refused, so a line that never ends cannot
/// fill memory.
pub const MAX_LINE_BYTES: usize = 64 * 1024;

/// Standard gravity, m/s² per g.
const STANDARD_GRAVITY: f64 = 9.80665;

/// One row of a sample file.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// Line number in the file (the header is line 1).
    pub line: u64,
    /// Time in seconds, when the file has a `t` column.
    pub t: Option<f64>,
    /// Accelerometer reading (in the file's unit, times the accelerometer scale); NaN in a
    /// magnetometer-only file (no `ax,ay,az` columns).
    pub accel: [f64; 3],
    /// Magnetometer reading, when the file has magnetometer columns.
    pub mag: Option<[f64; 3]>,
    /// Seed Table 1 position label, 1..=6.
    pub position: Option<u8>,
    /// Run identifier (rows taken rotating about one body axis), empty for none.
    pub run: Option<String>,
}

/// What a scale means: readings times `scale` give g (accelerometer) or µT (magnetometer).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scales {
    /// g per file unit of the accelerometer columns, when known.
    pub accel_to_g: Option<f64>,
    /// µT per file unit of the magnetometer columns, when known.
    pub mag_to_ut: Option<f64>,
}

/// A loaded sample file.
#[derive(Debug, Clone)]
pub struct Recording {
    /// The rows, in file order.
    pub rows: Vec<Row>,
    /// Units of the columns (already applied when an explicit scale was given).
    pub scales: Scales,
    /// Rows skipped as unreadable, in file order, with the reason (only with `skip_bad_rows`).
    pub skipped: Vec<SkippedRow>,
}

/// A row `skip_bad_rows` left out: its line in the file and why.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SkippedRow {
    /// Line number in the file (the header is line 1).
    pub line: u64,
    /// Why the row could not be read.
    pub reason: BadRow,
}

/// Why a row could not be read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BadRow {
    /// A cell that is not a number (text, or empty).
    NotANumber,
    /// A cell that is NaN or infinite (or overflows, such as `1e999`, or does times a scale).
    NotFinite,
    /// Fewer fields than the header has columns.
    TooFewColumns,
    /// More fields than the header has columns.
    TooManyColumns,
    /// A raw count at a sensor's full scale or its overflow marker (32767, −32768, −4096).
    Saturated,
    /// A `position` label that is not 1-6.
    BadPosition,
}

impl BadRow {
    /// Every reason, in the order documented.
    pub const ALL: [BadRow; 6] = [
        BadRow::NotANumber,
        BadRow::NotFinite,
        BadRow::TooFewColumns,
        BadRow::TooManyColumns,
        BadRow::Saturated,
        BadRow::BadPosition,
    ];

    /// The reason as a word for an output column: `not_a_number`, `not_finite`,
    /// `too_few_columns`, `too_many_columns`, `saturated`, `bad_position`.
    pub fn code(self) -> &'static str {
        match self {
            BadRow::NotANumber => "not_a_number",
            BadRow::NotFinite => "not_finite",
            BadRow::TooFewColumns => "too_few_columns",
            BadRow::TooManyColumns => "too_many_columns",
            BadRow::Saturated => "saturated",
            BadRow::BadPosition => "bad_position",
        }
    }
}

/// How to read a file.
#[derive(Debug, Clone, Default)]
pub struct ReadOptions {
    /// Multiply accelerometer columns by this (and treat the result as g).
    pub accel_scale: Option<f64>,
    /// Multiply magnetometer columns by this (and treat the result as µT).
    pub mag_scale: Option<f64>,
    /// Require the magnetometer columns.
    pub require_mag: bool,
    /// Skip unreadable rows (recorded in [`Recording::skipped`] with their reason) instead of
    /// refusing the file.
    pub skip_bad_rows: bool,
}

const AXES: [&str; 6] = ["ax", "ay", "az", "mx", "my", "mz"];

/// The unit factor of a column name's suffix, for accelerometer (g) or magnetometer (µT).
fn unit_factor(suffix: &str, accel: bool) -> Option<Option<f64>> {
    let s = suffix.to_ascii_lowercase();
    let factor = if accel {
        match s.as_str() {
            "g" => Some(1.0),
            "mg" => Some(1e-3),
            "mps2" | "m_s2" | "ms2" => Some(1.0 / STANDARD_GRAVITY),
            "counts" | "raw" | "lsb" => None,
            _ => return None,
        }
    } else {
        match suffix {
            // Case matters for mG (milligauss) versus mg; accept common spellings.
            "uT" | "ut" | "UT" | "µT" => Some(1.0),
            "nT" | "nt" => Some(1e-3),
            "mT" => Some(1e3),
            "G" | "gauss" | "Gauss" => Some(100.0),
            "mG" | "mgauss" | "milligauss" => Some(0.1),
            "counts" | "raw" | "lsb" => None,
            _ => return None,
        }
    };
    Some(factor)
}

/// Finds the column of one logical axis: an exact name or the name plus a unit suffix.
fn find_column(headers: &[String], axis: &str) -> CliResult<Option<(usize, Option<f64>)>> {
    let accel = axis.starts_with('a');
    let mut found: Option<(usize, Option<f64>)> = None;
    for (index, header) in headers.iter().enumerate() {
        let name = header.trim();
        let unit = if name.eq_ignore_ascii_case(axis) {
            Some(None)
        } else if let Some(suffix) = name
            .get(..axis.len())
            .filter(|p| p.eq_ignore_ascii_case(axis))
            .and_then(|_| name.get(axis.len()..))
            .and_then(|rest| rest.strip_prefix('_'))
        {
            unit_factor(suffix, accel)
        } else {
            None
        };
        if let Some(unit) = unit {
            if let Some((first, _)) = found {
                return Err(cli_err!(
                    Input,
                    "columns {} and {} both give {axis} (columns {} and {})",
                    headers.get(first).map_or("", |s| s.as_str()),
                    name,
                    first + 1,
                    index + 1
                )
                .hint("keep one of them, or rename the other"));
            }
            found = Some((index, unit));
        }
    }
    Ok(found)
}

/// Reads a sample file.
pub fn read_samples(path: &Path, options: &ReadOptions) -> CliResult<Recording> {
    let file = File::open(path)
        .map_err(|e| cli_err!(Input, "cannot open sample file {}: {e}", path.display()))?;
    let size = file.metadata().map(|m| m.len()).unwrap_or(0);
    if size > MAX_FILE_BYTES {
        return Err(cli_err!(
            Input,
            "{} is {} MiB; sample files above {} MiB are refused",
            path.display(),
            size >> 20,
            MAX_FILE_BYTES >> 20
        )
        .hint("a calibration needs minutes of data, not gigabytes: split or decimate the file"));
    }
    read_samples_from(BufReader::new(file), &path.display().to_string(), options)
}

/// A reader that fails on a line longer than [`MAX_LINE_BYTES`], naming it.
struct LineLimit<R> {
    inner: R,
    /// Bytes since the last line end.
    run: usize,
    /// Line number of the current line (1-based).
    line: u64,
}

/// The error [`LineLimit`] returns inside `std::io::Error`.
#[derive(Debug)]
struct LineTooLong {
    line: u64,
}

impl std::fmt::Display for LineTooLong {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "line {} is longer than {} KiB",
            self.line,
            MAX_LINE_BYTES >> 10
        )
    }
}

impl std::error::Error for LineTooLong {}

impl<R: Read> Read for LineLimit<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        for &byte in buf.get(..n).unwrap_or(&[]) {
            if byte == b'\n' {
                self.run = 0;
                self.line += 1;
            } else {
                self.run += 1;
                if self.run > MAX_LINE_BYTES {
                    return Err(std::io::Error::new(
                        std::io::ErrorKind::InvalidData,
                        LineTooLong { line: self.line },
                    ));
                }
            }
        }
        Ok(n)
    }
}

/// Reads sample CSV from any reader; `name` is used in messages. At most [`MAX_ROWS`] data
/// rows of at most [`MAX_LINE_BYTES`] each are read: more is refused with a message.
pub fn read_samples_from<R: Read>(
    reader: R,
    name: &str,
    options: &ReadOptions,
) -> CliResult<Recording> {
    read_samples_limited(reader, name, options, MAX_ROWS)
}

/// [`read_samples_from`] with another row limit.
pub fn read_samples_limited<R: Read>(
    reader: R,
    name: &str,
    options: &ReadOptions,
    max_rows: usize,
) -> CliResult<Recording> {
    let reader = LineLimit {
        inner: reader,
        run: 0,
        line: 1,
    };
    let mut csv = csv::ReaderBuilder::new()
        .has_headers(true)
        // Field counts are checked per row, so that --skip-bad-rows can skip a ragged one.
        .flexible(true)
        .trim(csv::Trim::All)
        .from_reader(reader);
    let headers: Vec<String> = csv
        .headers()
        .map_err(|e| csv_error(name, &e))?
        .iter()
        .enumerate()
        .map(|(i, h)| {
            if i == 0 {
                h.trim_start_matches('\u{feff}').to_string()
            } else {
                h.to_string()
            }
        })
        .collect();
    if headers.iter().all(|h| h.is_empty()) {
        return Err(cli_err!(Input, "{name} is empty: no header line")
            .hint("the first line must name the columns, e.g. t,ax,ay,az,mx,my,mz"));
    }
    if headers.iter().all(|h| h.trim().parse::<f64>().is_ok()) {
        return Err(
            cli_err!(Input, "{name} has no header: its first line is numbers")
                .hint("add a first line naming the columns, e.g. ax,ay,az,mx,my,mz"),
        );
    }
    let mut columns = [None; 6];
    for (slot, axis) in columns.iter_mut().zip(AXES) {
        *slot = find_column(&headers, axis)?;
    }
    let missing: Vec<&str> = AXES
        .iter()
        .zip(&columns)
        .take(3)
        .filter(|(_, c)| c.is_none())
        .map(|(a, _)| *a)
        .collect();
    let mag_columns = columns.iter().skip(3).filter(|c| c.is_some()).count();
    // A magnetometer-only log (what Magneto, MotionCal and most sketches record): no
    // accelerometer columns at all, in a file read for its magnetometer.
    let mag_only = missing.len() == 3 && options.require_mag && mag_columns == 3;
    if !missing.is_empty() && !mag_only {
        return Err(cli_err!(Input,
            "{name} has no column {} (columns found: {})",
            missing.join(", "),
            headers.join(",")
        )
        .hint("accelerometer columns are ax,ay,az, optionally with a unit suffix such as ax_g or ax_mps2"));
    }
    let mag_present = columns.iter().skip(3).filter(|c| c.is_some()).count();
    if mag_present != 0 && mag_present != 3 || (options.require_mag && mag_present == 0) {
        let missing: Vec<&str> = AXES
            .iter()
            .zip(&columns)
            .skip(3)
            .filter(|(_, c)| c.is_none())
            .map(|(a, _)| *a)
            .collect();
        return Err(cli_err!(
            Input,
            "{name} has no column {} (columns found: {})",
            missing.join(", "),
            headers.join(",")
        )
        .hint("magnetometer columns are mx,my,mz, optionally with a unit suffix such as mx_uT"));
    }
    let unit_of = |range: std::ops::Range<usize>| -> CliResult<Option<f64>> {
        let units: Vec<Option<f64>> = columns
            .get(range)
            .unwrap_or(&[])
            .iter()
            .flatten()
            .map(|(_, u)| *u)
            .collect();
        match units.first() {
            Some(first) if units.iter().any(|u| u != first) => Err(cli_err!(
                Input,
                "{name}: the three axes of one sensor have different units"
            )),
            Some(first) => Ok(*first),
            None => Ok(None),
        }
    };
    let accel_unit = unit_of(0..3)?;
    let mag_unit = unit_of(3..6)?;
    let find = |n: &str| {
        headers
            .iter()
            .position(|h| h.trim().eq_ignore_ascii_case(n))
    };
    let t_col = find("t").or_else(|| find("t_s"));
    let position_col = find("position");
    let run_col = find("run");

    let accel_factor = options.accel_scale.unwrap_or(1.0);
    let mag_factor = options.mag_scale.unwrap_or(1.0);
    let scales = Scales {
        accel_to_g: if options.accel_scale.is_some() {
            Some(1.0)
        } else {
            accel_unit
        },
        mag_to_ut: if options.mag_scale.is_some() {
            Some(1.0)
        } else {
            mag_unit
        },
    };

    let mut rows = Vec::new();
    let mut skipped = Vec::new();
    let mut record = csv::StringRecord::new();
    loop {
        match csv.read_record(&mut record) {
            Ok(true) => {}
            Ok(false) => break,
            Err(e) => return Err(csv_error(name, &e)),
        }
        let line = record.position().map_or(0, |p| p.line());
        if rows.len() + skipped.len() >= max_rows {
            return Err(cli_err!(
                Input,
                "{name} has more than {max_rows} data rows (line {line}); longer files are refused"
            )
            .hint("a calibration needs minutes of data: split or decimate the file"));
        }
        let cell = |col: usize| record.get(col).unwrap_or("");
        let number = |col: usize, label: &str| -> Result<f64, (BadRow, CliError)> {
            let text = cell(col);
            let value: f64 = text.parse().map_err(|_| {
                (
                    BadRow::NotANumber,
                    cli_err!(
                        Input,
                        "{name} line {line}, column {label}: {text:?} is not a number"
                    ),
                )
            })?;
            if !value.is_finite() {
                return Err((
                    BadRow::NotFinite,
                    cli_err!(
                        Input,
                        "{name} line {line}, column {label}: {text} is not finite"
                    ),
                ));
            }
            Ok(value)
        };
        let parsed = (|| -> Result<Row, (BadRow, CliError)> {
            if record.len() != headers.len() {
                let reason = if record.len() < headers.len() {
                    BadRow::TooFewColumns
                } else {
                    BadRow::TooManyColumns
                };
                return Err((
                    reason,
                    cli_err!(
                        Input,
                        "{name} line {line}: {} fields where the header has {}",
                        record.len(),
                        headers.len()
                    ),
                ));
            }
            let mut values = [0.0; 6];
            for ((value, column), axis) in values.iter_mut().zip(&columns).zip(AXES) {
                if let Some((col, unit)) = column {
                    *value = number(*col, axis)?;
                    // Raw counts (no physical unit) can carry a sensor's marker values.
                    if unit.is_none() {
                        if let Some(reason) = marker_value(*value, axis.starts_with('m')) {
                            return Err((
                                BadRow::Saturated,
                                cli_err!(
                                    Input,
                                    "{name} line {line}, column {axis}: {} is {reason}",
                                    cell(*col)
                                ),
                            ));
                        }
                    }
                }
            }
            let [ax, ay, az, mx, my, mz] = values;
            let scale3 =
                |v: [f64; 3], f: f64, first: usize| -> Result<[f64; 3], (BadRow, CliError)> {
                    let scaled = v.map(|x| x * f);
                    match scaled.iter().position(|x| !x.is_finite()) {
                        // A finite reading times a huge --accel-scale/--mag-scale overflows.
                        Some(k) => Err((
                            BadRow::NotFinite,
                            cli_err!(Input,
                            "{name} line {line}, column {}: {} times the scale {} is not finite",
                            AXES.get(first + k).unwrap_or(&"?"),
                            short(v.get(k).copied().unwrap_or(f64::NAN)),
                            short(f)
                        ),
                        )),
                        None => Ok(scaled),
                    }
                };
            let position = match position_col.map(cell) {
                None | Some("") => None,
                Some(text) => match text.parse::<u8>() {
                    Ok(p @ 1..=6) => Some(p),
                    _ => {
                        return Err((
                            BadRow::BadPosition,
                            cli_err!(Input,
                            "{name} line {line}, column position: {text:?} is not a position 1-6"
                        ),
                        ))
                    }
                },
            };
            Ok(Row {
                line,
                t: match t_col {
                    Some(col) => Some(number(col, "t")?),
                    None => None,
                },
                accel: if mag_only {
                    [f64::NAN; 3]
                } else {
                    scale3([ax, ay, az], accel_factor, 0)?
                },
                mag: match mag_present {
                    3 => Some(scale3([mx, my, mz], mag_factor, 3)?),
                    _ => None,
                },
                position,
                run: run_col
                    .map(cell)
                    .filter(|s| !s.is_empty())
                    .map(str::to_string),
            })
        })();
        match parsed {
            Ok(row) => rows.push(row),
            Err((reason, _)) if options.skip_bad_rows => skipped.push(SkippedRow { line, reason }),
            Err((_, e)) => {
                return Err(
                    e.hint("fix or remove the row, or pass --skip-bad-rows to skip such rows")
                )
            }
        }
    }
    if rows.is_empty() {
        return Err(cli_err!(Input, "{name} has a header but no data rows"));
    }
    Ok(Recording {
        rows,
        scales,
        skipped,
    })
}

/// A number for a message: exponent form when plain digits would be long.
fn short(x: f64) -> String {
    if x != 0.0 && !(1e-4..1e15).contains(&x.abs()) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// Why a raw count is no reading: the i16 full scale (a saturated 16-bit output) or, on a
/// magnetometer axis, −4096 (the LSM303DLHC's overflow marker; the HMC5883L's too). Neither
/// occurs in the Earth's field: both mean a magnet, steel or a shake beyond the range.
fn marker_value(value: f64, mag: bool) -> Option<&'static str> {
    if value == 32767.0 || value == -32768.0 {
        Some("the full scale of a 16-bit sensor: the reading is saturated (a magnet or a shock?)")
    } else if mag && value == -4096.0 {
        Some("the LSM303DLHC's overflow marker: the field exceeded the sensor's range (a magnet nearby?)")
    } else {
        None
    }
}

fn csv_error(name: &str, e: &csv::Error) -> CliError {
    match e.kind() {
        csv::ErrorKind::UnequalLengths {
            pos,
            expected_len,
            len,
        } => cli_err!(
            Input,
            "{name} line {}: {len} fields where the header has {expected_len}",
            pos.as_ref().map_or(0, |p| p.line())
        ),
        csv::ErrorKind::Utf8 { pos, .. } => cli_err!(
            Input,
            "{name} line {}: not valid UTF-8 text",
            pos.as_ref().map_or(0, |p| p.line())
        ),
        csv::ErrorKind::Io(io) => {
            match io.get_ref().and_then(|e| e.downcast_ref::<LineTooLong>()) {
                Some(long) => cli_err!(Input, "{name}: {long}; refused")
                    .hint("a sample row is a few dozen characters: is this a sample file?"),
                None => cli_err!(Input, "{name}: cannot read: {io}"),
            }
        }
        _ => cli_err!(Input, "{name}: {e}"),
    }
}

/// Writes rows as a sample file (`t,ax,ay,az,mx,my,mz,position,run`), the format `fit` reads.
pub fn write_samples<W: Write>(out: W, rows: &[Row]) -> CliResult<()> {
    let mut csv = csv::Writer::from_writer(out);
    let io = |e: csv::Error| cli_err!(Output, "cannot write samples: {e}");
    csv.write_record(["t", "ax", "ay", "az", "mx", "my", "mz", "position", "run"])
        .map_err(io)?;
    for row in rows {
        let mag = row.mag.unwrap_or([f64::NAN; 3]);
        let fields = [
            row.t.map_or(String::new(), |t| format!("{t:.4}")),
            row.accel[0].to_string(),
            row.accel[1].to_string(),
            row.accel[2].to_string(),
            mag[0].to_string(),
            mag[1].to_string(),
            mag[2].to_string(),
            row.position.map_or(String::new(), |p| p.to_string()),
            row.run.clone().unwrap_or_default(),
        ];
        csv.write_record(&fields).map_err(io)?;
    }
    csv.flush()
        .map_err(|e| cli_err!(Output, "cannot write samples: {e}"))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(text: &str) -> CliResult<Recording> {
        read_samples_from(text.as_bytes(), "test.csv", &ReadOptions::default())
    }

    #[test]
    fn reads_plain_and_suffixed_columns() {
        let r =
            read("t,ax,ay,az,mx,my,mz,position\n0.1,1,2,3,4,5,6,1\n0.2,1,2,3,4,5,6,\n").unwrap();
        assert_eq!(r.rows.len(), 2);
        assert_eq!(r.rows[0].mag, Some([4.0, 5.0, 6.0]));
        assert_eq!(r.rows[0].position, Some(1));
        assert_eq!(r.rows[1].position, None);
        assert_eq!(r.rows[1].line, 3);
        let r =
            read("\u{feff}ax_mps2,ay_mps2,az_mps2,mx_uT,my_uT,mz_uT\r\n0,0,9.80665,10,0,40\r\n")
                .unwrap();
        assert!((r.rows[0].accel[2] - 9.80665).abs() < 1e-12);
        assert_eq!(r.scales.accel_to_g, Some(1.0 / STANDARD_GRAVITY));
        assert_eq!(r.scales.mag_to_ut, Some(1.0));
    }

    #[test]
    fn errors_name_the_row_and_column() {
        let e = read("ax,ay,az\n1,2,x\n").unwrap_err().to_string();
        assert!(e.contains("line 2") && e.contains("az"), "{e}");
        let e = read("ax,ay,az\n1,2,NaN\n").unwrap_err().to_string();
        assert!(e.contains("not finite"), "{e}");
        let e = read("ax,ay\n1,2\n").unwrap_err().to_string();
        assert!(e.contains("no column az"), "{e}");
        let e = read("ax,ay,az,ax_g\n1,2,3,4\n").unwrap_err().to_string();
        assert!(e.contains("both give ax"), "{e}");
        let e = read("ax,ay,az\n").unwrap_err().to_string();
        assert!(e.contains("no data rows"), "{e}");
        let e = read("").unwrap_err().to_string();
        assert!(e.contains("empty"), "{e}");
        let e = read("1,2,3\n4,5,6\n").unwrap_err().to_string();
        assert!(e.contains("no header"), "{e}");
        let e = read("ax,ay,az\n1,2\n").unwrap_err().to_string();
        assert!(e.contains("2 fields"), "{e}");
        let e = read("ax,ay,az,mx,my\n1,2,3,4,5\n").unwrap_err().to_string();
        assert!(e.contains("no column mz"), "{e}");
        let e = read("ax,ay,az,position\n1,2,3,7\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("position 1-6"), "{e}");
    }

    #[test]
    fn skips_bad_rows_when_asked() {
        let options = ReadOptions {
            skip_bad_rows: true,
            ..ReadOptions::default()
        };
        let r = read_samples_from(
            "ax,ay,az\n1,2,3\nnan,1,1\n4,5,6\n".as_bytes(),
            "t",
            &options,
        )
        .unwrap();
        assert_eq!(r.rows.len(), 2);
        assert_eq!(
            r.skipped,
            vec![SkippedRow {
                line: 3,
                reason: BadRow::NotFinite
            }]
        );
    }

    #[test]
    fn written_samples_read_back() {
        let rows = vec![Row {
            line: 2,
            t: Some(0.02),
            accel: [1.0, -2.0, 1000.0],
            mag: Some([100.0, 200.0, -300.0]),
            position: Some(3),
            run: None,
        }];
        let mut buffer = Vec::new();
        write_samples(&mut buffer, &rows).unwrap();
        let back = read_samples_from(buffer.as_slice(), "b", &ReadOptions::default()).unwrap();
        assert_eq!(back.rows, rows);
    }
}
