//! The common line read in one pass: a [`Plan`] of the header's columns, and [`Plan::row`],
//! which splits a line and parses its numbers together, or gives up on anything else.
//!
//! A sample file is almost always lines of plain decimals between separators. The general path
//! ([`super::next_line`], then [`super::Layout::row`]) splits the line into fields, trims each,
//! and parses it as `str::parse::<f64>` would, with every refusal's message; that was about
//! 3 300 instructions a row of `t,ax,ay,az,mx,my,mz,position` (callgrind), twice the whole
//! calibrator's. Here the line is read once, field by field, and only the shape that needs no
//! message is taken: in the number columns a decimal that one f64 operation gives exactly as
//! `str::parse` does ([`decimal::plain`]: at most 19 digits, a mantissa ≤ 2^53, an exponent
//! within ±22), no marker value; a position of one digit 1-6 or nothing; an empty run; no
//! blanks, quotes or text beyond ASCII. Any other line goes to the general path, which then
//! reads it (or refuses it) as before: the rows are the same bit for bit either way (the
//! reader's differential test checks both paths against an independent reference reader).

use super::{decimal, marker_value, Layout, LineEnd, Row, AXES};

/// What one column of the header is, for [`Plan::row`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Slot {
    /// A number: `0..6` one of [`AXES`], 6 the time.
    Value(usize),
    Position,
    Run,
    /// A column the samples do not use.
    Ignored,
}

/// The time column's slot in [`Slot::Value`].
const TIME: usize = 6;

/// The header's columns in order, and the separator between them.
#[derive(Debug, Clone)]
pub(super) struct Plan {
    slots: Vec<Slot>,
    separator: u8,
}

impl Plan {
    /// The plan of `layout`'s columns in a file `separator` splits; `None` when it takes no
    /// fast path (a file split by spaces, where blanks need the general path's rules).
    pub(super) fn new(layout: &Layout, separator: u8) -> Option<Plan> {
        if !super::SEPARATORS.contains(&separator) {
            return None;
        }
        let mut slots = vec![Slot::Ignored; layout.width];
        let mut take = |col: usize, slot: Slot| -> Option<()> {
            let entry = slots.get_mut(col)?;
            // A column with two roles is left to the general path.
            (*entry == Slot::Ignored).then(|| *entry = slot)
        };
        for (axis, column) in layout.columns.iter().enumerate() {
            if let Some((col, _)) = column {
                take(*col, Slot::Value(axis))?;
            }
        }
        if let Some(time) = &layout.time {
            take(time.col, Slot::Value(TIME))?;
        }
        if let Some(col) = layout.position_col {
            take(col, Slot::Position)?;
        }
        if let Some(col) = layout.run_col {
            take(col, Slot::Run)?;
        }
        Some(Plan { slots, separator })
    }

