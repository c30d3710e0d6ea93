//! Decoding of output registers into counts (pure functions, shared by both APIs).

use crate::config::AccelMode;
use crate::registers::dlhc_mag::OVERFLOW;

/// Accelerometer OUT_X_L_A..OUT_Z_H_A (little-endian, left-justified) to right-justified counts.
pub(crate) fn accel(bytes: [u8; 6], mode: AccelMode) -> [i16; 3] {
    let [xl, xh, yl, yh, zl, zh] = bytes;
    let shift = mode.shift();
    [
        i16::from_le_bytes([xl, xh]) >> shift,
        i16::from_le_bytes([yl, yh]) >> shift,
        i16::from_le_bytes([zl, zh]) >> shift,
    ]
}

/// LSM303AGR OUTX_L_REG_M..OUTZ_H_REG_M (little-endian X, Y, Z) to counts.
pub(crate) fn agr_mag(bytes: [u8; 6]) -> [i16; 3] {
    let [xl, xh, yl, yh, zl, zh] = bytes;
    [
        i16::from_le_bytes([xl, xh]),
        i16::from_le_bytes([yl, yh]),
        i16::from_le_bytes([zl, zh]),
    ]
}

/// LSM303DLHC OUT_X_H_M..OUT_Y_L_M (big-endian X, Z, Y) to X, Y, Z counts, or `None` when an
/// axis reports overflow (−4096).
pub(crate) fn dlhc_mag(bytes: [u8; 6]) -> Option<[i16; 3]> {
    let [xh, xl, zh, zl, yh, yl] = bytes;
    let xyz = [
        i16::from_be_bytes([xh, xl]),
        i16::from_be_bytes([yh, yl]),
        i16::from_be_bytes([zh, zl]),
    ];
    if xyz.contains(&OVERFLOW) {
        None
    } else {
        Some(xyz)
    }
}

/// Little-endian 16-bit words (AGR hard-iron offsets).
pub(crate) fn le_words(bytes: [u8; 6]) -> [i16; 3] {
    agr_mag(bytes)
}

/// Three 16-bit words as little-endian bytes.
pub(crate) fn le_bytes(words: [i16; 3]) -> [u8; 6] {
    let [x, y, z] = words;
    let [xl, xh] = x.to_le_bytes();
    let [yl, yh] = y.to_le_bytes();
    let [zl, zh] = z.to_le_bytes();
    [xl, xh, yl, yh, zl, zh]
}

/// DLHC TEMP_OUT_H_M, TEMP_OUT_L_M (12 bits, left-justified in 16) to right-justified counts.
pub(crate) fn dlhc_temperature(high: u8, low: u8) -> i16 {
    i16::from_be_bytes([high, low]) >> 4
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accel_shifts_arithmetically() {
        // -1 count in high resolution is 0xFFF0.
        assert_eq!(
            accel(
                [0xF0, 0xFF, 0x10, 0x00, 0x00, 0x80],
                AccelMode::HighResolution
            ),
            [-1, 1, -2048]
        );
        assert_eq!(
            accel([0x00, 0x7F, 0x00, 0x80, 0x00, 0x01], AccelMode::LowPower),
            [127, -128, 1]
        );
    }

    #[test]
    fn dlhc_mag_reorders_and_flags_overflow() {
        assert_eq!(
            dlhc_mag([0x00, 0x01, 0xFF, 0xFE, 0x00, 0x03]),
            Some([1, 3, -2])
        );
        assert_eq!(dlhc_mag([0xF0, 0x00, 0, 0, 0, 0]), None);
    }

    #[test]
    fn words_round_trip() {
        let w = [-32768, 1, 32767];
        assert_eq!(le_words(le_bytes(w)), w);
    }

    #[test]
    fn dlhc_temperature_sign_extends() {
        assert_eq!(dlhc_temperature(0xFF, 0xF0), -1);
        assert_eq!(dlhc_temperature(0x01, 0x00), 16);
    }
}
