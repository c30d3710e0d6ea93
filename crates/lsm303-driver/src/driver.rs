//! The driver API, written once ([`lsm303_api!`]) and instantiated for embedded-hal's
//! blocking traits here and for embedded-hal-async's in [`asynch`](crate::asynch).

use embedded_hal::i2c::ErrorKind;

use crate::config::Config;
use crate::shadow::SelfTestBits;
use crate::Chip;

/// Blocking LSM303AGR / LSM303DLHC driver. It owns the I2C bus; [`destroy`](Lsm303::destroy)
/// gives it back (share a bus with `embedded-hal-bus`).
#[derive(Debug)]
pub struct Lsm303<I2C> {
    pub(crate) i2c: I2C,
    pub(crate) chip: Chip,
    pub(crate) config: Config,
    pub(crate) self_test: SelfTestBits,
}

/// Whether a bus error means "nobody acknowledged".
pub(crate) fn is_nack<E: embedded_hal::i2c::Error>(e: &E) -> bool {
    matches!(e.kind(), ErrorKind::NoAcknowledge(_))
}

/// Defines the constructors, accessors and the bus-using methods of a driver type.
///
/// `i2c` and `delay` are the trait bounds, `async`/`await` the tokens put before `fn` and
/// after each bus or delay call (empty for the blocking driver).
macro_rules! lsm303_api {
    (
        ty: $Driver:ident,
        i2c: [$($i2c:tt)*],
        delay: [$($delay:tt)*],
        async: [$($async_kw:tt)*],
        await: [$($aw:tt)*]
    ) => {
        impl<I2C> $Driver<I2C> {
            /// A driver for an LSM303AGR. No bus traffic; call `init` next.
            pub const fn new_agr(i2c: I2C) -> Self {
                Self::new(i2c, $crate::Chip::Agr)
            }

            /// A driver for an LSM303DLHC. No bus traffic; call `init` next.
            pub const fn new_dlhc(i2c: I2C) -> Self {
                Self::new(i2c, $crate::Chip::Dlhc)
            }

            /// A driver for `chip`. No bus traffic; the shadow registers start at the chip's
            /// reset values ([`Config::reset_for`]($crate::Config::reset_for)).
            pub const fn new(i2c: I2C, chip: $crate::Chip) -> Self {
                Self {
                    i2c,
                    chip,
                    config: $crate::Config::reset_for(chip),
                    self_test: $crate::shadow::SelfTestBits { accel: 0, mag: false },
                }
            }

            /// The chip this driver talks to.
            pub const fn chip(&self) -> $crate::Chip {
                self.chip
            }

            /// The shadowed configuration (what the control registers hold).
            pub const fn config(&self) -> &$crate::Config {
                &self.config
            }

            /// Accelerometer sensitivity in the current mode and full scale.
            pub const fn accel_sensitivity(&self) -> $crate::AccelSensitivity {
                $crate::AccelSensitivity::of(self.chip, self.config.accel_mode, self.config.accel_scale)
            }

            /// Accelerometer sensitivity in mg per LSB of right-justified counts.
            pub fn accel_sensitivity_mg_per_lsb(&self) -> f32 {
                self.accel_sensitivity().mg_per_lsb()
            }

            /// Magnetometer sensitivity (per axis; the DLHC's Z differs from X and Y).
            pub const fn mag_sensitivity(&self) -> $crate::MagSensitivity {
                $crate::MagSensitivity::of(self.chip, self.config.mag_gain)
            }

            /// Magnetometer sensitivity in nT per LSB for X, Y, Z.
            pub fn mag_sensitivity_nt_per_lsb(&self) -> [f32; 3] {
                self.mag_sensitivity().nt_per_lsb()
            }

            /// Gives the bus back.
            pub fn destroy(self) -> I2C {
                self.i2c
            }
        }

        impl<I2C, E> $Driver<I2C>
        where
            I2C: $($i2c)*<Error = E>,
            E: embedded_hal::i2c::Error,
        {
            /// Finds out which chip is on the bus and returns a driver for it.
            ///
            /// Reads the LSM303AGR's WHO_AM_I_M (0x4F = 0x40) and then the accelerometer's
            /// WHO_AM_I_A (0x0F = 0x33); otherwise the LSM303DLHC's IRA/IRB/IRC_REG_M
            /// (0x0A..0x0C = "H43") and checks that the accelerometer acknowledges. The
            /// accelerometer ID alone cannot tell the chips apart. Errors:
            /// [`NotFound`]($crate::Error::NotFound) when nothing acknowledges,
            /// [`UnknownDevice`]($crate::Error::UnknownDevice) or
            /// [`UnexpectedId`]($crate::Error::UnexpectedId) when the IDs are wrong. The bus
            /// is lost on error: use [`probe`](Self::probe) to keep it.
            pub $($async_kw)* fn detect(mut i2c: I2C) -> Result<Self, $crate::Error<E>> {
                let chip = Self::probe(&mut i2c) $($aw)* ?;
                Ok(Self::new(i2c, chip))
            }

            /// Identifies the chip on a borrowed bus (see [`detect`](Self::detect)).
            pub $($async_kw)* fn probe(i2c: &mut I2C) -> Result<$crate::Chip, $crate::Error<E>> {
                use $crate::registers::{accel, agr_mag, dlhc_mag, ACCEL_ADDR, MAG_ADDR};
                use $crate::{Device, Error};

                let mut who = [0u8];
                let who_am_i_m = match i2c.write_read(MAG_ADDR, &[agr_mag::WHO_AM_I_M], &mut who) $($aw)* {
                    Ok(()) => Some(who),
                    Err(e) if $crate::driver::is_nack(&e) => None,
                    Err(e) => return Err(Error::Bus(e)),
                };
                if who_am_i_m == Some([agr_mag::WHO_AM_I_M_VALUE]) {
                    let mut id = [0u8];
                    return match i2c.write_read(ACCEL_ADDR, &[accel::WHO_AM_I_A], &mut id) $($aw)* {
                        Ok(()) if id == [accel::WHO_AM_I_A_VALUE] => Ok($crate::Chip::Agr),
                        Ok(()) => {
                            let [found] = id;
                            Err(Error::UnexpectedId {
                                device: Device::Accelerometer,
                                register: accel::WHO_AM_I_A,
                                expected: accel::WHO_AM_I_A_VALUE,
                                found,
                            })
                        }
                        Err(e) if $crate::driver::is_nack(&e) => {
                            Err(Error::NotFound { device: Device::Accelerometer })
                        }
                        Err(e) => Err(Error::Bus(e)),
                    };
                }

                let mut ids = [0u8; 3];
                let identification = match i2c.write_read(MAG_ADDR, &[dlhc_mag::IRA_REG_M], &mut ids) $($aw)* {
                    Ok(()) => Some(ids),
                    Err(e) if $crate::driver::is_nack(&e) => None,
                    Err(e) => return Err(Error::Bus(e)),
                };
                match identification {
                    Some(ids) if ids == dlhc_mag::IDENTIFICATION => {
                        let mut ctrl = [0u8];
                        match i2c.write_read(ACCEL_ADDR, &[accel::CTRL_REG1_A], &mut ctrl) $($aw)* {
                            Ok(()) => Ok($crate::Chip::Dlhc),
                            Err(e) if $crate::driver::is_nack(&e) => {
                                Err(Error::NotFound { device: Device::Accelerometer })
                            }
                            Err(e) => Err(Error::Bus(e)),
                        }
                    }
                    None if who_am_i_m.is_none() => Err(Error::NotFound { device: Device::Magnetometer }),
                    identification => Err(Error::UnknownDevice {
                        who_am_i_m: who_am_i_m.map(|[w]| w),
                        identification,
                    }),
                }
            }

            /// Waits the boot time, checks the chip's identification registers and applies
            /// [`Config::default_for`]($crate::Config::default_for), waiting the datasheet
            /// turn-on time.
            pub $($async_kw)* fn init<D: $($delay)*>(&mut self, delay: &mut D) -> Result<(), $crate::Error<E>> {
                delay.delay_us($crate::config::BOOT_US) $($aw)*;
                self.verify_id() $($aw)* ?;
                self.configure(delay, $crate::Config::default_for(self.chip)) $($aw)*
            }

            /// Checks the identification registers of the chip this driver was made for.
            pub $($async_kw)* fn verify_id(&mut self) -> Result<(), $crate::Error<E>> {
                use $crate::registers::{accel, agr_mag, dlhc_mag};
                use $crate::{Device, Error};
                match self.chip {
                    $crate::Chip::Agr => {
                        let mut id = [0u8];
                        self.read_id(Device::Accelerometer, accel::WHO_AM_I_A, &mut id) $($aw)* ?;
                        if id != [accel::WHO_AM_I_A_VALUE] {
                            let [found] = id;
                            return Err(Error::UnexpectedId {
                                device: Device::Accelerometer,
                                register: accel::WHO_AM_I_A,
                                expected: accel::WHO_AM_I_A_VALUE,
                                found,
                            });
                        }
                        self.read_id(Device::Magnetometer, agr_mag::WHO_AM_I_M, &mut id) $($aw)* ?;
                        if id != [agr_mag::WHO_AM_I_M_VALUE] {
                            let [found] = id;
                            return Err(Error::UnexpectedId {
                                device: Device::Magnetometer,
                                register: agr_mag::WHO_AM_I_M,
                                expected: agr_mag::WHO_AM_I_M_VALUE,
                                found,
                            });
                        }
                    }
                    $crate::Chip::Dlhc => {
                        let mut ids = [0u8; 3];
                        self.read_id(Device::Magnetometer, dlhc_mag::IRA_REG_M, &mut ids) $($aw)* ?;
                        let mut register = dlhc_mag::IRA_REG_M;
                        for (found, expected) in ids.into_iter().zip(dlhc_mag::IDENTIFICATION) {
                            if found != expected {
                                return Err(Error::UnexpectedId {
                                    device: Device::Magnetometer,
                                    register,
                                    expected,
                                    found,
                                });
                            }
                            register += 1;
                        }
                        // The DLHC accelerometer has no documented ID: check it acknowledges.
                        let mut ctrl = [0u8];
                        self.read_id(Device::Accelerometer, accel::CTRL_REG1_A, &mut ctrl) $($aw)* ?;
                    }
                }
                Ok(())
            }

            /// Validates `config` for this chip, writes every shadowed control register and
            /// waits the datasheet settling time of the change.
            pub $($async_kw)* fn configure<D: $($delay)*>(
                &mut self,
                delay: &mut D,
                config: $crate::Config,
            ) -> Result<(), $crate::Error<E>> {
                self.check(&config)?;
                let old = self.config;
                self.commit(config, $crate::shadow::all_regs(self.chip, &old, &config)) $($aw)* ?;
                self.settle(delay, &old) $($aw)*;
                Ok(())
            }

            /// Sets the accelerometer power mode and data rate together (some rates exist in
            /// one mode only), writes CTRL_REG4_A and CTRL_REG1_A and waits the datasheet
            /// mode-change time.
            ///
            /// From low-power to high resolution CTRL_REG1_A is written first (LPen cleared
            /// before HR is set), so the chip never holds LPen = 1 with HR = 1. Power-down
            /// (`AccelOdr::PowerDown`) clears LPen: CTRL_REG1_A reads 0x07 as after reset.
            pub $($async_kw)* fn set_accel_mode_and_odr<D: $($delay)*>(
                &mut self,
                delay: &mut D,
                mode: $crate::AccelMode,
                odr: $crate::AccelOdr,
            ) -> Result<(), $crate::Error<E>> {
                let old = self.config;
                let mut new = old;
                new.accel_mode = mode;
                new.accel_odr = odr;
                self.check(&new)?;
                self.commit(new, &$crate::shadow::accel_mode_regs(&old, &new)) $($aw)* ?;
                self.settle(delay, &old) $($aw)*;
                Ok(())
            }

            /// Sets the accelerometer full scale (CTRL_REG4_A).
            pub $($async_kw)* fn set_accel_scale(&mut self, scale: $crate::AccelScale) -> Result<(), $crate::Error<E>> {
                let mut new = self.config;
                new.accel_scale = scale;
                self.check(&new)?;
                self.commit(new, &[$crate::shadow::Reg::Ctrl4A]) $($aw)*
            }

            /// Turns accelerometer block data update on or off (CTRL_REG4_A BDU). The AGR's
            /// temperature sensor needs it on.
            pub $($async_kw)* fn set_accel_block_data_update(&mut self, on: bool) -> Result<(), $crate::Error<E>> {
                let mut new = self.config;
                new.block_data_update = on;
                self.check(&new)?;
                self.commit(new, &[$crate::shadow::Reg::Ctrl4A]) $($aw)*
            }

            /// Turns the temperature sensor on or off (AGR TEMP_CFG_REG_A; DLHC CRA_REG_M).
            pub $($async_kw)* fn set_temperature_sensor(&mut self, on: bool) -> Result<(), $crate::Error<E>> {
                use $crate::shadow::Reg;
                let mut new = self.config;
                new.temperature = on;
                self.check(&new)?;
                let reg = match self.chip {
                    $crate::Chip::Agr => Reg::TempCfgA,
                    $crate::Chip::Dlhc => Reg::CraM,
                };
                self.commit(new, &[reg]) $($aw)*
            }

            /// Sets the magnetometer data rate (AGR CFG_REG_A_M; DLHC CRA_REG_M). With the
            /// AGR's offset cancellation on, waits one new output period.
            pub $($async_kw)* fn set_mag_odr<D: $($delay)*>(
                &mut self,
                delay: &mut D,
                odr: $crate::MagOdr,
            ) -> Result<(), $crate::Error<E>> {
                use $crate::shadow::Reg;
                let old = self.config;
                let mut new = old;
                new.mag_odr = odr;
                self.check(&new)?;
                let reg = match self.chip {
                    $crate::Chip::Agr => Reg::CfgAM,
                    $crate::Chip::Dlhc => Reg::CraM,
                };
                self.commit(new, &[reg]) $($aw)* ?;
                self.settle(delay, &old) $($aw)*;
                Ok(())
            }

            /// Sets the magnetometer operating mode (AGR: CFG_REG_B_M then CFG_REG_A_M, since
            /// single mode with offset cancellation needs OFF_CANC_ONE_SHOT; DLHC: MR_REG_M)
            /// and waits the AGR's turn-on time when leaving idle.
            pub $($async_kw)* fn set_mag_mode<D: $($delay)*>(
                &mut self,
                delay: &mut D,
                mode: $crate::MagMode,
            ) -> Result<(), $crate::Error<E>> {
                use $crate::shadow::Reg;
                let old = self.config;
                let mut new = old;
                new.mag_mode = mode;
                self.check(&new)?;
                let regs: &[Reg] = match self.chip {
                    $crate::Chip::Agr => &[Reg::CfgBM, Reg::CfgAM],
                    $crate::Chip::Dlhc => &[Reg::MrM],
                };
                self.commit(new, regs) $($aw)* ?;
                self.settle(delay, &old) $($aw)*;
                Ok(())
            }

            /// Sets the LSM303DLHC magnetometer gain (CRB_REG_M).
            pub $($async_kw)* fn set_mag_gain(&mut self, gain: $crate::MagGain) -> Result<(), $crate::Error<E>> {
                self.require($crate::Chip::Dlhc, "a selectable magnetometer gain")?;
                let mut new = self.config;
                new.mag_gain = gain;
                self.commit(new, &[$crate::shadow::Reg::CrbM]) $($aw)*
            }

            /// Turns the LSM303AGR magnetometer temperature compensation on or off
            /// (CFG_REG_A_M COMP_TEMP_EN).
            pub $($async_kw)* fn set_mag_temperature_compensation(&mut self, on: bool) -> Result<(), $crate::Error<E>> {
                self.require($crate::Chip::Agr, "magnetometer temperature compensation")?;
                let mut new = self.config;
                new.mag_temperature_compensation = on;
                self.commit(new, &[$crate::shadow::Reg::CfgAM]) $($aw)*
            }

            /// Turns the LSM303AGR magnetometer offset cancellation on or off (CFG_REG_B_M
            /// OFF_CANC, plus OFF_CANC_ONE_SHOT in single mode).
            pub $($async_kw)* fn set_mag_offset_cancellation(&mut self, on: bool) -> Result<(), $crate::Error<E>> {
                self.require($crate::Chip::Agr, "magnetometer offset cancellation")?;
                let mut new = self.config;
                new.mag_offset_cancellation = on;
                self.commit(new, &[$crate::shadow::Reg::CfgBM]) $($aw)*
            }

            /// Writes the LSM303AGR hard-iron offsets (OFFSET_X_REG_L_M..OFFSET_Z_REG_H_M, in
            /// magnetometer counts); the chip subtracts them from its output.
            pub $($async_kw)* fn set_mag_hard_iron_offset(&mut self, offset: [i16; 3]) -> Result<(), $crate::Error<E>> {
                use $crate::registers::{agr_mag, MAG_ADDR};
                self.require($crate::Chip::Agr, "hard-iron offset registers")?;
                let [a, b, c, d, e, f] = $crate::decode::le_bytes(offset);
                self.i2c
                    .write(MAG_ADDR, &[agr_mag::OFFSET_X_REG_L_M, a, b, c, d, e, f]) $($aw)*
                    .map_err($crate::Error::Bus)
            }

            /// Reads the LSM303AGR hard-iron offsets back.
            pub $($async_kw)* fn read_mag_hard_iron_offset(&mut self) -> Result<[i16; 3], $crate::Error<E>> {
                use $crate::registers::{agr_mag, MAG_ADDR};
                self.require($crate::Chip::Agr, "hard-iron offset registers")?;
                let mut buf = [0u8; 6];
                self.read(MAG_ADDR, agr_mag::OFFSET_X_REG_L_M, &mut buf) $($aw)* ?;
                Ok($crate::decode::le_words(buf))
            }

            /// Accelerometer data status (STATUS_REG_A).
            pub $($async_kw)* fn accel_status(&mut self) -> Result<$crate::DataStatus, $crate::Error<E>> {
                use $crate::registers::{accel, ACCEL_ADDR};
                let mut status = [0u8];
                self.read(ACCEL_ADDR, accel::STATUS_REG_A, &mut status) $($aw)* ?;
                let [s] = status;
                Ok($crate::DataStatus {
                    ready: s & accel::ZYXDA != 0,
                    overrun: s & accel::ZYXOR != 0,
                })
            }

            /// Whether new accelerometer data are available.
            pub $($async_kw)* fn accel_data_ready(&mut self) -> Result<bool, $crate::Error<E>> {
                Ok(self.accel_status() $($aw)* ?.ready)
            }

            /// Magnetometer data status (AGR STATUS_REG_M; DLHC SR_REG_M).
            pub $($async_kw)* fn mag_status(&mut self) -> Result<$crate::DataStatus, $crate::Error<E>> {
                use $crate::registers::{accel, agr_mag, dlhc_mag, MAG_ADDR};
                let mut status = [0u8];
                match self.chip {
                    $crate::Chip::Agr => {
                        self.read(MAG_ADDR, agr_mag::STATUS_REG_M, &mut status) $($aw)* ?;
                        let [s] = status;
                        Ok($crate::DataStatus {
                            ready: s & accel::ZYXDA != 0,
                            overrun: s & accel::ZYXOR != 0,
                        })
                    }
                    $crate::Chip::Dlhc => {
                        self.read(MAG_ADDR, dlhc_mag::SR_REG_M, &mut status) $($aw)* ?;
                        let [s] = status;
                        Ok($crate::DataStatus { ready: s & dlhc_mag::DRDY != 0, overrun: false })
                    }
                }
            }

            /// Whether new magnetometer data are available.
            pub $($async_kw)* fn mag_data_ready(&mut self) -> Result<bool, $crate::Error<E>> {
                Ok(self.mag_status() $($aw)* ?.ready)
            }

            /// Accelerometer counts, right-justified for the current mode, chip axes X, Y, Z
            /// (one 6-byte auto-increment read from OUT_X_L_A).
            pub $($async_kw)* fn read_accel_raw(&mut self) -> Result<[i16; 3], $crate::Error<E>> {
                use $crate::registers::{accel, ACCEL_ADDR, AUTO_INCREMENT};
                let mut buf = [0u8; 6];
                self.read(ACCEL_ADDR, accel::OUT_X_L_A | AUTO_INCREMENT, &mut buf) $($aw)* ?;
                Ok($crate::decode::accel(buf, self.config.accel_mode))
            }

            /// Magnetometer counts, chip axes in X, Y, Z order on both chips. On the DLHC an
            /// axis at −4096 gives [`Error::MagOverflow`]($crate::Error::MagOverflow).
            pub $($async_kw)* fn read_mag_raw(&mut self) -> Result<[i16; 3], $crate::Error<E>> {
                use $crate::registers::{agr_mag, dlhc_mag, MAG_ADDR};
                let mut buf = [0u8; 6];
                match self.chip {
                    $crate::Chip::Agr => {
                        self.read(MAG_ADDR, agr_mag::OUTX_L_REG_M, &mut buf) $($aw)* ?;
                        Ok($crate::decode::agr_mag(buf))
                    }
                    $crate::Chip::Dlhc => {
                        self.read(MAG_ADDR, dlhc_mag::OUT_X_H_M, &mut buf) $($aw)* ?;
                        $crate::decode::dlhc_mag(buf).ok_or($crate::Error::MagOverflow)
                    }
                }
            }

            /// Acceleration in mg, from the datasheet sensitivity of the current setting.
            pub $($async_kw)* fn read_accel_mg(&mut self) -> Result<[f32; 3], $crate::Error<E>> {
                let raw = self.read_accel_raw() $($aw)* ?;
                Ok(self.accel_sensitivity().to_mg(raw))
            }

            /// Magnetic field in nT, from the datasheet sensitivity of the current setting.
            pub $($async_kw)* fn read_mag_nt(&mut self) -> Result<[f32; 3], $crate::Error<E>> {
                let raw = self.read_mag_raw() $($aw)* ?;
                Ok(self.mag_sensitivity().to_nt(raw))
            }

            /// Temperature (AGR OUT_TEMP_L_A/H_A in one auto-increment read; DLHC TEMP_OUT_H_M
            /// and TEMP_OUT_L_M one byte each). Needs the temperature sensor on.
            pub $($async_kw)* fn read_temperature(&mut self) -> Result<$crate::Temperature, $crate::Error<E>> {
                use $crate::registers::{accel, dlhc_mag, ACCEL_ADDR, AUTO_INCREMENT, MAG_ADDR};
                if !self.config.temperature {
                    return Err($crate::Error::InvalidConfig("the temperature sensor is off"));
                }
                match self.chip {
                    $crate::Chip::Agr => {
                        let mut buf = [0u8; 2];
                        self.read(ACCEL_ADDR, accel::OUT_TEMP_L_A | AUTO_INCREMENT, &mut buf) $($aw)* ?;
                        Ok($crate::Temperature::new(self.chip, i16::from_le_bytes(buf)))
                    }
                    $crate::Chip::Dlhc => {
                        let mut high = [0u8];
                        let mut low = [0u8];
                        self.read(MAG_ADDR, dlhc_mag::TEMP_OUT_H_M, &mut high) $($aw)* ?;
                        self.read(MAG_ADDR, dlhc_mag::TEMP_OUT_L_M, &mut low) $($aw)* ?;
                        let ([h], [l]) = (high, low);
                        Ok($crate::Temperature::new(self.chip, $crate::decode::dlhc_temperature(h, l)))
                    }
                }
            }

            /// Reads accelerometer, magnetometer and (when on) temperature. Does not wait for
            /// data-ready: poll [`accel_data_ready`](Self::accel_data_ready) /
            /// [`mag_data_ready`](Self::mag_data_ready) first for fresh data.
            pub $($async_kw)* fn read_sample(&mut self) -> Result<$crate::Sample, $crate::Error<E>> {
                let accel = self.read_accel_raw() $($aw)* ?;
                let mag = self.read_mag_raw() $($aw)* ?;
                let temperature = if self.config.temperature {
                    Some(self.read_temperature() $($aw)* ?)
                } else {
                    None
                };
                Ok($crate::Sample { accel, mag, temperature })
            }

            /// Runs the LSM303AGR accelerometer self-test (see [`selftest`]($crate::selftest))
            /// and restores the configuration. On error the chip may be left in the test
            /// configuration: call [`configure`](Self::configure) again.
            pub $($async_kw)* fn accel_self_test<D: $($delay)*>(
                &mut self,
                delay: &mut D,
            ) -> Result<$crate::SelfTestReport, $crate::Error<E>> {
                use $crate::selftest::{accel_report, ACCEL_SAMPLES, ACCEL_WAIT_US};
                use $crate::shadow::{accel_mode_regs, Reg};
                self.require($crate::Chip::Agr, "a self-test")?;
                let saved = self.config;
                let mut test = saved;
                test.accel_mode = $crate::AccelMode::Normal;
                test.accel_odr = $crate::AccelOdr::Hz100;
                test.accel_scale = $crate::AccelScale::G2;
                test.block_data_update = true;
                self.commit(test, &accel_mode_regs(&saved, &test)) $($aw)* ?;
                delay.delay_us(ACCEL_WAIT_US) $($aw)*;
                let off = self.accel_sum(delay, ACCEL_SAMPLES) $($aw)* ?;
                self.self_test.accel = $crate::registers::accel::ST0;
                self.commit(test, &[Reg::Ctrl4A]) $($aw)* ?;
                delay.delay_us(ACCEL_WAIT_US) $($aw)*;
                let on = self.accel_sum(delay, ACCEL_SAMPLES) $($aw)* ?;
                self.self_test.accel = 0;
                self.commit(saved, &accel_mode_regs(&test, &saved)) $($aw)* ?;
                self.settle(delay, &test) $($aw)*;
                Ok(accel_report(off, on))
            }

            /// Runs the LSM303AGR magnetometer self-test (see [`selftest`]($crate::selftest))
            /// and restores the configuration. On error the chip may be left in the test
            /// configuration: call [`configure`](Self::configure) again.
            pub $($async_kw)* fn mag_self_test<D: $($delay)*>(
                &mut self,
                delay: &mut D,
            ) -> Result<$crate::SelfTestReport, $crate::Error<E>> {
                use $crate::selftest::{mag_report, MAG_SAMPLES, MAG_WAIT_OFF_US, MAG_WAIT_ON_US};
                use $crate::shadow::Reg;
                self.require($crate::Chip::Agr, "a self-test")?;
                let saved = self.config;
                let mut test = saved;
                test.mag_mode = $crate::MagMode::Continuous;
                test.mag_odr = $crate::MagOdr::Hz100;
                test.mag_temperature_compensation = true;
                test.mag_offset_cancellation = true;
                self.commit(test, &[Reg::CfgCM, Reg::CfgBM, Reg::CfgAM]) $($aw)* ?;
                delay.delay_us(MAG_WAIT_OFF_US) $($aw)*;
                let off = self.mag_sum(delay, MAG_SAMPLES) $($aw)* ?;
                self.self_test.mag = true;
                self.commit(test, &[Reg::CfgCM]) $($aw)* ?;
                delay.delay_us(MAG_WAIT_ON_US) $($aw)*;
                let on = self.mag_sum(delay, MAG_SAMPLES) $($aw)* ?;
                self.self_test.mag = false;
                self.commit(saved, &[Reg::CfgCM, Reg::CfgBM, Reg::CfgAM]) $($aw)* ?;
                self.settle(delay, &test) $($aw)*;
                Ok(mag_report(off, on))
            }

            // ---- private helpers ----

            fn check(&self, config: &$crate::Config) -> Result<(), $crate::Error<E>> {
                use $crate::shadow::CheckError;
                config.check(self.chip).map_err(|e| match e {
                    CheckError::Invalid(what) => $crate::Error::InvalidConfig(what),
                    CheckError::Unsupported(what) => $crate::Error::Unsupported { chip: self.chip, what },
                })
            }

            fn require(&self, chip: $crate::Chip, what: &'static str) -> Result<(), $crate::Error<E>> {
                if self.chip == chip {
                    Ok(())
                } else {
                    Err($crate::Error::Unsupported { chip: self.chip, what })
                }
            }

            /// Writes `regs` computed from `new`, updating the shadow after each write.
            $($async_kw)* fn commit(
                &mut self,
                new: $crate::Config,
                regs: &[$crate::shadow::Reg],
            ) -> Result<(), $crate::Error<E>> {
                for &reg in regs {
                    let (address, register, value) = new.reg_value(self.chip, self.self_test, reg);
                    self.i2c.write(address, &[register, value]) $($aw)* .map_err($crate::Error::Bus)?;
                }
                self.config = new;
                Ok(())
            }

            $($async_kw)* fn settle<D: $($delay)*>(&mut self, delay: &mut D, old: &$crate::Config) {
                let us = $crate::shadow::settle_us(self.chip, old, &self.config);
                if us > 0 {
                    delay.delay_us(us) $($aw)*;
                }
            }

            $($async_kw)* fn read(&mut self, address: u8, sub: u8, buf: &mut [u8]) -> Result<(), $crate::Error<E>> {
                self.i2c.write_read(address, &[sub], buf) $($aw)* .map_err($crate::Error::Bus)
            }

            $($async_kw)* fn read_id(
                &mut self,
                device: $crate::Device,
                register: u8,
                buf: &mut [u8],
            ) -> Result<(), $crate::Error<E>> {
                let address = match device {
                    $crate::Device::Accelerometer => $crate::registers::ACCEL_ADDR,
                    $crate::Device::Magnetometer => $crate::registers::MAG_ADDR,
                };
                match self.i2c.write_read(address, &[register], buf) $($aw)* {
                    Ok(()) => Ok(()),
                    Err(e) if $crate::driver::is_nack(&e) => Err($crate::Error::NotFound { device }),
                    Err(e) => Err($crate::Error::Bus(e)),
                }
            }

            /// Polls until `ready` reports new data, `MAX_POLLS` times at most.
            $($async_kw)* fn wait_ready<D: $($delay)*>(
                &mut self,
                delay: &mut D,
                mag: bool,
            ) -> Result<(), $crate::Error<E>> {
                use $crate::selftest::{MAX_POLLS, POLL_INTERVAL_US};
                for _ in 0..MAX_POLLS {
                    let ready = if mag {
                        self.mag_data_ready() $($aw)* ?
                    } else {
                        self.accel_data_ready() $($aw)* ?
                    };
                    if ready {
                        return Ok(());
                    }
                    delay.delay_us(POLL_INTERVAL_US) $($aw)*;
                }
                Err($crate::Error::Timeout)
            }

            /// Discards one sample, then sums `n` fresh accelerometer samples per axis.
            $($async_kw)* fn accel_sum<D: $($delay)*>(&mut self, delay: &mut D, n: i32) -> Result<[i32; 3], $crate::Error<E>> {
                self.wait_ready(delay, false) $($aw)* ?;
                self.read_accel_raw() $($aw)* ?;
                let mut sum = [0i32; 3];
                for _ in 0..n {
                    self.wait_ready(delay, false) $($aw)* ?;
                    let raw = self.read_accel_raw() $($aw)* ?;
                    for (s, r) in sum.iter_mut().zip(raw) {
                        *s += i32::from(r);
                    }
                }
                Ok(sum)
            }

            /// Discards one sample, then sums `n` fresh magnetometer samples per axis.
            $($async_kw)* fn mag_sum<D: $($delay)*>(&mut self, delay: &mut D, n: i32) -> Result<[i32; 3], $crate::Error<E>> {
                self.wait_ready(delay, true) $($aw)* ?;
                self.read_mag_raw() $($aw)* ?;
                let mut sum = [0i32; 3];
                for _ in 0..n {
                    self.wait_ready(delay, true) $($aw)* ?;
                    let raw = self.read_mag_raw() $($aw)* ?;
                    for (s, r) in sum.iter_mut().zip(raw) {
                        *s += i32::from(r);
                    }
                }
                Ok(sum)
            }
        }
    };
}

#[cfg(feature = "async")]
pub(crate) use lsm303_api;

lsm303_api! {
    ty: Lsm303,
    i2c: [embedded_hal::i2c::I2c],
    delay: [embedded_hal::delay::DelayNs],
    async: [],
    await: []
}
