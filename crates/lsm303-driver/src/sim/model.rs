//! The register file and conversion logic of the model.

use embedded_hal::i2c::{ErrorKind, ErrorType, NoAcknowledgeSource, Operation};

use super::VectorSource;
use crate::registers::{accel, agr_mag, dlhc_mag, ACCEL_ADDR, AUTO_INCREMENT, MAG_ADDR};
use crate::{Chip, Device};

/// The chip's conversion facts, typed by hand from the datasheets and kept apart from the
/// driver's constants (`AccelSensitivity`, `MagGain`, `decode`): the model plays the chip, so a
/// wrong sensitivity or byte order in the driver shows in every driver + model round trip
/// instead of cancelling out.
///
/// Sources: LSM303AGR datasheet DS12144 (DocID027765), Table 3 "Sensor characteristics"
/// (LA_So, M_So) and §8 (CTRL_REG4_A BLE, CFG_REG_C_M BLE, OFFSET_x_REG_M); LSM303DLHC
/// datasheet DS9393 (DocID018771), Table 3 (LA_So) and Table 75 (GN gains), §7 (register order
/// X, Z, Y of the magnetometer outputs, high byte first).
mod datasheet {
    /// Accelerometer operating mode, from CTRL_REG1_A LPen and CTRL_REG4_A HR.
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub(super) enum Mode {
        /// HR = 1: 12-bit output.
        HighResolution,
        /// Neither bit: 10-bit output.
        Normal,
        /// LPen = 1: 8-bit output.
        LowPower,
    }

    impl Mode {
        /// Bits of the left-justified two's-complement output.
        pub(super) const fn bits(self) -> u32 {
            match self {
                Mode::HighResolution => 12,
                Mode::Normal => 10,
                Mode::LowPower => 8,
            }
        }
    }

    /// LSM303AGR LA_So in µg/LSB (Table 3: mg/digit 0.98, 1.95, 3.9, 11.72 in high-resolution
    /// mode; 3.9, 7.82, 15.63, 46.9 in normal mode; 15.63, 31.26, 62.52, 187.58 in low-power
    /// mode), for full-scale bits FS = 00 ±2 g, 01 ±4 g, 10 ±8 g, 11 ±16 g.
    const fn agr_accel_ug(mode: Mode, fs: u8) -> u32 {
        match (mode, fs & 0b11) {
            (Mode::HighResolution, 0b00) => 980,
            (Mode::HighResolution, 0b01) => 1_950,
            (Mode::HighResolution, 0b10) => 3_900,
            (Mode::HighResolution, _) => 11_720,
            (Mode::Normal, 0b00) => 3_900,
            (Mode::Normal, 0b01) => 7_820,
            (Mode::Normal, 0b10) => 15_630,
            (Mode::Normal, _) => 46_900,
            (Mode::LowPower, 0b00) => 15_630,
            (Mode::LowPower, 0b01) => 31_260,
            (Mode::LowPower, 0b10) => 62_520,
            (Mode::LowPower, _) => 187_580,
        }
    }

    /// LSM303DLHC LA_So at 12 bits (Table 3: 1, 2, 4, 12 mg/LSB at ±2, ±4, ±8, ±16 g); the
    /// 10-bit and 8-bit outputs drop 2 and 4 bits, so their LSB is 4× and 16× as large.
    const fn dlhc_accel_ug(mode: Mode, fs: u8) -> u32 {
        let twelve_bit = match fs & 0b11 {
            0b00 => 1_000,
            0b01 => 2_000,
            0b10 => 4_000,
            _ => 12_000,
        };
        twelve_bit << (12 - mode.bits())
    }

    /// Accelerometer sensitivity in µg/LSB of the AGR (`agr`) or the DLHC in `mode` at
    /// full-scale bits `fs`.
    pub(super) fn accel_ug_per_lsb(agr: bool, mode: Mode, fs: u8) -> f32 {
        let ug = if agr {
            agr_accel_ug(mode, fs)
        } else {
            dlhc_accel_ug(mode, fs)
        };
        ug as f32
    }

