//! Sample files: CSV with a header, columns `ax,ay,az,mx,my,mz` (raw readings in body axes),
//! optional `t` (seconds), `position` (1-6, seed Table 1) and `run`; other columns are ignored.
//!
//! A column may carry its unit as a suffix: `ax_g`, `ax_mg`, `ax_mps2`; `mx_uT`, `mx_nT`,
//! `mx_gauss` (or `mx_G`), `mx_mG`, `mx_counts`. The unit lets the quality report state the field
//! in µT; without one the readings are taken as raw counts of unknown scale.

mod decimal;
mod fast;
#[cfg(test)]
mod reference;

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

/// The hint of a file without accelerometer columns.
const ACCEL_COLUMNS_HINT: &str = "accelerometer columns are ax,ay,az (or acc_x, accX, accel_x), \
     optionally with a unit suffix such as ax_g or ax_mps2";
/// The hint of a file without magnetometer columns.
const MAG_COLUMNS_HINT: &str =
    "magnetometer columns are mx,my,mz (or mag_x, magX), optionally with a unit suffix such as mx_uT";

/// Notes a file read without a header (`headerless_axes`), from its first rows: the first
/// row of such a file is on line 1, which is the header's in any other.
pub fn note_if_headerless(path: &Path, first: &[Row], options: &ReadOptions) {
    if first.first().is_some_and(|row| row.line == 1) {
        crate::output::note(&format!(
            "note: {} has no header: its three columns are read as {}, in the file's unit",
            path.display(),
            headerless_axes(options).join(",")
        ));
    }
}

/// The hint of a file without a header that is not three numbers a row.
const NO_HEADER_HINT: &str = "add a first line naming the columns, e.g. ax,ay,az,mx,my,mz \
     (a file of three numbers a row is read without one: as mx,my,mz with --mag, else ax,ay,az)";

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

/// The names a logical axis goes by (`ax`: also `acc_x`, `accX`, `accel_x`, `a_x`; `mx`: also
/// `mag_x`, `magX`, `m_x`), compared without case.
fn axis_names(axis: &str) -> impl Iterator<Item = String> + '_ {
    let (sensor, component) = axis.split_at(1);
    let prefixes: &[&str] = if sensor == "a" {
        &["a", "acc", "accel", "a_", "acc_", "accel_"]
    } else {
        &["m", "mag", "m_", "mag_"]
    };
    prefixes.iter().map(move |p| format!("{p}{component}"))
}

/// The unit a header gives `axis` (`Some(None)`: the file's own unit), when it names it: one
/// of [`axis_names`] alone or followed by `_` and a unit suffix.
fn header_unit(name: &str, axis: &str) -> Option<Option<f64>> {
    let accel = axis.starts_with('a');
    axis_names(axis).find_map(|alias| {
        if name.eq_ignore_ascii_case(&alias) {
            return Some(None);
        }
        let suffix = name
            .get(..alias.len())
            .filter(|p| p.eq_ignore_ascii_case(&alias))
            .and_then(|_| name.get(alias.len()..))
            .and_then(|rest| rest.strip_prefix('_'))?;
        unit_factor(suffix, accel)
    })
}

/// Finds the column of one logical axis: one of its names, alone or plus a unit suffix.
fn find_column(headers: &[String], axis: &str) -> CliResult<Option<(usize, Option<f64>)>> {
    let mut found: Option<(usize, Option<f64>)> = None;
    for (index, header) in headers.iter().enumerate() {
        let name = header.trim();
        let unit = header_unit(name, axis);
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

/// The column separators a sample file may use, in the order they are looked for on its first
/// line: commas, then semicolons (spreadsheets in locales with a decimal comma), then tabs.
const SEPARATORS: [u8; 3] = [b',', b';', b'\t'];

/// The separator of a file whose columns runs of spaces (or tabs, after the first line) split,
/// as Magneto's `x y z` logs and many sketches' prints are written.
const SPACES: u8 = b' ';

/// The column separator of a file that starts with `start`: the first of [`SEPARATORS`] its
/// first line holds, else [`SPACES`] when spaces split that line into two words or more, else
/// a comma (one column).
fn separator_of(start: &[u8]) -> u8 {
    let start = start.strip_prefix(b"\xef\xbb\xbf").unwrap_or(start);
    let first = start.split(|&b| b == b'\n').next().unwrap_or(&[]);
    if let Some(separator) = SEPARATORS.into_iter().find(|s| first.contains(s)) {
        return separator;
    }
    let words = first
        .split(|&b| b == SPACES)
        .filter(|word| !trim_ascii(word).is_empty())
        .count();
    if words >= 2 {
        SPACES
    } else {
        b','
    }
}

/// The axes of a file without a header: a magnetometer's (`mx,my,mz`, as Magneto and most
/// sketches log it) in a file read for its magnetometer, else an accelerometer's.
fn headerless_axes(options: &ReadOptions) -> &'static [&'static str] {
    let (accel, mag) = AXES.split_at(3);
    if options.require_mag {
        mag
    } else {
        accel
    }
}

/// Whether every cell is a number.
fn all_numbers(cells: &[String]) -> bool {
    cells.iter().all(|c| c.trim().parse::<f64>().is_ok())
}

/// The column names of a file without a header whose first line (`cells`) is three numbers
/// ([`headerless_axes`]); `None` for any other first line.
fn headerless_names(cells: &[String], options: &ReadOptions) -> Option<Vec<String>> {
    let axes = headerless_axes(options);
    (all_numbers(cells) && cells.len() == axes.len())
        .then(|| axes.iter().map(|a| a.to_string()).collect())
}

/// The refusal of a first line that is no header: empty, or numbers (after
/// [`headerless_names`] declined them).
fn no_header(headers: &[String], name: &str) -> Option<CliError> {
    if headers.iter().all(|h| h.is_empty()) {
        return Some(
            cli_err!(Input, "{name} is empty: no header line")
                .hint("the first line must name the columns, e.g. t,ax,ay,az,mx,my,mz"),
        );
    }
    all_numbers(headers).then(|| {
        cli_err!(
            Input,
            "{name} has no header: its first line is {} numbers",
            headers.len()
        )
        .hint(NO_HEADER_HINT)
    })
}

/// The time column's names (compared without case) and how many of each unit make a second.
const TIME_COLUMNS: [(&str, f64); 14] = [
    ("t", 1.0),
    ("t_s", 1.0),
    ("time", 1.0),
    ("time_s", 1.0),
    ("timestamp", 1.0),
    ("timestamp_s", 1.0),
    ("t_ms", 1e3),
    ("time_ms", 1e3),
    ("timestamp_ms", 1e3),
    ("millis", 1e3),
    ("t_us", 1e6),
    ("time_us", 1e6),
    ("timestamp_us", 1e6),
    ("micros", 1e6),
];

/// The time column of a file ([`time_column`]).
#[derive(Debug, Clone)]
struct TimeColumn {
    col: usize,
    /// Its name as the header writes it.
    label: String,
    /// How many of its unit make a second.
    per_second: f64,
    /// `t` or `t_s`, this format's own: a cell that is no number is a bad row. Other loggers'
    /// time columns may hold clock times or dates: such a cell leaves the row without a time.
    strict: bool,
}

/// The time column of a header: the first of [`TIME_COLUMNS`] it has.
fn time_column(headers: &[String]) -> Option<TimeColumn> {
    TIME_COLUMNS
        .iter()
        .enumerate()
        .find_map(|(i, &(name, per_second))| {
            let col = headers
                .iter()
                .position(|h| h.trim().eq_ignore_ascii_case(name))?;
            let label = headers.get(col).map_or(name, |h| h.trim()).to_string();
            Some(TimeColumn {
                col,
                label,
                per_second,
                strict: i < 2,
            })
        })
}

/// The refusal of a cell that is not a number; a decimal comma (`1,5` in a file whose columns
/// are split by semicolons or tabs) is named.
fn not_a_number(name: &str, line: u64, label: &str, text: &str) -> CliError {
    let decimal_comma = text.contains(',') && text.replace(',', ".").parse::<f64>().is_ok();
    let why = if decimal_comma {
        " (a decimal comma: write the numbers with a decimal point)"
    } else {
        ""
    };
    cli_err!(
        Input,
        "{name} line {line}, column {label}: {text:?} is not a number{why}"
    )
}

/// Reads a sample file.
pub fn read_samples(path: &Path, options: &ReadOptions) -> CliResult<Recording> {
    let (file, size) = open_sized(path)?;
    read_samples_sized(
        BufReader::new(file),
        &path.display().to_string(),
        options,
        MAX_ROWS,
        Some(size),
    )
}

/// Reads the sample file at `path` as [`read_samples`] does (the same rows, checks and
/// errors), handing the rows on in file order as they are read, in chunks of
/// [`STREAM_CHUNK_ROWS`] (the last one shorter) with the file's scales, instead of keeping
/// them: memory stays bounded whatever the file's length. An error of `each` stops the
/// reading and is returned.
pub fn stream_samples(
    path: &Path,
    options: &ReadOptions,
    each: &mut dyn FnMut(Scales, Vec<Row>) -> CliResult<()>,
) -> CliResult<Streamed> {
    let (file, _) = open_sized(path)?;
    let name = path.display().to_string();
    stream_samples_from(
        BufReader::new(file),
        &name,
        options,
        MAX_ROWS,
        STREAM_CHUNK_ROWS,
        each,
    )
}

/// [`stream_samples`] of any reader, with another row limit and chunk size (at least 1).
fn stream_samples_from<R: Read>(
    reader: R,
    name: &str,
    options: &ReadOptions,
    max_rows: usize,
    chunk_rows: usize,
    each: &mut dyn FnMut(Scales, Vec<Row>) -> CliResult<()>,
) -> CliResult<Streamed> {
    let mut sink = RowSink::chunked(chunk_rows, each);
    let (scales, skipped) = read_rows(reader, name, options, max_rows, None, &mut sink)?;
    let rows = sink.finish(scales)?;
    check_not_empty(rows, name)?;
    Ok(Streamed {
        rows,
        scales,
        skipped,
    })
}

/// Rows per chunk of [`stream_samples`].
pub const STREAM_CHUNK_ROWS: usize = 4096;

/// What [`stream_samples`] read besides the rows it handed on.
#[derive(Debug, Clone)]
pub struct Streamed {
    /// Rows handed on.
    pub rows: usize,
    /// Units of the columns, as [`Recording::scales`].
    pub scales: Scales,
    /// Rows skipped as unreadable, as [`Recording::skipped`].
    pub skipped: Vec<SkippedRow>,
}

/// The file at `path`, open, and its size: a file above [`MAX_FILE_BYTES`] is refused.
fn open_sized(path: &Path) -> CliResult<(File, u64)> {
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
    Ok((file, size))
}

/// Where the rows go as they are read: one vector ([`RowSink::kept`]), or chunks handed on.
struct RowSink<'a> {
    rows: Vec<Row>,
    /// Rows per chunk handed on.
    chunk: usize,
    /// Rows handed on before those in `rows`.
    handed_on: usize,
    each: Option<&'a mut dyn FnMut(Scales, Vec<Row>) -> CliResult<()>>,
}

