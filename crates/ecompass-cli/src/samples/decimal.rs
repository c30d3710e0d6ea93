//! Numbers of sample files, parsed without allocating: plain decimals whose value one f64
//! operation gives exactly take a fast path, everything else (long mantissas, large exponents,
//! `inf`, `nan`, text) goes to `str::parse::<f64>`. Both round correctly, so every result, and
//! every refusal, is bit for bit the one of `str::parse::<f64>`.

/// 10^0 ..= 10^22: the powers of ten an f64 holds exactly.
const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// Largest mantissa of the fast path: every integer up to 2^53 is an exact f64.
const MAX_EXACT: u64 = 1 << 53;

/// Most digits of the fast path's mantissa: 19 digits fit in a u64 without overflow.
const MAX_DIGITS: usize = 19;

/// `text` read as `str::parse::<f64>` reads it, `None` where that refuses it (or where `text`
/// is not UTF-8).
pub(super) fn parse(text: &[u8]) -> Option<f64> {
    match plain(text) {
        Some(value) => Some(value),
        None => std::str::from_utf8(text).ok()?.parse().ok(),
    }
}

/// The value of a plain decimal `[+-]digits[.digits][(e|E)[+-]digits]` (at least one mantissa
/// digit, `str::parse`'s grammar for numbers) whose mantissa m has at most 19 digits, m ≤ 2^53,
/// and whose exponent e (after the point's shift) is within ±22: m and 10^|e| are exact f64s, so
/// the one multiplication or division rounds correctly (Clinger's fast path, also the first of
/// `str::parse`). `None` for anything else, left to `str::parse`.
pub(super) fn plain(s: &[u8]) -> Option<f64> {
    plain_prefix(s).and_then(|(value, used)| (used == s.len()).then_some(value))
}