    /// LSM303AGR M_So: 1.5 mgauss/LSB = 150 nT/LSB (Table 3).
    pub(super) const AGR_MAG_NT_PER_LSB: f32 = 150.0;

    /// LSM303DLHC magnetometer gain in LSB/gauss (X and Y, Z) for CRB_REG_M GN\[2:0\]
    /// (Table 75): 001 ±1.3 gauss 1100/980, 010 ±1.9 855/760, 011 ±2.5 670/600, 100 ±4.0
    /// 450/400, 101 ±4.7 400/355, 110 ±5.6 330/295, 111 ±8.1 230/205. GN = 000 is not
    /// documented; the model treats it as 001.
    pub(super) const fn dlhc_lsb_per_gauss(gn: u8) -> (u16, u16) {
        match gn & 0b111 {
            0b010 => (855, 760),
            0b011 => (670, 600),
            0b100 => (450, 400),
            0b101 => (400, 355),
            0b110 => (330, 295),
            0b111 => (230, 205),
            _ => (1100, 980),
        }
    }

    /// A 16-bit output word as its two register bytes, lowest address first: little-endian
    /// (low byte first) unless the chip's BLE bit asks for big-endian.
    pub(super) const fn word_bytes(word: u16, big_endian: bool) -> [u8; 2] {
        let (low, high) = ((word & 0xFF) as u8, (word >> 8) as u8);
        if big_endian {
            [high, low]
        } else {
            [low, high]
        }
    }

    /// The AGR's hard-iron offset registers OFFSET_X_REG_L_M..OFFSET_Z_REG_H_M (0x45..0x4A):
    /// three two's-complement words, low byte first.
    pub(super) const fn offset_words(bytes: [u8; 6]) -> [i16; 3] {
        [
            (bytes[0] as u16 | (bytes[1] as u16) << 8) as i16,
            (bytes[2] as u16 | (bytes[3] as u16) << 8) as i16,
            (bytes[4] as u16 | (bytes[5] as u16) << 8) as i16,
        ]
    }
}
use datasheet::Mode;

/// Reference temperature of the model's DLHC sensor (the datasheet documents none).
const DLHC_REFERENCE_C: f32 = 25.0;
/// AGR reference temperature (ST's driver convention).
const AGR_REFERENCE_C: f32 = 25.0;
/// AGR CFG_REG_A_M bit 5: soft reset of the magnetometer configuration.
const SOFT_RST: u8 = 1 << 5;
/// AGR INT_CTRL_REG_M reset value.
const INT_CTRL_REG_M_RESET: u8 = 0xE0;

/// How many conversions each sensor has taken from the source.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SampleCounts {
    /// Accelerometer conversions.
    pub accel: u32,
    /// Magnetometer conversions.
    pub mag: u32,
}

/// Conversion state of one sensor.
#[derive(Debug, Clone, Copy, Default)]
struct Conversion {
    /// A converted sample not yet read out completely (data-ready).
    fresh: bool,
    /// A conversion overwrote a fresh sample.
    overrun: bool,
    /// Output bytes read since the last conversion (bit per byte).
    read_mask: u8,
    /// Not-ready status polls left before the next conversion.
    countdown: u32,
}

/// One I2C device of the package: its registers, pointer and conversion state.
#[derive(Debug, Clone)]
struct Bank {
    regs: [u8; 0x80],
    pointer: u8,
    increment: bool,
    conv: Conversion,
    present: bool,
}

impl Bank {
    fn new() -> Self {
        Self {
            regs: [0; 0x80],
            pointer: 0,
            increment: false,
            conv: Conversion::default(),
            present: true,
        }
    }

    fn get(&self, reg: u8) -> u8 {
        self.regs.get(usize::from(reg)).copied().unwrap_or(0)
    }

    fn set(&mut self, reg: u8, value: u8) {
        if let Some(r) = self.regs.get_mut(usize::from(reg)) {
            *r = value;
        }
    }

    fn set_block(&mut self, first: u8, bytes: &[u8]) {
        for (reg, &b) in (first..).zip(bytes) {
            self.set(reg, b);
        }
    }
}