impl<'a> RowSink<'a> {
    fn kept() -> Self {
        RowSink {
            rows: Vec::new(),
            chunk: usize::MAX,
            handed_on: 0,
            each: None,
        }
    }

    fn chunked(chunk: usize, each: &'a mut dyn FnMut(Scales, Vec<Row>) -> CliResult<()>) -> Self {
        let chunk = chunk.max(1);
        RowSink {
            rows: Vec::with_capacity(chunk.min(STREAM_CHUNK_ROWS)),
            chunk,
            handed_on: 0,
            each: Some(each),
        }
    }

    /// Rows read so far.
    fn len(&self) -> usize {
        self.handed_on + self.rows.len()
    }

    /// Room for about `rows` more rows, when they are kept.
    fn reserve(&mut self, rows: usize) {
        if self.each.is_none() && self.rows.capacity() == 0 {
            self.rows.reserve(rows);
        }
    }

    fn push(&mut self, row: Row, scales: Scales) -> CliResult<()> {
        self.rows.push(row);
        if self.rows.len() >= self.chunk {
            if let Some(each) = self.each.as_mut() {
                let chunk = std::mem::replace(&mut self.rows, Vec::with_capacity(self.chunk));
                self.handed_on += chunk.len();
                each(scales, chunk)?;
            }
        }
        Ok(())
    }

    /// Hands on the last chunk; the number of rows read.
    fn finish(&mut self, scales: Scales) -> CliResult<usize> {
        if let Some(each) = self.each.as_mut() {
            if !self.rows.is_empty() {
                let chunk = std::mem::take(&mut self.rows);
                self.handed_on += chunk.len();
                each(scales, chunk)?;
            }
        }
        Ok(self.len())
    }
}

/// Bytes asked of the reader at a time: the `csv` crate's buffer, so a reader sees the reads it
/// saw when that crate read every row (and a line too long is found at the same read).
const CHUNK: usize = 8 * 1024;

/// Reads ahead at most, per refill.
const READ_AHEAD: usize = 16;

/// The input buffer: a whole line (at most [`MAX_LINE_BYTES`]) and the reads ahead.
const BUFFER: usize = MAX_LINE_BYTES + (READ_AHEAD + 1) * CHUNK;

// A line within one read is shorter than a read: [`Input::check_lines`] relies on it.
const _: () = assert!(CHUNK <= MAX_LINE_BYTES);

/// The error the line check returns inside `std::io::Error`.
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

/// The input, read in [`CHUNK`]s into one buffer, every byte read checked against
/// [`MAX_LINE_BYTES`] (a line that never ends cannot fill memory). Its [`Read`] gives the
/// unread buffered bytes, then the rest of the input, to the `csv` crate's reader when the
/// byte-level path hands a file over.
struct Input<R> {
    inner: R,
    buf: Vec<u8>,
    /// The unread bytes are `buf[pos..end]`.
    pos: usize,
    end: usize,
    state: InputState,
    /// Bytes read since the last line end.
    run: usize,
    /// Line number of the line being read (1-based).
    line: u64,
    /// How many bytes the first read gave.
    first_read: Option<usize>,
    /// At most how many bytes the next [`Read::read`] gives (see [`Input::hand_over`]).
    next_read_cap: Option<usize>,
}

/// What more an [`Input`] can give.
#[derive(Debug)]
enum InputState {
    /// More may come.
    Open,
    /// The reader reached its end.
    Eof,
    /// Reading failed, or a line was too long: the error, until given out.
    Failed(Option<std::io::Error>),
}

impl<R: Read> Input<R> {
    fn new(inner: R) -> Self {
        Input {
            inner,
            buf: vec![0; BUFFER],
            pos: 0,
            end: 0,
            state: InputState::Open,
            run: 0,
            line: 1,
            first_read: None,
            next_read_cap: None,
        }
    }

    /// Readies the input for a `csv` crate reader, at the start of the file or (`mid_file`) at
    /// a line start after the header. That reader drops a UTF-8 byte order mark at the start
    /// of the first bytes its first read gives, when they are 3 or more: at the start of the
    /// file its first read gives what the first read of the file gave (so the mark is dropped,
    /// or kept, or, when that read was the mark alone, the file looks empty, as when that
    /// crate read the file itself); within the file 1 byte (a mark there is text).
    fn hand_over(&mut self, mid_file: bool) {
        self.next_read_cap = if mid_file { Some(1) } else { self.first_read };
    }

    fn unread(&self) -> &[u8] {
        self.buf.get(self.pos..self.end).unwrap_or(&[])
    }

