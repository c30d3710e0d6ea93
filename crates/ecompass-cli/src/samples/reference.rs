//! The sample reader as it was before the byte-level fast path (the `csv` crate for every
//! row): the oracle of the differential tests, kept verbatim but for the column names and
//! their messages, which it shares with the reader (`find_column`, `not_a_header`,
//! `no_header`, the hints).

use super::{
    find_column, headerless_names, marker_value, no_header, not_a_header, not_a_number,
    separator_of, short, time_column, BadRow, LineTooLong, ReadOptions, Recording, Row, Scales,
    SkippedRow, ACCEL_COLUMNS_HINT, AXES, MAG_COLUMNS_HINT, MAX_LINE_BYTES,
};
use crate::cli_err;
use crate::error::{CliError, CliResult};
use std::io::Read;

/// A reader that fails on a line longer than [`MAX_LINE_BYTES`], naming it.
struct LineLimit<R> {
    inner: R,
    /// Bytes since the last line end.
    run: usize,
    /// Line number of the current line (1-based).
    line: u64,
}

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

/// A reader that gives the reads of its first line again (up to the read with the first `\n`,
/// or all there is before the end or a failed read), in the sizes they came in, then the rest:
/// the file's column separator is read from them, and the `csv` crate sees the reads it would
/// have seen (its handling of a byte order mark depends on the first one's size).
struct FirstLine<R> {
    /// The bytes read, and the size of each read.
    bytes: Vec<u8>,
    reads: std::collections::VecDeque<usize>,
    pos: usize,
    /// The read that failed while the first line was read, given out after it.
    failed: Option<std::io::Error>,
    inner: R,
}

impl<R: Read> FirstLine<R> {
    /// The separator of `inner`'s first line, and `inner` as it was.
    fn read(mut inner: R) -> (u8, Self) {
        let (mut bytes, mut reads, mut failed) =
            (Vec::new(), std::collections::VecDeque::new(), None);
        let mut buf = vec![0u8; 8 * 1024];
        while !bytes.contains(&b'\n') {
            match inner.read(&mut buf) {
                Ok(0) => break,
                Ok(n) => {
                    bytes.extend_from_slice(buf.get(..n).unwrap_or(&[]));
                    reads.push_back(n);
                }
                Err(e) => {
                    failed = Some(e);
                    break;
                }
            }
        }
        let separator = separator_of(&bytes);
        let reader = FirstLine {
            bytes,
            reads,
            pos: 0,
            failed,
            inner,
        };
        (separator, reader)
    }
}

impl<R: Read> Read for FirstLine<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        if let Some(size) = self.reads.front_mut() {
            let n = (*size).min(buf.len());
            let from = self.bytes.get(self.pos..self.pos + n).unwrap_or(&[]);
            if let Some(to) = buf.get_mut(..n) {
                to.copy_from_slice(from);
            }
            self.pos += n;
            *size -= n;
            if *size == 0 {
                self.reads.pop_front();
            }
            return Ok(n);
        }
        if let Some(e) = self.failed.take() {
            return Err(e);
        }
        self.inner.read(buf)
    }
}

/// [`read_samples_from`] with another row limit.
pub(super) fn read_samples_limited<R: Read>(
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
    let (separator, reader) = FirstLine::read(reader);
    let mut csv = csv::ReaderBuilder::new()
        .has_headers(true)
        .delimiter(separator)
        // Field counts are checked per row, so that --skip-bad-rows can skip a ragged one.
        .flexible(true)
        .trim(csv::Trim::All)
        .from_reader(reader);
    let first = csv.headers().map_err(|e| csv_error(name, &e))?;
    let first_line = first.position().map_or(1, |p| p.line());
    let mut headers: Vec<String> = first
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
    // A file of three numbers a row without a header: its first line is the first row.
    let mut pending = headerless_names(&headers, options).map(|names| {
        let first = csv::StringRecord::from(std::mem::replace(&mut headers, names));
        (first, first_line)
    });
    if let Some(e) = no_header(&headers, name) {
        return Err(e);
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
        if let Some(e) = not_a_header(&headers, name) {
            return Err(e);
        }
        return Err(cli_err!(
            Input,
            "{name} has no column {} (columns found: {})",
            missing.join(", "),
            headers.join(",")
        )
        .hint(ACCEL_COLUMNS_HINT));
    }
    let mag_present = columns.iter().skip(3).filter(|c| c.is_some()).count();
    if mag_present != 0 && mag_present != 3 || (options.require_mag && mag_present == 0) {
        if let Some(e) = not_a_header(&headers, name) {
            return Err(e);
        }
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
        .hint(MAG_COLUMNS_HINT));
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
    let time = time_column(&headers);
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
        let line = match pending.take() {
            Some((first, line)) => {
                record = first;
                line
            }
            None => {
                match csv.read_record(&mut record) {
                    Ok(true) => {}
                    Ok(false) => break,
                    Err(e) => return Err(csv_error(name, &e)),
                }
                record.position().map_or(0, |p| p.line())
            }
        };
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
            let value: f64 = text
                .parse()
                .map_err(|_| (BadRow::NotANumber, not_a_number(name, line, label, text)))?;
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
                t: match &time {
                    Some(time) if time.strict => {
                        Some(number(time.col, &time.label)? / time.per_second)
                    }
                    Some(time) => cell(time.col)
                        .parse::<f64>()
                        .ok()
                        .filter(|v| v.is_finite())
                        .map(|v| v / time.per_second),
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