/// A simulated LSM303AGR or LSM303DLHC on an I2C bus. See the [module docs](super).
#[derive(Debug, Clone)]
pub struct SimulatedLsm303<S> {
    chip: Chip,
    source: S,
    accel: Bank,
    mag: Bank,
    temperature_fresh: bool,
    ready_after_polls: u32,
    faults: u32,
    fault_kind: ErrorKind,
    counts: SampleCounts,
    transactions: u32,
    violations: u32,
    self_test_accel_mg: [f32; 3],
    self_test_mag_nt: [f32; 3],
}

impl<S: VectorSource> SimulatedLsm303<S> {
    /// A simulated LSM303AGR in its power-on state.
    pub fn agr(source: S) -> Self {
        Self::new(Chip::Agr, source)
    }

    /// A simulated LSM303DLHC in its power-on state.
    pub fn dlhc(source: S) -> Self {
        Self::new(Chip::Dlhc, source)
    }

    /// A simulated `chip` in its power-on state.
    pub fn new(chip: Chip, source: S) -> Self {
        let mut sim = Self {
            chip,
            source,
            accel: Bank::new(),
            mag: Bank::new(),
            temperature_fresh: false,
            ready_after_polls: 0,
            faults: 0,
            fault_kind: ErrorKind::Other,
            counts: SampleCounts::default(),
            transactions: 0,
            violations: 0,
            self_test_accel_mg: [500.0, 500.0, 500.0],
            self_test_mag_nt: [20_000.0, 20_000.0, 20_000.0],
        };
        sim.power_on();
        sim
    }

    fn power_on(&mut self) {
        self.accel = Bank::new();
        self.mag = Bank::new();
        // The DLHC has no documented WHO_AM_I_A; it is reported to read 0x33 like the AGR's,
        // which is why detection must not rely on it.
        self.accel.set(accel::WHO_AM_I_A, accel::WHO_AM_I_A_VALUE);
        self.accel.set(accel::CTRL_REG1_A, accel::CTRL_REG1_A_RESET);
        match self.chip {
            Chip::Agr => {
                self.mag.set(agr_mag::WHO_AM_I_M, agr_mag::WHO_AM_I_M_VALUE);
                self.reset_agr_mag_config();
            }
            Chip::Dlhc => {
                self.mag
                    .set_block(dlhc_mag::IRA_REG_M, &dlhc_mag::IDENTIFICATION);
                self.mag.set(dlhc_mag::CRA_REG_M, dlhc_mag::CRA_REG_M_RESET);
                self.mag.set(dlhc_mag::CRB_REG_M, dlhc_mag::CRB_REG_M_RESET);
                self.mag.set(dlhc_mag::MR_REG_M, dlhc_mag::MR_REG_M_RESET);
            }
        }
    }

    fn reset_agr_mag_config(&mut self) {
        self.mag
            .set(agr_mag::CFG_REG_A_M, agr_mag::CFG_REG_A_M_RESET);
        self.mag.set(agr_mag::CFG_REG_B_M, 0);
        self.mag.set(agr_mag::CFG_REG_C_M, 0);
        self.mag.set(agr_mag::CFG_REG_C_M + 1, INT_CTRL_REG_M_RESET);
    }

    /// The simulated chip.
    pub fn chip(&self) -> Chip {
        self.chip
    }

    /// Makes the next `count` transactions fail with `kind` (no register is touched), e.g.
    /// `ErrorKind::NoAcknowledge(..)`, `ErrorKind::ArbitrationLoss` or `ErrorKind::Other`
    /// for a timeout-like failure.
    pub fn fail_next(&mut self, count: u32, kind: ErrorKind) {
        self.faults = count;
        self.fault_kind = kind;
    }

    /// Transactions still to fail.
    pub fn pending_faults(&self) -> u32 {
        self.faults
    }

    /// Connects or disconnects a device: a disconnected one does not acknowledge its address.
    pub fn set_present(&mut self, device: Device, present: bool) {
        self.bank_mut(device).present = present;
    }

    /// Status polls that report "not ready" after each read-out before the next conversion
    /// (default 0).
    pub fn set_ready_after_polls(&mut self, polls: u32) {
        self.ready_after_polls = polls;
        self.accel.conv.countdown = polls;
        self.mag.conv.countdown = polls;
    }