    /// Checks the bytes of one read against the line limit, counting lines; the error names
    /// the line that is too long.
    fn check_lines(run: &mut usize, line: &mut u64, bytes: &[u8]) -> std::io::Result<()> {
        let too_long =
            |line: u64| std::io::Error::new(std::io::ErrorKind::InvalidData, LineTooLong { line });
        if bytes.len() > MAX_LINE_BYTES {
            // Not from this module's reads (CHUNK), but a caller's buffer: byte by byte.
            for &byte in bytes {
                if byte == b'\n' {
                    *run = 0;
                    *line += 1;
                } else {
                    *run += 1;
                    if *run > MAX_LINE_BYTES {
                        return Err(too_long(*line));
                    }
                }
            }
            return Ok(());
        }
        let first = bytes
            .iter()
            .position(|&b| b == b'\n')
            .unwrap_or(bytes.len());
        if *run + first > MAX_LINE_BYTES {
            return Err(too_long(*line));
        }
        // The lines after the first end within this read: shorter than the limit.
        match bytes.iter().rposition(|&b| b == b'\n') {
            None => *run += bytes.len(),
            Some(last) => {
                *line += bytes.iter().filter(|&&b| b == b'\n').count() as u64;
                *run = bytes.len() - last - 1;
            }
        }
        Ok(())
    }

    /// Reads more, up to the next line end at least (a partial line is not scanned again per
    /// read), and up to [`READ_AHEAD`] reads of [`CHUNK`] while they come whole; it stops
    /// early at the end, at an error (kept until its bytes are reached) or, once a line end
    /// came, at a short read (a pipe). Unread bytes move to the front when room runs out.
    fn fill(&mut self) {
        let mut reads = 0;
        while matches!(self.state, InputState::Open) {
            if self.end + CHUNK > self.buf.len() {
                self.buf.copy_within(self.pos..self.end, 0);
                self.end -= self.pos;
                self.pos = 0;
            }
            let Some(room) = self.buf.get_mut(self.end..self.end + CHUNK) else {
                // Not reached: fill is called on a partial line, at most MAX_LINE_BYTES.
                self.state = InputState::Failed(Some(std::io::Error::other("line buffer full")));
                break;
            };
            reads += 1;
            let result = self.inner.read(room);
            if self.first_read.is_none() {
                self.first_read = Some(*result.as_ref().unwrap_or(&0));
            }
            match result {
                Ok(0) => self.state = InputState::Eof,
                Ok(n) => {
                    let n = n.min(CHUNK);
                    let bytes = room.get(..n).unwrap_or(&[]);
                    match Self::check_lines(&mut self.run, &mut self.line, bytes) {
                        Ok(()) => self.end += n,
                        Err(e) => self.state = InputState::Failed(Some(e)),
                    }
                    let line_end = bytes.contains(&b'\n');
                    if line_end && (n < CHUNK || reads >= READ_AHEAD) {
                        break;
                    }
                }
                Err(e) => self.state = InputState::Failed(Some(e)),
            }
        }
    }
}

impl<R: Read> Read for Input<R> {
    fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
        if self.pos < self.end {
            let cap = self.next_read_cap.take().unwrap_or(usize::MAX);
            let unread = self.unread();
            let n = out.len().min(unread.len()).min(cap);
            if let (Some(to), Some(from)) = (out.get_mut(..n), unread.get(..n)) {
                to.copy_from_slice(from);
            }
            self.pos += n;
            return Ok(n);
        }
        match &mut self.state {
            InputState::Eof => Ok(0),
            InputState::Failed(e) => Err(e
                .take()
                .unwrap_or_else(|| std::io::Error::other("the input failed before"))),
            InputState::Open => {
                let n = match self.inner.read(out) {
                    Ok(n) => n.min(out.len()),
                    Err(e) => {
                        self.state = InputState::Failed(None);
                        return Err(e);
                    }
                };
                if n == 0 {
                    if !out.is_empty() {
                        self.state = InputState::Eof;
                    }
                    return Ok(0);
                }
                let bytes = out.get(..n).unwrap_or(&[]);
                if let Err(e) = Self::check_lines(&mut self.run, &mut self.line, bytes) {
                    self.state = InputState::Failed(None);
                    return Err(e);
                }
                Ok(n)
            }
        }
    }
}

/// How a line of the byte-level path ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum LineEnd {
    /// `\n`.
    Lf,
    /// `\r\n`: the `csv` crate ends the record at the `\r`, so its next record starts on this
    /// line (in its line numbers).
    CrLf,
    /// The end of the input (after an optional `\r`).
    Eof,
}

/// The next line of the input for the byte-level path.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum NextLine {
    /// A line of ASCII text with no quote and no lone `\r`: its text is the first `len` bytes
    /// (without the line end), its fields' ranges were pushed, the next line starts at `next`.
    Plain {
        len: usize,
        end: LineEnd,
        next: usize,
    },
    /// A line only the `csv` crate reads alike: a quote, a `\r` not before `\n`, other bytes
    /// than ASCII.
    Other,
    /// The line does not end in the bytes given.
    More,
}

/// Byte classes of [`next_line`]: what may stand in a plain line ([`PLAIN`], [`BLANK`]) and
/// what stops it. The separator itself is plain: [`split_fields`] finds it.
const PLAIN: u8 = 0;
const LF: u8 = 2;
const CR: u8 = 3;
const OTHER: u8 = 4;
/// A space or a tab in a file whose columns [`SPACES`] split: runs of them are one separator,
/// and those at the ends of a line are none.
const BLANK: u8 = 5;

/// The byte classes of a file whose columns one of [`SEPARATORS`] splits.
static CLASSES: [u8; 256] = {
    let mut classes = [PLAIN; 256];
    let mut b = 0x80;
    while b < 256 {
        classes[b] = OTHER;
        b += 1;
    }
    classes[b'"' as usize] = OTHER;
    classes[b'\n' as usize] = LF;
    classes[b'\r' as usize] = CR;
    classes
};

static SPACE_CLASSES: [u8; 256] = {
    let mut classes = CLASSES;
    classes[SPACES as usize] = BLANK;
    classes[b'\t' as usize] = BLANK;
    classes
};

/// The byte classes of a file whose columns `separator` splits.
fn classes_of(separator: u8) -> &'static [u8; 256] {
    if separator == SPACES {
        &SPACE_CLASSES
    } else {
        &CLASSES
    }
}

/// Splits the first line of `data` into fields (their ranges pushed on `fields`, cleared
/// first), if it is a plain line of a file whose columns `separator` splits (one of
/// [`SEPARATORS`] or [`SPACES`]); `eof` when no byte follows `data`.
///
/// What it gives is that of reading the bytes in order until the first that is not [`PLAIN`],
/// a separator or a [`BLANK`]: a `\n` ends the line; a `\r` ends it when a `\n` or the end of
/// the input follows (more is needed when the data ends there), anything else is
/// [`NextLine::Other`]. It finds the line end with `memchr` (a vector search), checks the line's
/// bytes without a branch per byte, then splits it (a `match` on each byte's class mispredicted
/// at most fields: 29 % of the `fit` command's time).
fn next_line(data: &[u8], eof: bool, separator: u8, fields: &mut Vec<(usize, usize)>) -> NextLine {
    fields.clear();
    let classes = classes_of(separator);
    let lf = memchr::memchr(b'\n', data);
    let scanned = data.get(..lf.unwrap_or(data.len())).unwrap_or(&[]);
    let (len, end, next) = match (first_stop(scanned, classes), lf) {
        (None, Some(i)) => (i, LineEnd::Lf, i + 1),
        (None, None) if eof && !data.is_empty() => (data.len(), LineEnd::Eof, data.len()),
        (None, None) => return NextLine::More,
        // A quote or a byte beyond ASCII.
        (Some(i), _) if scanned.get(i) != Some(&b'\r') => return NextLine::Other,
        // A `\r` before the `\n`.
        (Some(i), Some(j)) if i + 1 == j => (i, LineEnd::CrLf, j + 1),
        (Some(i), None) if i + 1 == data.len() && eof => (i, LineEnd::Eof, data.len()),
        (Some(i), None) if i + 1 == data.len() => return NextLine::More,
        // A `\r` followed by another byte.
        (Some(_), _) => return NextLine::Other,
    };
    let line = data.get(..len).unwrap_or(&[]);
    split_fields(line, separator, classes, fields);
    NextLine::Plain { len, end, next }
}