    /// The row of the line at the start of `data` (the record at `line`), the line's length
    /// (without its end), how it ends and where the next starts, when the line ends with `\n`
    /// (or `\r\n`) within `data` and has the common shape; `None` leaves the line to the
    /// general path.
    pub(super) fn row(
        &self,
        data: &[u8],
        layout: &Layout,
        line: u64,
    ) -> Option<(Row, usize, LineEnd, usize)> {
        let lf = memchr::memchr(b'\n', data)?;
        let text = data.get(..lf)?;
        let (text, end) = match text.strip_suffix(b"\r") {
            Some(text) => (text, LineEnd::CrLf),
            None => (text, LineEnd::Lf),
        };
        if text.is_empty() {
            return None;
        }
        let mut values = [0.0; 7];
        let mut position = None;
        let mut at = 0;
        for (k, slot) in self.slots.iter().enumerate() {
            if k > 0 {
                if text.get(at) != Some(&self.separator) {
                    return None;
                }
                at += 1;
            }
            let rest = text.get(at..)?;
            at += match slot {
                Slot::Value(v) => {
                    let (value, used) = self.number(rest)?;
                    *values.get_mut(*v)? = value;
                    used
                }
                Slot::Position => match rest {
                    [d @ b'1'..=b'6', ..] => {
                        position = Some(d - b'0');
                        1
                    }
                    _ => 0,
                },
                Slot::Run => 0,
                Slot::Ignored => self.ignored(rest)?,
            };
        }
        if at != text.len() {
            return None;
        }
        let [ax, ay, az, mx, my, mz, t] = values;
        // Raw counts (no unit) that are a sensor's marker value get the general path's verdict.
        for ((value, column), axis) in values.iter().zip(&layout.columns).zip(AXES) {
            if let Some((_, None)) = column {
                marker_value(*value, axis.starts_with('m'))
                    .is_none()
                    .then_some(())?;
            }
        }
        let scale = |v: [f64; 3], f: f64| {
            let v = v.map(|x| x * f);
            v.iter().all(|x| x.is_finite()).then_some(v)
        };
        let row = Row {
            line,
            t: layout.time.as_ref().map(|time| t / time.per_second),
            accel: if layout.mag_only {
                [f64::NAN; 3]
            } else {
                scale([ax, ay, az], layout.accel_factor)?
            },
            mag: match layout.mag_present {
                3 => Some(scale([mx, my, mz], layout.mag_factor)?),
                _ => None,
            },
            position,
            run: None,
        };
        Some((row, text.len(), end, lf + 1))
    }

    /// The number at the start of `text`, up to the separator or the end, and its length, when
    /// one f64 operation gives it exactly as `str::parse` does ([`decimal::plain`]).
    fn number(&self, text: &[u8]) -> Option<(f64, usize)> {
        let (value, used) = decimal::plain_prefix(text)?;
        text.get(used)
            .is_none_or(|b| *b == self.separator)
            .then_some((value, used))
    }

    /// The length of the ignored field at the start of `text`: up to the separator, any text
    /// but a quote, a `\r` or a byte beyond ASCII (what sends a line to the `csv` crate).
    fn ignored(&self, text: &[u8]) -> Option<usize> {
        let len = memchr::memchr(self.separator, text).unwrap_or(text.len());
        let field = text.get(..len)?;
        field
            .iter()
            .all(|b| b.is_ascii() && *b != b'"' && *b != b'\r')
            .then_some(len)
    }
}

#[cfg(test)]
mod tests {
    use super::super::{next_line, NextLine, PlainCells, ReadOptions};
    use super::*;

    fn layout(header: &str, options: &ReadOptions) -> Layout {
        let names = header.split(',').map(str::to_string).collect();
        Layout::new(names, "test.csv", options).unwrap()
    }

    /// The general path's row of the line at the start of `data`, or its refusal's message.
    fn general(layout: &Layout, data: &[u8]) -> Result<Row, String> {
        let mut fields = Vec::new();
        match next_line(data, false, b',', &mut fields) {
            NextLine::Plain { len, .. } => {
                let cells = PlainCells {
                    text: &data[..len],
                    fields: &fields,
                };
                layout
                    .row("test.csv", 2, &cells)
                    .map_err(|(_, e)| e.to_string())
            }
            other => Err(format!("{other:?}")),
        }
    }