    /// Output change the self-test adds while enabled: accelerometer in mg (negated for
    /// self-test 1), AGR magnetometer in nT.
    pub fn set_self_test_response(&mut self, accel_mg: [f32; 3], mag_nt: [f32; 3]) {
        self.self_test_accel_mg = accel_mg;
        self.self_test_mag_nt = mag_nt;
    }

    /// Lets `periods` output periods pass: every running sensor converts that often (a
    /// single-mode magnetometer once), setting overrun when a sample was still unread.
    pub fn elapse(&mut self, periods: u32) {
        for _ in 0..periods {
            if self.accel_running() {
                self.convert_accel();
            }
            if self.mag_running() {
                self.convert_mag();
            }
        }
    }

    /// Conversions taken from the source so far.
    pub fn samples_consumed(&self) -> SampleCounts {
        self.counts
    }

    /// Transactions seen (including failed ones).
    pub fn transactions(&self) -> u32 {
        self.transactions
    }

    /// Writes to read-only or reserved registers seen (ignored, as a real part would
    /// misbehave on them).
    pub fn protocol_violations(&self) -> u32 {
        self.violations
    }

    /// A register's content, without side effects.
    pub fn register(&self, device: Device, address: u8) -> u8 {
        self.bank(device).get(address & 0x7F)
    }

    /// The source.
    pub fn source_mut(&mut self) -> &mut S {
        &mut self.source
    }

    /// Consumes the model, returning the source.
    pub fn into_source(self) -> S {
        self.source
    }

    fn bank(&self, device: Device) -> &Bank {
        match device {
            Device::Accelerometer => &self.accel,
            Device::Magnetometer => &self.mag,
        }
    }

    fn bank_mut(&mut self, device: Device) -> &mut Bank {
        match device {
            Device::Accelerometer => &mut self.accel,
            Device::Magnetometer => &mut self.mag,
        }
    }

    // ---- bus protocol ----