/// The index of the first byte of `line` that is a `\r` or [`OTHER`] in `classes`.
fn first_stop(line: &[u8], classes: &[u8; 256]) -> Option<usize> {
    const STOPS: u8 = (1 << CR) | (1 << OTHER) | (1 << LF);
    // A branch-free pass over the whole line first: lines almost never stop.
    let any = line
        .iter()
        .fold(0u8, |acc, &b| acc | (1u8 << classes[usize::from(b)]));
    if any & STOPS == 0 {
        return None;
    }
    line.iter()
        .position(|&b| (1u8 << classes[usize::from(b)]) & STOPS != 0)
}

/// Splits a line that has no stop ([`first_stop`]) into fields: at each separator, or (a file
/// split by [`SPACES`]) at each run of blanks, none at its ends.
fn split_fields(line: &[u8], separator: u8, classes: &[u8; 256], fields: &mut Vec<(usize, usize)>) {
    let mut start = 0;
    if separator == SPACES {
        for (i, &byte) in line.iter().enumerate() {
            if classes[usize::from(byte)] == BLANK {
                if i > start {
                    fields.push((start, i));
                }
                start = i + 1;
            }
        }
    } else {
        for i in memchr::memchr_iter(separator, line) {
            fields.push((start, i));
            start = i + 1;
        }
    }
    push_last(fields, line, classes, start, line.len());
}

/// Pushes the last field of the line in `data`, `start..end`: an empty one after blanks
/// ([`BLANK`]) only when the line has no other (a blank line is one empty field, in every
/// separator's file).
fn push_last(
    fields: &mut Vec<(usize, usize)>,
    data: &[u8],
    classes: &[u8; 256],
    start: usize,
    end: usize,
) {
    let after_blank = start
        .checked_sub(1)
        .and_then(|i| data.get(i))
        .is_some_and(|&b| classes[usize::from(b)] == BLANK);
    if end > start || !after_blank || fields.is_empty() {
        fields.push((start, end));
    }
}

/// The cells of a row, trimmed.
trait Cells {
    /// How many fields the row has.
    fn count(&self) -> usize;
    /// The cell of column `col` (UTF-8 text), empty past the last.
    fn cell(&self, col: usize) -> &[u8];
}

/// A cell's text (always UTF-8: a `csv` crate record's, or a plain line's ASCII).
fn text(cell: &[u8]) -> std::borrow::Cow<'_, str> {
    String::from_utf8_lossy(cell)
}

/// `bytes` without the whitespace around it: on ASCII text what `str::trim` trims (Unicode
/// whitespace, which includes the vertical tab, unlike `u8::is_ascii_whitespace`).
fn trim_ascii(bytes: &[u8]) -> &[u8] {
    let space = |b: &u8| matches!(b, b'\t' | b'\n' | 0x0b | 0x0c | b'\r' | b' ');
    let start = bytes.iter().position(|b| !space(b)).unwrap_or(bytes.len());
    let end = bytes
        .iter()
        .rposition(|b| !space(b))
        .map_or(start, |e| e + 1);
    bytes.get(start..end).unwrap_or(&[])
}

impl Cells for csv::StringRecord {
    fn count(&self) -> usize {
        self.len()
    }

    fn cell(&self, col: usize) -> &[u8] {
        self.get(col).unwrap_or("").as_bytes()
    }
}

/// A plain line (ASCII) and its fields.
struct PlainCells<'a> {
    text: &'a [u8],
    fields: &'a [(usize, usize)],
}

impl Cells for PlainCells<'_> {
    fn count(&self) -> usize {
        self.fields.len()
    }

    fn cell(&self, col: usize) -> &[u8] {
        self.fields
            .get(col)
            .and_then(|&(start, end)| self.text.get(start..end))
            .map_or(&[], trim_ascii)
    }
}

/// How the `csv` crate's line numbers, counted from where it took over, map to the file's.
#[derive(Debug, Clone, Copy)]
struct LineMap {
    /// The line of the first record it reads (where the record before ended).
    first: Option<u64>,
    /// Lines before the one it started on.
    offset: u64,
}

impl LineMap {
    const WHOLE_FILE: LineMap = LineMap {
        first: None,
        offset: 0,
    };