    /// Lines of the common shape are taken, and give the general path's row bit for bit; any
    /// other shape is left to it (which reads or refuses it as before).
    #[test]
    fn takes_plain_lines_as_the_general_path_reads_them() {
        let options = ReadOptions::default();
        let full = layout("t,ax,ay,az,mx,my,mz,position,run,temp", &options);
        let taken = [
            "0.020,27,-45,1066,-52,-75,237,,,21.5\n",
            "1.5,-0,0.001,1000,200,0,400,3,,x y\r\n",
            "0,9007199254740992,-9007199254740992,1,2,3,4,6,,\n",
            "123.456789012345,1,2,3,4,5,6,1,,\n",
            "-0.5,00012,0.000000000000000001,4,5,6,7,,,\n",
            // Signs, exponents and points without digits on one side: what `str::parse` reads
            // the same.
            "0.02,+27,1e3,.5,5.,-75,2.5E-2,,,\n",
        ];
        let left = [
            // Blanks, and what is no number: the general path trims, reads or refuses them.
            " 0.02,27,-45,1066,-52,-75,237,,,\n",
            "0.02,27 ,-45,1066,-52,-75,237,,,\n",
            "0.02,-,-45,1066,-52,-75,237,,,\n",
            "0.02,1.2.3,-45,1066,-52,-75,237,,,\n",
            "0.02,nan,-45,1066,-52,-75,237,,,\n",
            "0.02,1e999,-45,1066,-52,-75,237,,,\n",
            // Too many digits, a mantissa past 2^53, an exponent past 22, marker values of raw
            // counts.
            "0.02,12345678901234567890,-45,1066,-52,-75,237,,,\n",
            "0.02,9007199254740993,-45,1066,-52,-75,237,,,\n",
            "0.02,1e23,-45,1066,-52,-75,237,,,\n",
            "0.02,32767,-45,1066,-52,-75,237,,,\n",
            "0.02,27,-45,1066,-4096,-75,237,,,\n",
            // Positions other than one digit 1-6, a run, field counts, quotes, text beyond
            // ASCII, a lone `\r`, a blank line, no line end yet.
            "0.02,27,-45,1066,-52,-75,237,7,,\n",
            "0.02,27,-45,1066,-52,-75,237,03,,\n",
            "0.02,27,-45,1066,-52,-75,237,,r1,\n",
            "0.02,27,-45,1066,-52,-75,237,,\n",
            "0.02,27,-45,1066,-52,-75,237,,,,\n",
            "0.02,27,-45,1066,-52,-75,237,,,\"1\"\n",
            "0.02,27,-45,1066,-52,-75,237,,,\u{b5}T\n",
            "0.02,27,-45,1066,-52,-75,237,,,a\rb\n",
            "0.02,27,-45\r,1066,-52,-75,237,,,\n",
            "\n",
            "0.02,27,-45,1066,-52,-75,237,,,",
        ];
        let mut count = 0;
        for line in taken.iter().chain(&left) {
            let plan = Plan::new(&full, b',').unwrap();
            let data = line.as_bytes();
            if let Some((row, len, end, next)) = plan.row(data, &full, 2) {
                assert_eq!(Ok(&row), general(&full, data).as_ref(), "{line:?}");
                assert_eq!(next, line.len(), "{line:?}");
                assert_eq!(len, line.trim_end_matches(['\r', '\n']).len(), "{line:?}");
                assert_eq!(end == LineEnd::CrLf, line.ends_with("\r\n"), "{line:?}");
                count += 1;
            }
        }
        assert_eq!(count, taken.len(), "the common lines and no other");
    }

    /// A magnetometer-only file, and scales: the rows the general path gives.
    #[test]
    fn takes_magnetometer_only_and_scaled_lines_alike() {
        let options = ReadOptions {
            require_mag: true,
            mag_scale: Some(0.15),
            ..ReadOptions::default()
        };
        let mag = layout("mx,my,mz", &options);
        let plan = Plan::new(&mag, b',').unwrap();
        let data = b"-52,-75,237\n";
        let (row, _, _, _) = plan.row(data, &mag, 2).unwrap();
        let expected = general(&mag, data).unwrap();
        // NaN accelerometer readings: compared as bits.
        assert_eq!(format!("{row:?}"), format!("{expected:?}"));
        assert_eq!(row.mag, Some([-52.0 * 0.15, -75.0 * 0.15, 237.0 * 0.15]));
        // A scale that overflows a reading is the general path's refusal.
        let huge = ReadOptions {
            accel_scale: Some(1e308),
            ..ReadOptions::default()
        };
        let accel = layout("ax,ay,az", &huge);
        let plan = Plan::new(&accel, b',').unwrap();
        assert!(plan.row(b"1,2,3\n", &accel, 2).is_none());
        assert!(general(&accel, b"1,2,3\n")
            .unwrap_err()
            .contains("not finite"));
        // Files split by spaces keep the general path's blank rules.
        assert!(Plan::new(&accel, b' ').is_none());
    }
}