    fn run(&mut self, address: u8, operations: &mut [Operation<'_>]) -> Result<(), ErrorKind> {
        self.transactions = self.transactions.saturating_add(1);
        if self.faults > 0 {
            self.faults -= 1;
            return Err(self.fault_kind);
        }
        let device = match address {
            ACCEL_ADDR if self.accel.present => Device::Accelerometer,
            MAG_ADDR if self.mag.present => Device::Magnetometer,
            _ => return Err(ErrorKind::NoAcknowledge(NoAcknowledgeSource::Address)),
        };
        for op in operations {
            match op {
                Operation::Write(bytes) => {
                    if let Some((&sub, data)) = bytes.split_first() {
                        self.set_pointer(device, sub);
                        for &b in data {
                            let reg = self.bank(device).pointer;
                            self.write_register(device, reg, b);
                            self.advance(device);
                        }
                    }
                }
                Operation::Read(buf) => {
                    for b in buf.iter_mut() {
                        let reg = self.bank(device).pointer;
                        *b = self.read_register(device, reg);
                        self.advance(device);
                    }
                }
            }
        }
        Ok(())
    }

    fn set_pointer(&mut self, device: Device, sub: u8) {
        let bank = self.bank_mut(device);
        bank.pointer = sub & !AUTO_INCREMENT;
        // Accelerometer: auto-increment only with SUB(7) = 1 (AGR §6.1.1, DLHC §5.1.1).
        // Magnetometers: the address always increments; bit 7 is ignored.
        bank.increment = match device {
            Device::Accelerometer => sub & AUTO_INCREMENT != 0,
            Device::Magnetometer => true,
        };
    }

    fn advance(&mut self, device: Device) {
        let bank = self.bank_mut(device);
        if bank.increment {
            bank.pointer = (bank.pointer + 1) & !AUTO_INCREMENT;
        }
    }

    // ---- register semantics ----

    fn writable(&self, device: Device, reg: u8) -> bool {
        match (self.chip, device) {
            (_, Device::Accelerometer) => matches!(
                (self.chip, reg),
                (Chip::Agr, 0x1F)
                    | (_, 0x20..=0x26)
                    | (_, 0x2E)
                    | (_, 0x30)
                    | (_, 0x32..=0x34)
                    | (_, 0x36..=0x38)
                    | (_, 0x3A..=0x3D)
                    | (Chip::Agr, 0x3E..=0x3F)
            ),
            (Chip::Agr, Device::Magnetometer) => {
                matches!(reg, 0x45..=0x4A | 0x60..=0x63 | 0x65..=0x66)
            }
            (Chip::Dlhc, Device::Magnetometer) => matches!(reg, 0x00..=0x02),
        }
    }

    fn write_register(&mut self, device: Device, reg: u8, value: u8) {
        if !self.writable(device, reg) {
            self.violations = self.violations.saturating_add(1);
            return;
        }
        match (self.chip, device, reg) {
            (Chip::Agr, Device::Magnetometer, agr_mag::CFG_REG_A_M) if value & SOFT_RST != 0 => {
                self.reset_agr_mag_config();
            }
            // BOOT (CTRL_REG5_A bit 7) and REBOOT (CFG_REG_A_M bit 6) clear themselves.
            (_, Device::Accelerometer, 0x24) => self.accel.set(reg, value & 0x7F),
            (Chip::Agr, Device::Magnetometer, agr_mag::CFG_REG_A_M) => {
                self.mag.set(reg, value & !(1 << 6))
            }
            _ => self.bank_mut(device).set(reg, value),
        }
    }

    fn read_register(&mut self, device: Device, reg: u8) -> u8 {
        match (self.chip, device, reg) {
            (_, Device::Accelerometer, accel::STATUS_REG_A) => {
                if self.accel_running() {
                    self.poll(Device::Accelerometer);
                }
                status_bits(self.accel.conv)
            }
            (_, Device::Accelerometer, 0x28..=0x2D) => {
                self.read_output(Device::Accelerometer, reg - accel::OUT_X_L_A)
            }
            (Chip::Agr, Device::Accelerometer, accel::STATUS_REG_AUX_A) => {
                if self.temperature_fresh {
                    1 << 2
                } else {
                    0
                }
            }
            (Chip::Agr, Device::Accelerometer, 0x0D) => {
                self.temperature_fresh = false;
                self.accel.get(reg)
            }
            (Chip::Agr, Device::Magnetometer, agr_mag::STATUS_REG_M) => {
                if self.mag_running() {
                    self.poll(Device::Magnetometer);
                }
                status_bits(self.mag.conv)
            }
            (Chip::Agr, Device::Magnetometer, 0x68..=0x6D) => {
                self.read_output(Device::Magnetometer, reg - agr_mag::OUTX_L_REG_M)
            }
            (Chip::Dlhc, Device::Magnetometer, dlhc_mag::SR_REG_M) => {
                if self.mag_running() {
                    self.poll(Device::Magnetometer);
                }
                let c = self.mag.conv;
                let lock = if c.read_mask != 0 { 1 << 1 } else { 0 };
                lock | if c.fresh { dlhc_mag::DRDY } else { 0 }
            }
            (Chip::Dlhc, Device::Magnetometer, 0x03..=0x08) => {
                self.read_output(Device::Magnetometer, reg - dlhc_mag::OUT_X_H_M)
            }
            _ => self.bank(device).get(reg),
        }
    }

    /// A status poll: converts when the sample was read out and the countdown has run out.
    fn poll(&mut self, device: Device) {
        let conv = self.bank(device).conv;
        if conv.fresh {
            return;
        }
        if conv.countdown == 0 {
            self.convert(device);
        } else {
            self.bank_mut(device).conv.countdown -= 1;
        }
    }

    /// Reads output byte `index` (0..6) of a sensor, converting first if nothing is pending.
    fn read_output(&mut self, device: Device, index: u8) -> u8 {
        let running = match device {
            Device::Accelerometer => self.accel_running(),
            Device::Magnetometer => self.mag_running(),
        };
        if running && !self.bank(device).conv.fresh && self.bank(device).conv.read_mask == 0 {
            self.convert(device);
        }
        let first = match (self.chip, device) {
            (_, Device::Accelerometer) => accel::OUT_X_L_A,
            (Chip::Agr, Device::Magnetometer) => agr_mag::OUTX_L_REG_M,
            (Chip::Dlhc, Device::Magnetometer) => dlhc_mag::OUT_X_H_M,
        };
        let ready_after = self.ready_after_polls;
        let bank = self.bank_mut(device);
        let value = bank.get(first + index);
        bank.conv.read_mask |= 1 << index;
        if bank.conv.read_mask == 0b11_1111 {
            // All six bytes read: data-ready and overrun clear.
            bank.conv = Conversion {
                countdown: ready_after,
                ..Conversion::default()
            };
        }
        value
    }

    // ---- conversions ----

    fn accel_running(&self) -> bool {
        self.accel.get(accel::CTRL_REG1_A) >> accel::ODR_SHIFT != 0
    }

    fn mag_running(&self) -> bool {
        let md = match self.chip {
            Chip::Agr => self.mag.get(agr_mag::CFG_REG_A_M),
            Chip::Dlhc => self.mag.get(dlhc_mag::MR_REG_M),
        } & 0b11;
        md == 0b00 || md == 0b01
    }

    fn convert(&mut self, device: Device) {
        match device {
            Device::Accelerometer => self.convert_accel(),
            Device::Magnetometer => self.convert_mag(),
        }
    }

    fn accel_mode(&self) -> Mode {
        if self.accel.get(accel::CTRL_REG1_A) & accel::LPEN != 0 {
            Mode::LowPower
        } else if self.accel.get(accel::CTRL_REG4_A) & accel::HR != 0 {
            Mode::HighResolution
        } else {
            Mode::Normal
        }
    }

    fn convert_accel(&mut self) {
        let ctrl4 = self.accel.get(accel::CTRL_REG4_A);
        let mode = self.accel_mode();
        let fs = (ctrl4 >> accel::FS_SHIFT) & 0b11;
        let mut mg = self.source.accel_mg();
        let st = (ctrl4 >> 1) & 0b11;
        if matches!(self.chip, Chip::Agr) && (st == 0b01 || st == 0b10) {
            let sign = if st == 0b01 { 1.0 } else { -1.0 };
            for (v, d) in mg.iter_mut().zip(self.self_test_accel_mg) {
                *v += sign * d;
            }
        }
        let ug = datasheet::accel_ug_per_lsb(matches!(self.chip, Chip::Agr), mode, fs);
        let bits = mode.bits();
        let (lo, hi) = (-(1i32 << (bits - 1)), (1i32 << (bits - 1)) - 1);
        // CTRL_REG4_A bit 6: BLE.
        let big_endian = ctrl4 & (1 << 6) != 0;
        let mut out = [0u8; 6];
        for (pair, v) in out.chunks_exact_mut(2).zip(mg) {
            let counts = round_clamp(v * 1000.0 / ug, lo, hi);
            // Left-justified in the 16-bit word.
            let word = ((counts as i16) as u16) << (16 - bits);
            pair.copy_from_slice(&datasheet::word_bytes(word, big_endian));
        }
        self.accel.set_block(accel::OUT_X_L_A, &out);
        finish_conversion(&mut self.accel.conv);
        self.counts.accel = self.counts.accel.saturating_add(1);

        if matches!(self.chip, Chip::Agr)
            && self.accel.get(accel::TEMP_CFG_REG_A) & accel::TEMP_EN == accel::TEMP_EN
        {
            let t = self.source.temperature_c();
            let word = round_clamp((t - AGR_REFERENCE_C) * 256.0, -32768, 32767) as i16;
            // 8-bit resolution in low-power mode, 10-bit otherwise.
            let mask: u16 = if mode == Mode::LowPower {
                0xFF00
            } else {
                0xFFC0
            };
            let word = (word as u16) & mask;
            self.accel
                .set_block(accel::OUT_TEMP_L_A, &word.to_le_bytes());
            self.temperature_fresh = true;
        }
    }

    fn convert_mag(&mut self) {
        let nt = self.source.mag_nt();
        match self.chip {
            Chip::Agr => self.convert_agr_mag(nt),
            Chip::Dlhc => self.convert_dlhc_mag(nt),
        }
        finish_conversion(&mut self.mag.conv);
        self.counts.mag = self.counts.mag.saturating_add(1);
        // Single mode: one conversion, then idle (MD = 11).
        let mode_reg = match self.chip {
            Chip::Agr => agr_mag::CFG_REG_A_M,
            Chip::Dlhc => dlhc_mag::MR_REG_M,
        };
        let md = self.mag.get(mode_reg);
        if md & 0b11 == 0b01 {
            self.mag.set(mode_reg, md | 0b11);
        }
    }

    fn convert_agr_mag(&mut self, mut nt: [f32; 3]) {
        let cfg_c = self.mag.get(agr_mag::CFG_REG_C_M);
        if cfg_c & agr_mag::SELF_TEST != 0 {
            for (v, d) in nt.iter_mut().zip(self.self_test_mag_nt) {
                *v += d;
            }
        }
        let mut offsets = [0u8; 6];
        for (i, o) in (agr_mag::OFFSET_X_REG_L_M..).zip(offsets.iter_mut()) {
            *o = self.mag.get(i);
        }
        let offsets = datasheet::offset_words(offsets);
        // CFG_REG_C_M bit 3: BLE.
        let big_endian = cfg_c & (1 << 3) != 0;
        let mut out = [0u8; 6];
        for ((pair, v), off) in out.chunks_exact_mut(2).zip(nt).zip(offsets) {
            // The hard-iron offset is subtracted (AGR §8, OFFSET_x_REG_M).
            let counts =
                round_clamp(v / datasheet::AGR_MAG_NT_PER_LSB, -32768, 32767) - i32::from(off);
            let word = counts.clamp(-32768, 32767) as i16;
            pair.copy_from_slice(&datasheet::word_bytes(word as u16, big_endian));
        }
        self.mag.set_block(agr_mag::OUTX_L_REG_M, &out);
    }

    fn convert_dlhc_mag(&mut self, nt: [f32; 3]) {
        let (xy, z) =
            datasheet::dlhc_lsb_per_gauss(self.mag.get(dlhc_mag::CRB_REG_M) >> dlhc_mag::GN_SHIFT);
        let [x, y, zf] = nt;
        let encode = |v: f32, lsb_per_gauss: u16| -> i16 {
            let counts = round_clamp(v * f32::from(lsb_per_gauss) / 100_000.0, -100_000, 100_000);
            if (-2048..=2047).contains(&counts) {
                counts as i16
            } else {
                dlhc_mag::OVERFLOW
            }
        };
        let (x, y, zc) = (encode(x, xy), encode(y, xy), encode(zf, z));
        // High byte first, in the order X, Z, Y (DLHC §7: OUT_X_H_M 0x03 .. OUT_Y_L_M 0x08).
        let [xh, xl] = datasheet::word_bytes(x as u16, true);
        let [zh, zl] = datasheet::word_bytes(zc as u16, true);
        let [yh, yl] = datasheet::word_bytes(y as u16, true);
        self.mag
            .set_block(dlhc_mag::OUT_X_H_M, &[xh, xl, zh, zl, yh, yl]);

        if self.mag.get(dlhc_mag::CRA_REG_M) & dlhc_mag::TEMP_EN != 0 {
            let t = self.source.temperature_c();
            let counts = round_clamp((t - DLHC_REFERENCE_C) * 8.0, -2048, 2047) as i16;
            let [h, l] = ((counts as u16) << 4).to_be_bytes();
            self.mag.set(dlhc_mag::TEMP_OUT_H_M, h);
            self.mag.set(dlhc_mag::TEMP_OUT_L_M, l);
        }
    }
}

fn finish_conversion(conv: &mut Conversion) {
    if conv.fresh {
        conv.overrun = true;
    }
    conv.fresh = true;
    conv.read_mask = 0;
}

fn status_bits(conv: Conversion) -> u8 {
    let da = if conv.fresh { 0x0F } else { 0 };
    let or = if conv.overrun { 0xF0 } else { 0 };
    da | or
}

/// Rounds half away from zero and clamps to `[lo, hi]` (NaN gives 0).
fn round_clamp(x: f32, lo: i32, hi: i32) -> i32 {
    let r = if x >= 0.0 { x + 0.5 } else { x - 0.5 };
    (r as i32).clamp(lo, hi)
}

impl<S> ErrorType for SimulatedLsm303<S> {
    type Error = ErrorKind;
}

impl<S: VectorSource> embedded_hal::i2c::I2c for SimulatedLsm303<S> {
    fn transaction(
        &mut self,
        address: u8,
        operations: &mut [Operation<'_>],
    ) -> Result<(), Self::Error> {
        self.run(address, operations)
    }
}

#[cfg(feature = "async")]
impl<S: VectorSource> embedded_hal_async::i2c::I2c for SimulatedLsm303<S> {
    async fn transaction(
        &mut self,
        address: u8,
        operations: &mut [Operation<'_>],
    ) -> Result<(), Self::Error> {
        self.run(address, operations)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounding_is_half_away_from_zero() {
        assert_eq!(round_clamp(1.5, -10, 10), 2);
        assert_eq!(round_clamp(-1.5, -10, 10), -2);
        assert_eq!(round_clamp(1.49, -10, 10), 1);
        assert_eq!(round_clamp(1e9, -10, 10), 10);
        assert_eq!(round_clamp(f32::NAN, -10, 10), 0);
    }

    /// The driver's sensitivities agree with the model's datasheet tables (typed separately),
    /// so the round trips through the model check the driver against the datasheet.
    #[test]
    fn the_drivers_constants_match_the_models_datasheet_tables() {
        use crate::{AccelMode, AccelScale, AccelSensitivity, MagGain};
        let modes = [
            (AccelMode::HighResolution, Mode::HighResolution),
            (AccelMode::Normal, Mode::Normal),
            (AccelMode::LowPower, Mode::LowPower),
        ];
        let scales = [
            AccelScale::G2,
            AccelScale::G4,
            AccelScale::G8,
            AccelScale::G16,
        ];
        for chip in [Chip::Agr, Chip::Dlhc] {
            for (driver_mode, mode) in modes {
                for (fs, scale) in (0u8..).zip(scales) {
                    let driver = AccelSensitivity::of(chip, driver_mode, scale).micro_g_per_lsb();
                    let model = datasheet::accel_ug_per_lsb(chip == Chip::Agr, mode, fs);
                    assert_eq!(driver as f32, model, "{chip:?} {mode:?} FS {fs}");
                }
                assert_eq!(u32::from(driver_mode.bits()), mode.bits());
            }
        }
        // Spot values typed from the tables, not derived: AGR LP ±16 g, DLHC LP ±16 g.
        assert_eq!(
            datasheet::accel_ug_per_lsb(true, Mode::LowPower, 3),
            187_580.0
        );
        assert_eq!(
            datasheet::accel_ug_per_lsb(false, Mode::LowPower, 3),
            192_000.0
        );
        let gains = [
            (0b001, MagGain::Gauss1_3),
            (0b010, MagGain::Gauss1_9),
            (0b011, MagGain::Gauss2_5),
            (0b100, MagGain::Gauss4_0),
            (0b101, MagGain::Gauss4_7),
            (0b110, MagGain::Gauss5_6),
            (0b111, MagGain::Gauss8_1),
        ];
        for (gn, gain) in gains {
            assert_eq!(
                datasheet::dlhc_lsb_per_gauss(gn),
                gain.lsb_per_gauss(),
                "GN {gn:03b}"
            );
        }
        assert_eq!(
            crate::decode::le_words([0x34, 0x12, 0xFF, 0xFF, 0x00, 0x80]),
            datasheet::offset_words([0x34, 0x12, 0xFF, 0xFF, 0x00, 0x80])
        );
        assert_eq!(
            datasheet::offset_words([0x34, 0x12, 0xFF, 0xFF, 0x00, 0x80]),
            [0x1234, -1, i16::MIN]
        );
        assert_eq!(datasheet::word_bytes(0x1234, false), [0x34, 0x12]);
        assert_eq!(datasheet::word_bytes(0x1234, true), [0x12, 0x34]);
    }
}