    fn line(&self, line: u64, first_record: bool) -> u64 {
        match self.first {
            Some(first) if first_record => first,
            _ => line + self.offset,
        }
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
///
/// Lines of plain ASCII (no quotes, `\n` or `\r\n` ends) are split and parsed on bytes, with no
/// allocation per row or field; from the first other line on (quoted fields, lone `\r`, non-ASCII
/// text, a line too long, a read error), or for the whole file when its header is such a line,
/// the `csv` crate reads the rest. Either way the values, errors and line numbers are the same.
pub fn read_samples_limited<R: Read>(
    reader: R,
    name: &str,
    options: &ReadOptions,
    max_rows: usize,
) -> CliResult<Recording> {
    read_samples_sized(reader, name, options, max_rows, None)
}

/// [`read_samples_limited`] of an input of about `size` bytes, when known: the rows are
/// allocated at once for about that many bytes of lines like the first.
fn read_samples_sized<R: Read>(
    reader: R,
    name: &str,
    options: &ReadOptions,
    max_rows: usize,
    size: Option<u64>,
) -> CliResult<Recording> {
    let mut sink = RowSink::kept();
    let (scales, skipped) = read_rows(reader, name, options, max_rows, size, &mut sink)?;
    finish(sink.rows, scales, skipped, name)
}

/// Reads the rows of `reader` into `sink`; the file's scales and the rows skipped.
fn read_rows<R: Read>(
    reader: R,
    name: &str,
    options: &ReadOptions,
    max_rows: usize,
    size: Option<u64>,
    rows: &mut RowSink<'_>,
) -> CliResult<(Scales, Vec<SkippedRow>)> {
    let mut input = Input::new(reader);
    let mut fields = Vec::new();
    // The first fill holds the first line whole (or all there is of it).
    input.fill();
    let separator = separator_of(input.unread());
    let Some(header) = plain_header(&mut input, separator, &mut fields) else {
        if separator == SPACES {
            return Err(failed_read(&mut input, name).unwrap_or_else(|| not_plain(name, 1)));
        }
        input.hand_over(false);
        return read_with_csv(input, separator, name, options, max_rows, rows);
    };
    input.pos += header.bom;
    // `line`: the file's line at `input.pos`; `record_line`: the `csv` crate's line number of
    // the next record, the line where the record before it ended (blank lines between do not
    // count; a record ended by `\r\n` ends at its `\r`, on its own line).
    let (layout, mut line, mut record_line) = match headerless_names(&header.names, options) {
        // The first line is the first row.
        Some(names) => (Layout::new(names, name, options)?, 1, 1),
        None => {
            input.pos += header.len;
            (
                Layout::new(header.names, name, options)?,
                if header.end == LineEnd::Eof { 1 } else { 2 },
                if header.end == LineEnd::Lf { 2 } else { 1 },
            )
        }
    };
    let mut skipped = Vec::new();
    let plan = fast::Plan::new(&layout, separator);
    loop {
        let eof = matches!(input.state, InputState::Eof);
        let data = input.unread();
        // A line of the common shape comes read whole; any other is split here and read by
        // `layout.row`.
        let fast = plan
            .as_ref()
            .and_then(|plan| plan.row(data, &layout, record_line));
        let (step, fast_row) = match fast {
            Some((row, len, end, next)) => (NextLine::Plain { len, end, next }, Some(row)),
            None => (next_line(data, eof, separator, &mut fields), None),
        };
        match step {
            NextLine::Plain { len, end, next } => {
                if len > 0 {
                    check_row_limit(rows, &skipped, max_rows, name, record_line)?;
                    if let (Some(size), 0) = (size, rows.len()) {
                        rows.reserve(reserved(size, len + 1, max_rows));
                    }
                    let parsed = match fast_row {
                        Some(row) => Ok(row),
                        None => {
                            let cells = PlainCells {
                                text: data.get(..len).unwrap_or(&[]),
                                fields: &fields,
                            };
                            layout.row(name, record_line, &cells)
                        }
                    };
                    keep(
                        parsed,
                        record_line,
                        options,
                        layout.scales,
                        rows,
                        &mut skipped,
                    )?;
                    record_line = if end == LineEnd::Lf { line + 1 } else { line };
                }
                if end != LineEnd::Eof {
                    line += 1;
                }
                input.pos += next;
            }
            NextLine::More if matches!(input.state, InputState::Open) => input.fill(),
            NextLine::More if eof => break,
            NextLine::Other if separator == SPACES => return Err(not_plain(name, line)),
            NextLine::More if separator == SPACES => {
                return Err(failed_read(&mut input, name).unwrap_or_else(|| not_plain(name, line)));
            }
            NextLine::Other | NextLine::More => {
                let map = LineMap {
                    first: Some(record_line),
                    offset: line - 1,
                };
                input.hand_over(true);
                let mut csv = csv_reader(false, separator, &mut input);
                read_csv_rows(
                    &mut csv,
                    map,
                    &layout,
                    name,
                    options,
                    max_rows,
                    rows,
                    &mut skipped,
                )?;
                break;
            }
        }
    }
    Ok((layout.scales, skipped))
}

/// The rows to allocate at the first row, `line` bytes long, of a file of `size` bytes: a
/// quarter more than the rest of the file in lines like it.
fn reserved(size: u64, line: usize, max_rows: usize) -> usize {
    let rest = usize::try_from(size).unwrap_or(usize::MAX) / line.max(1);
    rest.saturating_add(rest / 4 + 16).min(max_rows)
}

/// The refusal of a line the byte-level path does not read (a quote, other text than ASCII, a
/// lone `\r`, a failed read) in a file whose columns [`SPACES`] split: the `csv` crate, which
/// reads such lines in the other files, takes every space for a column.
fn not_plain(name: &str, line: u64) -> CliError {
    cli_err!(
        Input,
        "{name} line {line}: the columns are split by spaces, and this line is not plain \
         ASCII text (a quote, another character or a lone carriage return), or could not be read"
    )
    .hint("write the file with commas between the columns (CSV), which may quote cells")
}

/// The refusal of the read that failed, when one did (it is given out once).
fn failed_read<R>(input: &mut Input<R>, name: &str) -> Option<CliError> {
    match &mut input.state {
        InputState::Failed(e) => e.take().map(|e| io_error(name, &e)),
        InputState::Open | InputState::Eof => None,
    }
}

/// The first line of a file, read as a header by [`plain_header`].
struct PlainHeader {
    /// Its cells, trimmed.
    names: Vec<String>,
    /// How it ends.
    end: LineEnd,
    /// The length of the byte order mark before it (0 or 3).
    bom: usize,
    /// Its length, with its line end.
    len: usize,
}

/// The first line (after a UTF-8 byte order mark), when it is plain; the input is left at the
/// start of the file. `None` leaves the file to the `csv` crate.
fn plain_header<R: Read>(
    input: &mut Input<R>,
    separator: u8,
    fields: &mut Vec<(usize, usize)>,
) -> Option<PlainHeader> {
    const BOM: &[u8] = b"\xef\xbb\xbf";
    loop {
        let eof = matches!(input.state, InputState::Eof);
        let data = input.unread();
        let (bom, data) = match data.strip_prefix(BOM) {
            // The `csv` crate drops the mark when the first read gave more.
            Some(rest) if input.first_read > Some(BOM.len()) => (true, rest),
            Some(_) => return None,
            None => (false, data),
        };
        match next_line(data, eof, separator, fields) {
            NextLine::Plain { len, end, next } if len > 0 => {
                let text = std::str::from_utf8(data.get(..len)?).ok()?;
                let names = fields
                    .iter()
                    .map(|&(start, end)| text.get(start..end).unwrap_or("").trim().to_string())
                    .collect();
                return Some(PlainHeader {
                    names,
                    end,
                    bom: if bom { BOM.len() } else { 0 },
                    len: next,
                });
            }
            NextLine::More if matches!(input.state, InputState::Open) => input.fill(),
            // Blank lines first, quotes, other text than ASCII, no line end yet at a failed
            // read: as the `csv` crate reads them.
            _ => return None,
        }
    }
}

/// The `csv` crate's reader of a file whose columns `separator` splits.
fn csv_reader<R: Read>(has_headers: bool, separator: u8, reader: R) -> csv::Reader<R> {
    csv::ReaderBuilder::new()
        .has_headers(has_headers)
        .delimiter(separator)
        // Field counts are checked per row, so that --skip-bad-rows can skip a ragged one.
        .flexible(true)
        .trim(csv::Trim::All)
        .from_reader(reader)
}

/// The whole file read by the `csv` crate.
fn read_with_csv<R: Read>(
    input: Input<R>,
    separator: u8,
    name: &str,
    options: &ReadOptions,
    max_rows: usize,
    rows: &mut RowSink<'_>,
) -> CliResult<(Scales, Vec<SkippedRow>)> {
    let mut csv = csv_reader(true, separator, input);
    let first = csv
        .headers()
        .map_err(|e| csv_error(name, &e, |line| line))?;
    let first_line = first.position().map_or(1, |p| p.line());
    let headers: Vec<String> = first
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
    let mut skipped = Vec::new();
    let layout = match headerless_names(&headers, options) {
        Some(names) => {
            // The first line is the first row.
            let layout = Layout::new(names, name, options)?;
            let parsed = layout.row(name, first_line, &csv::StringRecord::from(headers));
            keep(
                parsed,
                first_line,
                options,
                layout.scales,
                rows,
                &mut skipped,
            )?;
            layout
        }
        None => Layout::new(headers, name, options)?,
    };
    read_csv_rows(
        &mut csv,
        LineMap::WHOLE_FILE,
        &layout,
        name,
        options,
        max_rows,
        rows,
        &mut skipped,
    )?;
    Ok((layout.scales, skipped))
}

/// Reads the remaining rows with the `csv` crate.
#[allow(clippy::too_many_arguments)]
fn read_csv_rows<R: Read>(
    csv: &mut csv::Reader<R>,
    map: LineMap,
    layout: &Layout,
    name: &str,
    options: &ReadOptions,
    max_rows: usize,
    rows: &mut RowSink<'_>,
    skipped: &mut Vec<SkippedRow>,
) -> CliResult<()> {
    let mut record = csv::StringRecord::new();
    let mut first = true;
    loop {
        match csv.read_record(&mut record) {
            Ok(true) => {}
            Ok(false) => break,
            Err(e) => return Err(csv_error(name, &e, |line| map.line(line, first))),
        }
        let line = record.position().map_or(0, |p| map.line(p.line(), first));
        first = false;
        check_row_limit(rows, skipped, max_rows, name, line)?;
        let parsed = layout.row(name, line, &record);
        keep(parsed, line, options, layout.scales, rows, skipped)?;
    }
    Ok(())
}

fn check_row_limit(
    rows: &RowSink<'_>,
    skipped: &[SkippedRow],
    max_rows: usize,
    name: &str,
    line: u64,
) -> CliResult<()> {
    if rows.len() + skipped.len() >= max_rows {
        return Err(cli_err!(
            Input,
            "{name} has more than {max_rows} data rows (line {line}); longer files are refused"
        )
        .hint("a calibration needs minutes of data: split or decimate the file"));
    }
    Ok(())
}

/// Keeps a row, or records it skipped, or refuses the file.
fn keep(
    parsed: Result<Row, (BadRow, CliError)>,
    line: u64,
    options: &ReadOptions,
    scales: Scales,
    rows: &mut RowSink<'_>,
    skipped: &mut Vec<SkippedRow>,
) -> CliResult<()> {
    match parsed {
        Ok(row) => rows.push(row, scales)?,
        Err((reason, _)) if options.skip_bad_rows => skipped.push(SkippedRow { line, reason }),
        Err((_, e)) => {
            return Err(e.hint("fix or remove the row, or pass --skip-bad-rows to skip such rows"))
        }
    }
    Ok(())
}

fn finish(
    rows: Vec<Row>,
    scales: Scales,
    skipped: Vec<SkippedRow>,
    name: &str,
) -> CliResult<Recording> {
    check_not_empty(rows.len(), name)?;
    Ok(Recording {
        rows,
        scales,
        skipped,
    })
}

/// A file with a header and no data rows is refused.
fn check_not_empty(rows: usize, name: &str) -> CliResult<()> {
    if rows == 0 {
        return Err(cli_err!(Input, "{name} has a header but no data rows"));
    }
    Ok(())
}

/// What the header says: where each column is, its unit, the scales.
#[derive(Debug)]
struct Layout {
    /// How many columns the header has.
    width: usize,
    /// Column and unit of each of [`AXES`].
    columns: [Option<(usize, Option<f64>)>; 6],
    /// No accelerometer columns, in a file read for its magnetometer.
    mag_only: bool,
    /// How many magnetometer columns there are (0 or 3).
    mag_present: usize,
    /// The time column ([`time_column`]).
    time: Option<TimeColumn>,
    position_col: Option<usize>,
    run_col: Option<usize>,
    accel_factor: f64,
    mag_factor: f64,
    scales: Scales,
}

impl Layout {
    fn new(headers: Vec<String>, name: &str, options: &ReadOptions) -> CliResult<Layout> {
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
        Ok(Layout {
            width: headers.len(),
            columns,
            mag_only,
            mag_present,
            time,
            position_col,
            run_col,
            accel_factor: options.accel_scale.unwrap_or(1.0),
            mag_factor: options.mag_scale.unwrap_or(1.0),
            scales,
        })
    }

    /// One data row at `line`, or why it cannot be read (the checks in the order of the
    /// messages: field count, the six axes in turn, position, t, the scales).
    fn row<C: Cells>(&self, name: &str, line: u64, record: &C) -> Result<Row, (BadRow, CliError)> {
        let cell = |col: usize| record.cell(col);
        let number = |col: usize, label: &str| -> Result<f64, (BadRow, CliError)> {
            let bytes = cell(col);
            let value = decimal::parse(bytes).ok_or_else(|| {
                (
                    BadRow::NotANumber,
                    not_a_number(name, line, label, &text(bytes)),
                )
            })?;
            if !value.is_finite() {
                let text = text(bytes);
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
        if record.count() != self.width {
            let reason = if record.count() < self.width {
                BadRow::TooFewColumns
            } else {
                BadRow::TooManyColumns
            };
            return Err((
                reason,
                cli_err!(
                    Input,
                    "{name} line {line}: {} fields where the header has {}",
                    record.count(),
                    self.width
                ),
            ));
        }
        let mut values = [0.0; 6];
        for ((value, column), axis) in values.iter_mut().zip(&self.columns).zip(AXES) {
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
                                text(cell(*col))
                            ),
                        ));
                    }
                }
            }
        }
        let [ax, ay, az, mx, my, mz] = values;
        let scale3 = |v: [f64; 3], f: f64, first: usize| -> Result<[f64; 3], (BadRow, CliError)> {
            let scaled = v.map(|x| x * f);
            match scaled.iter().position(|x| !x.is_finite()) {
                // A finite reading times a huge --accel-scale/--mag-scale overflows.
                Some(k) => Err((
                    BadRow::NotFinite,
                    cli_err!(
                        Input,
                        "{name} line {line}, column {}: {} times the scale {} is not finite",
                        AXES.get(first + k).unwrap_or(&"?"),
                        short(v.get(k).copied().unwrap_or(f64::NAN)),
                        short(f)
                    ),
                )),
                None => Ok(scaled),
            }
        };
        let position = match self.position_col.map(cell).map(text) {
            None => None,
            Some(text) if text.is_empty() => None,
            Some(text) => match text.parse::<u8>() {
                Ok(p @ 1..=6) => Some(p),
                _ => {
                    return Err((
                        BadRow::BadPosition,
                        cli_err!(
                            Input,
                            "{name} line {line}, column position: {text:?} is not a position 1-6"
                        ),
                    ))
                }
            },
        };
        Ok(Row {
            line,
            t: match &self.time {
                Some(time) if time.strict => Some(number(time.col, &time.label)? / time.per_second),
                Some(time) => decimal::parse(cell(time.col))
                    .filter(|v| v.is_finite())
                    .map(|v| v / time.per_second),
                None => None,
            },
            accel: if self.mag_only {
                [f64::NAN; 3]
            } else {
                scale3([ax, ay, az], self.accel_factor, 0)?
            },
            mag: match self.mag_present {
                3 => Some(scale3([mx, my, mz], self.mag_factor, 3)?),
                _ => None,
            },
            position,
            run: self
                .run_col
                .map(cell)
                .filter(|s| !s.is_empty())
                .map(|s| text(s).into_owned()),
        })
    }
}