/// [`plain`] of the longest start of `text` that its grammar reads, and that start's length:
/// where a number ends at a separator, the line need not be split first. `None` when that
/// start is no such number (no digit, an `e` without exponent digits, beyond the fast path).
pub(super) fn plain_prefix(text: &[u8]) -> Option<(f64, usize)> {
    let (negative, s) = match text.split_first() {
        Some((b'-', rest)) => (true, rest),
        Some((b'+', rest)) => (false, rest),
        _ => (false, text),
    };
    let sign = text.len() - s.len();
    let len = s.len();
    let mut mantissa: u64 = 0;
    let mut i = 0;
    while i < len {
        let d = s[i].wrapping_sub(b'0');
        if d > 9 {
            break;
        }
        // Wraps only past 19 digits, refused below.
        mantissa = mantissa.wrapping_mul(10).wrapping_add(u64::from(d));
        i += 1;
    }
    let mut digits = i;
    let mut fraction = 0;
    if i < len && s[i] == b'.' {
        i += 1;
        let start = i;
        while i < len {
            let d = s[i].wrapping_sub(b'0');
            if d > 9 {
                break;
            }
            mantissa = mantissa.wrapping_mul(10).wrapping_add(u64::from(d));
            i += 1;
        }
        fraction = i - start;
        digits += fraction;
    }
    if digits == 0 || digits > MAX_DIGITS || mantissa > MAX_EXACT {
        return None;
    }
    let mut exponent: i64 = 0;
    if i < len && s[i] | 0x20 == b'e' {
        i += 1;
        let negative_exponent = match s.get(i) {
            Some(b'-') => {
                i += 1;
                true
            }
            Some(b'+') => {
                i += 1;
                false
            }
            _ => false,
        };
        let start = i;
        while i < len {
            let d = s[i].wrapping_sub(b'0');
            if d > 9 {
                break;
            }
            // Saturates far beyond the fast path's ±22 (which then refuses it).
            if exponent < 100_000 {
                exponent = exponent * 10 + i64::from(d);
            }
            i += 1;
        }
        if i == start {
            return None;
        }
        if negative_exponent {
            exponent = -exponent;
        }
    }
    // `fraction` is at most 19.
    let exponent = exponent - fraction as i64;
    // Exact: at most 2^53.
    let m = mantissa as f64;
    let value = if exponent == 0 {
        m
    } else if exponent > 0 {
        m * *POW10.get(usize::try_from(exponent).ok()?)?
    } else {
        m / *POW10.get(usize::try_from(-exponent).ok()?)?
    };
    Some((if negative { -value } else { value }, sign + i))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small deterministic generator (xorshift64*).
    struct Rng(u64);

    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
        }

        fn below(&mut self, n: u64) -> u64 {
            self.next() % n
        }

        fn digits(&mut self, out: &mut String, n: u64) {
            for _ in 0..n {
                out.push(char::from(b'0' + self.below(10) as u8));
            }
        }
    }

    fn same_as_std(text: &str) -> bool {
        let expected = text.parse::<f64>().ok().map(f64::to_bits);
        let got = parse(text.as_bytes()).map(f64::to_bits);
        assert_eq!(got, expected, "{text:?}");
        // Read as the start of a line, the number ends where the field does.
        let line = format!("{text},7\n");
        let prefix = plain_prefix(line.as_bytes())
            .filter(|(_, used)| *used == text.len())
            .map(|(value, _)| value.to_bits());
        assert_eq!(prefix, plain(text.as_bytes()).map(f64::to_bits), "{text:?}");
        if let Some(fast) = plain(text.as_bytes()) {
            assert_eq!(Some(fast.to_bits()), expected, "fast path, {text:?}");
            true
        } else {
            false
        }
    }

    #[test]
    fn parses_as_str_parse_does_bit_for_bit() {
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        let mut fast = 0;
        let total = 400_000;
        for _ in 0..total {
            let mut s = String::new();
            match rng.below(4) {
                0 => s.push('-'),
                1 if rng.below(4) == 0 => s.push('+'),
                _ => {}
            }
            // Leading zeros, short and long mantissas (up to 40 digits), either side of the
            // point, sometimes no digits at all.
            if rng.below(6) == 0 {
                s.push_str(&"0".repeat(rng.below(5) as usize + 1));
            }
            let long = rng.below(8) == 0;
            let int_digits = rng.below(if long { 30 } else { 8 });
            rng.digits(&mut s, int_digits);
            if rng.below(3) != 0 {
                s.push('.');
                if rng.below(8) == 0 {
                    s.push_str(&"0".repeat(rng.below(25) as usize));
                }
                let frac_digits = rng.below(if long { 30 } else { 12 });
                rng.digits(&mut s, frac_digits);
            }
            if rng.below(4) == 0 {
                s.push(if rng.below(2) == 0 { 'e' } else { 'E' });
                match rng.below(3) {
                    0 => s.push('-'),
                    1 => s.push('+'),
                    _ => {}
                }
                let exp_digits = rng.below(5);
                rng.digits(&mut s, exp_digits);
            }
            // Now and then a stray byte, so refusals are compared too.
            if rng.below(40) == 0 {
                let junk = [" ", "x", ".", "e", "-", "+", "_", "1", ",", "\u{b5}"];
                let at = rng.below(s.len() as u64 + 1) as usize;
                if s.is_char_boundary(at) {
                    s.insert_str(at, junk[rng.below(junk.len() as u64) as usize]);
                }
            }
            if same_as_std(&s) {
                fast += 1;
            }
        }
        // Most of them take the fast path: it is what is tested.
        assert!(fast > total / 3, "{fast} of {total} on the fast path");
    }

    #[test]
    fn edge_cases_match_str_parse() {
        for text in [
            "0",
            "-0",
            "+0",
            "0.0",
            "-0.0",
            ".5",
            "5.",
            "-.5",
            "+.5",
            ".",
            "-",
            "+",
            "",
            "e5",
            "1e",
            "1e+",
            "1e-",
            "1E5",
            "1e22",
            "1e23",
            "1e-22",
            "1e-23",
            "9007199254740992",
            "9007199254740993",
            "-9007199254740992",
            "18446744073709551615",
            "99999999999999999999",
            "1234567890123456789",
            "0.1",
            "0.2",
            "0.3",
            "123.456",
            "-32768",
            "32767",
            "-4096",
            "1.7976931348623157e308",
            "1e309",
            "-1e400",
            "1e-400",
            "0e999999999999",
            "00000000000000000000001",
            "1.000000000000000000001",
            "inf",
            "-inf",
            "+inf",
            "Infinity",
            "-infinity",
            "INF",
            "nan",
            "NaN",
            "-nan",
            "+NaN",
            "1_0",
            "0x10",
            " 1",
            "1 ",
            "1.2.3",
            "--1",
            "+-1",
            "1e1e1",
            "1,5",
            "١",
            "9.80665",
            "4.4e-5",
            "2.2250738585072014e-308",
            "4.9e-324",
        ] {
            same_as_std(text);
        }
    }
}