/// Why a first line that names none of the needed columns is not a header: a comment line, or
/// columns separated by something else than commas. `None` when it looks like one.
fn not_a_header(headers: &[String], name: &str) -> Option<CliError> {
    let first = headers.first()?;
    if first.starts_with('#') {
        return Some(
            cli_err!(
                Input,
                "{name} starts with a comment line ({}), not the header",
                short_text(&headers.join(","))
            )
            .hint("remove the comment lines: the first line must name the columns, e.g. t,ax,ay,az,mx,my,mz"),
        );
    }
    let [only] = headers else { return None };
    let (_, what) = [(';', "semicolons"), ('\t', "tabs")]
        .into_iter()
        .find(|(c, _)| only.contains(*c))?;
    Some(
        cli_err!(
            Input,
            "{name} is not comma-separated: its header {} is one column split by {what}",
            short_text(only)
        )
        .hint("separate the columns by commas, e.g. t,ax,ay,az,mx,my,mz"),
    )
}

/// `text` quoted for a message, cut to 60 characters.
fn short_text(text: &str) -> String {
    let cut: String = text.chars().take(60).collect();
    let more = if cut.len() < text.len() { "…" } else { "" };
    format!("{:?}", cut + more)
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

/// The message of a `csv` crate error; `line` maps its line numbers to the file's.
fn csv_error(name: &str, e: &csv::Error, line: impl Fn(u64) -> u64) -> CliError {
    match e.kind() {
        csv::ErrorKind::UnequalLengths {
            pos,
            expected_len,
            len,
        } => cli_err!(
            Input,
            "{name} line {}: {len} fields where the header has {expected_len}",
            pos.as_ref().map_or(0, |p| line(p.line()))
        ),
        csv::ErrorKind::Utf8 { pos, .. } => cli_err!(
            Input,
            "{name} line {}: not valid UTF-8 text",
            pos.as_ref().map_or(0, |p| line(p.line()))
        ),
        csv::ErrorKind::Io(io) => io_error(name, io),
        _ => cli_err!(Input, "{name}: {e}"),
    }
}

/// The refusal of a failed read (a line too long among them).
fn io_error(name: &str, io: &std::io::Error) -> CliError {
    match io.get_ref().and_then(|e| e.downcast_ref::<LineTooLong>()) {
        Some(long) => cli_err!(Input, "{name}: {long}; refused")
            .hint("a sample row is a few dozen characters: is this a sample file?"),
        None => cli_err!(Input, "{name}: cannot read: {io}"),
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
        let e = read("1,2,3,4\n4,5,6,7\n").unwrap_err().to_string();
        assert!(e.contains("no header: its first line is 4 numbers"), "{e}");
        let e = read("ax,ay,az\n1,2\n").unwrap_err().to_string();
        assert!(e.contains("2 fields"), "{e}");
        let e = read("ax,ay,az,mx,my\n1,2,3,4,5\n").unwrap_err().to_string();
        assert!(e.contains("no column mz"), "{e}");
        // Columns split by semicolons or tabs are read as such; a decimal comma is named.
        let r = read("t;ax;ay;az;mx;my;mz\n0;1;2;3;4;5;6\n").unwrap();
        assert_eq!(r.rows[0].accel, [1.0, 2.0, 3.0]);
        assert_eq!(r.rows[0].mag, Some([4.0, 5.0, 6.0]));
        let r = read("t\tax\tay\taz\n0\t1\t2\t3\n").unwrap();
        assert_eq!(r.rows[0].accel, [1.0, 2.0, 3.0]);
        let e = read("ax;ay;az\n1,5;2;3\n").unwrap_err().to_string();
        assert!(
            e.contains("\"1,5\" is not a number (a decimal comma"),
            "{e}"
        );
        // Columns split by runs of spaces or tabs; a quote there is refused by name.
        let r = read("  t ax  ay  az \n0 1  2\t 3\t\n").unwrap();
        assert_eq!(r.rows[0].accel, [1.0, 2.0, 3.0]);
        let e = read("t ax ay az\n0 1 \"2\" 3\n").unwrap_err().to_string();
        assert!(e.contains("line 2: the columns are split by spaces"), "{e}");
        // Blank lines before the header: its separator is not looked for there.
        let e = read("\nt;ax;ay;az\n0;1;2;3\n").unwrap_err().to_string();
        assert!(e.contains("split by semicolons"), "{e}");
        // Time columns in seconds, milliseconds or microseconds.
        for (header, t) in [
            ("t", 2.5),
            ("time", 2.5),
            ("Timestamp_ms", 2.5e-3),
            ("micros", 2.5e-6),
        ] {
            let r = read(&format!("{header},ax,ay,az\n2.5,1,2,3\n")).unwrap();
            assert_eq!(r.rows[0].t, Some(t), "{header}");
        }
        // Another logger's time column may hold clock times: such a row has no time. This
        // format's own `t` must be a number.
        let r = read("timestamp,ax,ay,az\n12:00:01.5,1,2,3\n").unwrap();
        assert_eq!(r.rows[0].t, None);
        let e = read("t,ax,ay,az\nnow,1,2,3\n").unwrap_err().to_string();
        assert!(e.contains("column t: \"now\" is not a number"), "{e}");
        let e = read("# logged by a sketch\nax,ay,az\n1,2,3\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("starts with a comment line"), "{e}");
        // The names other loggers use, with or without a unit.
        let r = read("t,accX,accY,accZ,mag_x_uT,mag_y_uT,mag_z_uT\n0,0,0,1,20,0,40\n").unwrap();
        assert_eq!(r.rows[0].accel, [0.0, 0.0, 1.0]);
        assert_eq!(r.rows[0].mag, Some([20.0, 0.0, 40.0]));
        assert_eq!(r.scales.mag_to_ut, Some(1.0));
        let e = read("ax,ay,az,acc_x\n1,2,3,4\n").unwrap_err().to_string();
        assert!(e.contains("both give ax"), "{e}");
        // A `#` that begins a header which has the columns is just a column name.
        assert!(read("#t,ax,ay,az\n0,1,2,3\n").is_ok());
        let e = read("ax,ay,az,position\n1,2,3,7\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("position 1-6"), "{e}");
    }

    /// `text` with its commas replaced by `blank`, and blanks before and after every line.
    fn with_blanks(text: &str, blank: &str) -> String {
        text.lines()
            .map(|l| format!("{blank}{}{blank}\n", l.replace(',', blank)))
            .collect()
    }

    #[test]
    fn reads_files_split_by_spaces_as_their_comma_form() {
        let comma =
            "t,ax,ay,az,mx,my,mz,position\n0,1,-2.5,3,20,-4,40,1\n0.02,1e-3,0,-1,21,-4,41,2\n";
        // Spaces first on the first line: tabs alone there make a tab-separated file.
        for blank in [" ", "   ", " \t ", " \t\t"] {
            let spaced = with_blanks(comma, blank);
            assert_eq!(outcome(read(&spaced)), outcome(read(comma)), "{spaced:?}");
        }
    }

    #[test]
    fn reads_three_numbers_a_row_without_a_header_as_one_sensor() {
        let text = "20.5,-3,41\n21,-2.5,40\n";
        let mag = ReadOptions {
            require_mag: true,
            ..ReadOptions::default()
        };
        for form in [text.to_string(), with_blanks(text, " ")] {
            // A file read for its magnetometer: mx,my,mz, the first line its first row.
            let r = read_samples_from(form.as_bytes(), "m.txt", &mag).unwrap();
            assert_eq!(r.rows.len(), 2);
            assert_eq!((r.rows[0].line, r.rows[1].line), (1, 2));
            assert_eq!(r.rows[0].mag, Some([20.5, -3.0, 41.0]));
            assert!(r.rows[0].accel.iter().all(|a| a.is_nan()));
            // Else an accelerometer's.
            let r = read(&form).unwrap();
            assert_eq!(r.rows[1].accel, [21.0, -2.5, 40.0]);
            assert_eq!(r.rows[1].mag, None);
        }
        // A bad row is named by its line in the file.
        let e = read("1,2,3\n4,x,6\n").unwrap_err().to_string();
        assert!(e.contains("line 2, column ay"), "{e}");
        // Six numbers a row: which sensor comes first is not guessed.
        let e = read_samples_from("1,2,3,4,5,6\n".as_bytes(), "m.txt", &mag)
            .unwrap_err()
            .to_string();
        assert!(e.contains("no header: its first line is 6 numbers"), "{e}");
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

    /// A reader giving `data` in reads of the sizes in `sizes` (in turn, at most what is asked)
    /// and failing once `fail_at` bytes were given.
    struct Chunky<'a> {
        data: &'a [u8],
        pos: usize,
        sizes: Vec<usize>,
        reads: usize,
        fail_at: Option<usize>,
    }

    impl Read for Chunky<'_> {
        fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
            if self.fail_at.is_some_and(|f| self.pos >= f) {
                return Err(std::io::Error::other("the disk is on fire"));
            }
            let size = self.sizes[self.reads % self.sizes.len()];
            self.reads += 1;
            let limit = self.fail_at.unwrap_or(usize::MAX).min(self.data.len());
            let n = size.min(buf.len()).min(limit - self.pos);
            buf[..n].copy_from_slice(&self.data[self.pos..self.pos + n]);
            self.pos += n;
            Ok(n)
        }
    }

    fn outcome(result: CliResult<Recording>) -> String {
        match result {
            Ok(r) => format!("{:?}", (r.rows, r.scales, r.skipped)),
            Err(e) => format!("error {:?}: {} (hint {:?})", e.kind, e.message, e.hint),
        }
    }

    /// Reads `data` with the byte-level reader and with the `csv` crate's (the reader as it
    /// was), through the same kind of reader, and compares everything.
    fn same_as_csv(
        data: &[u8],
        options: &ReadOptions,
        max_rows: usize,
        sizes: &[usize],
        fail_at: Option<usize>,
    ) {
        let chunky = || Chunky {
            data,
            pos: 0,
            sizes: sizes.to_vec(),
            reads: 0,
            fail_at,
        };
        let new = outcome(read_samples_limited(chunky(), "d.csv", options, max_rows));
        let old = outcome(reference::read_samples_limited(
            chunky(),
            "d.csv",
            options,
            max_rows,
        ));
        assert_eq!(
            new,
            old,
            "input {:?}, {options:?}, max_rows {max_rows}, reads {sizes:?}, fail_at {fail_at:?}",
            String::from_utf8_lossy(data)
        );
        // Streamed in chunks of 1-3 rows: the same rows in order, the same errors.
        for chunk_rows in 1..=3 {
            let mut rows = Vec::new();
            let mut chunks_ok = true;
            let streamed = stream_samples_from(
                chunky(),
                "d.csv",
                options,
                max_rows,
                chunk_rows,
                &mut |scales, chunk| {
                    chunks_ok &= !chunk.is_empty() && chunk.len() <= chunk_rows;
                    rows.push((scales, chunk));
                    Ok(())
                },
            );
            let streamed = streamed.map(|s| {
                assert!(rows.iter().all(|(scales, _)| *scales == s.scales));
                let all: Vec<Row> = rows.drain(..).flat_map(|(_, c)| c).collect();
                assert_eq!(all.len(), s.rows);
                Recording {
                    rows: all,
                    scales: s.scales,
                    skipped: s.skipped,
                }
            });
            assert!(chunks_ok, "chunks of at most {chunk_rows} rows, none empty");
            assert_eq!(
                outcome(streamed),
                new,
                "streamed by {chunk_rows}: input {:?}",
                String::from_utf8_lossy(data)
            );
        }
    }

    /// xorshift64*: deterministic cases.
    struct Rng(u64);

    impl Rng {
        fn below(&mut self, n: usize) -> usize {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as usize % n
        }

        fn pick<'a>(&mut self, items: &[&'a str]) -> &'a str {
            items[self.below(items.len())]
        }
    }

    fn random_options(rng: &mut Rng) -> (ReadOptions, usize) {
        let scales = [None, Some(1e-3), Some(1e300), Some(-1e-300), Some(1.0)];
        let options = ReadOptions {
            accel_scale: scales[rng.below(scales.len())],
            mag_scale: scales[rng.below(scales.len())],
            require_mag: rng.below(2) == 0,
            skip_bad_rows: rng.below(2) == 0,
        };
        let max_rows = [1, 2, 3, 5, 1000][rng.below(5)];
        (options, max_rows)
    }

    fn random_reads(rng: &mut Rng) -> (Vec<usize>, Option<usize>, usize) {
        let sizes = match rng.below(4) {
            0 => vec![8192],
            1 => vec![1],
            2 => vec![1 + rng.below(7), 1 + rng.below(100), 8192],
            _ => vec![1 + rng.below(3000), 1 + rng.below(8192)],
        };
        let fail = rng.below(6) == 0;
        (sizes, fail.then_some(()).map(|()| 0), usize::from(fail))
    }

    #[test]
    fn reads_as_the_csv_crate_did_on_random_files() {
        // A longer soak: ECOMPASS_CSV_SOAK=<cases>[,<seed>].
        let soak = std::env::var("ECOMPASS_CSV_SOAK").unwrap_or_default();
        let mut soak = soak.split(',').map(|s| s.parse::<u64>().ok());
        let cases = soak.next().flatten().unwrap_or(30_000);
        let mut rng = Rng(soak.next().flatten().unwrap_or(0x5eed_cafe_f00d_0001));
        let names = [
            "t",
            "ax",
            "ay",
            "az",
            "mx",
            "my",
            "mz",
            "position",
            "run",
            "ax_g",
            "ay_g",
            "az_g",
            "mx_uT",
            "my_uT",
            "mz_uT",
            "mx_counts",
            "t_s",
            "time_ms",
            "Timestamp",
            "temp",
            "AX",
            " ay ",
            "\"az\"",
            "mz_mG",
            "ax_mps2",
            "\u{b5}",
            "\t mx",
            "my\u{a0}",
            "\u{feff}ax",
            "x\x0by",
        ];
        let cells = [
            "0",
            "1",
            "-2.5",
            "1000",
            "0.001",
            "-0",
            "32767",
            "-32768",
            "-4096",
            "1e999",
            "nan",
            "inf",
            "",
            " 1.5 ",
            "\t2\x0b",
            "\x0c3\x0c",
            "x",
            "\"3\"",
            "\"1,2\"",
            "\"a\nb\"",
            "\"\"",
            "\u{b5}",
            "\u{a0}1",
            "1\u{a0}",
            "\x1c1",
            "\u{feff}1",
            "+5",
            "1,5",
            "-0;25",
            ".5",
            "1e5",
            "3",
            "7",
            "1.25e-3",
            "123456789012345678901",
            "9.80665",
            "-0.000123",
            "4",
            "5",
            "6",
            "r1",
            "a\"b",
            "\r",
            "\u{ff}",
        ];
        let ends = [
            "\n", "\n", "\n", "\n", "\r\n", "\r\n", "\r", "\n\n", "\r\n\r\n", "\n \n",
        ];
        for case in 0..cases {
            let mut text = String::new();
            if rng.below(5) == 0 {
                text.push('\u{feff}');
            }
            if rng.below(30) == 0 {
                text.push_str(rng.pick(&["\n", "\r\n", " \n", "1,2,3\n"]));
            }
            let width = match rng.below(3) {
                0 => 3,
                1 => 6,
                _ => 2 + rng.below(8),
            };
            let header: Vec<&str> = match rng.below(3) {
                0 => vec!["t", "ax", "ay", "az", "mx", "my", "mz", "position", "run"],
                1 => vec!["mx", "my", "mz"],
                _ => (0..width).map(|_| rng.pick(&names)).collect(),
            };
            let width = header.len();
            // Commas mostly; semicolons and tabs as other loggers and spreadsheets write.
            let separator = rng.pick(&[",", ",", ";", "\t"]);
            text.push_str(&header.join(separator));
            let rows = rng.below(8);
            for r in 0..=rows {
                text.push_str(rng.pick(&ends));
                if r == rows && rng.below(2) == 0 {
                    break;
                }
                let fields = match rng.below(10) {
                    0 => width.saturating_sub(1),
                    1 => width + 1,
                    _ => width,
                };
                let row: Vec<String> = (0..fields)
                    .map(|_| match rng.below(3) {
                        0 => rng.pick(&cells).to_string(),
                        _ => format!("{}.{}", rng.below(2000) as i64 - 1000, rng.below(1000)),
                    })
                    .collect();
                text.push_str(&row.join(separator));
            }
            let mut data = text.into_bytes();
            if rng.below(40) == 0 && !data.is_empty() {
                let at = rng.below(data.len());
                data[at] = [0xff, b'"', b'\r', b'\n', b',', 0, b';', b'\t'][rng.below(8)];
            }
            let (options, max_rows) = random_options(&mut rng);
            let (sizes, fail, _) = random_reads(&mut rng);
            let fail_at = fail.map(|_| rng.below(data.len() + 1));
            same_as_csv(&data, &options, max_rows, &sizes, fail_at);
            if case % 3 == 0 {
                same_as_csv(&data, &options, max_rows, &[8192], None);
            }
        }
    }

    #[test]
    fn reads_as_the_csv_crate_did_on_long_lines() {
        let mut rng = Rng(0x10e6_11e5);
        let header = "t,ax,ay,az,mx,my,mz,position";
        let row = "0.02,1.5,-2,1000,200,0,400,";
        let bad = "0.02,1.5,x,1000,200,0,400,";
        let long = |n: usize| format!("0.02,{},1,1,1,1,1,", "1".repeat(n));
        let mut files: Vec<Vec<u8>> = Vec::new();
        for n in [65_000, 65_530, 65_536, 65_537, 65_540, 70_000, 200_000] {
            for end in ["\n", "\r\n", "\r"] {
                let rows: Vec<String> = (0..(n / row.len() + 50))
                    .map(|i| {
                        if i == 9 {
                            bad.to_string()
                        } else {
                            row.to_string()
                        }
                    })
                    .collect();
                // Old-Mac (CR only) and other line ends through the whole file.
                files.push(format!("{header}{end}{}{end}", rows.join(end)).into_bytes());
                // A long line after good rows, or after a bad one.
                files.push(
                    format!(
                        "{header}{end}{row}{end}{row}{end}{}{end}{row}{end}",
                        long(n)
                    )
                    .into_bytes(),
                );
                files.push(
                    format!(
                        "{header}{end}{row}{end}{bad}{end}{}{end}{row}{end}",
                        long(n)
                    )
                    .into_bytes(),
                );
                files.push(
                    format!("{header}{end}{row}{end}\"{}\"{end}{row}{end}", long(n)).into_bytes(),
                );
                files.push(format!("{}{end}{row}{end}", "t".repeat(n)).into_bytes());
                files.push(format!("{header}{end}{}", "\n".repeat(n)).into_bytes());
            }
        }
        // A very long run of short rows (many refills), and a quoted row late in it.
        let many: Vec<&str> = (0..20_000).map(|_| row).collect();
        files.push(format!("{header}\n{}\n", many.join("\n")).into_bytes());
        files.push(
            format!(
                "{header}\r\n{}\r\n\"1\",2,3,4,5,6,7,\r\n{row}",
                many.join("\r\n")
            )
            .into_bytes(),
        );
        files.push(format!("{header}\n{}\n{bad}\n", many.join("\n")).into_bytes());
        for data in &files {
            for _ in 0..3 {
                let (options, _) = random_options(&mut rng);
                let max_rows = [5, 1000, 100_000][rng.below(3)];
                let (sizes, fail, _) = random_reads(&mut rng);
                let fail_at = fail.map(|_| rng.below(data.len() + 1));
                same_as_csv(data, &options, max_rows, &sizes, fail_at);
            }
            same_as_csv(data, &ReadOptions::default(), MAX_ROWS, &[8192], None);
        }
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
