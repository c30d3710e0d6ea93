//! What a Raspberry Pi user meets before the first sample of `calibrate`, `record` or
//! `heading --bus`: no bus, no permission, a path that is not an I2C bus (through the binary),
//! nothing answering at 0x19 or 0x1e, another chip answering (the real driver on a mock
//! bus). Each is a clear message with the fix, a non-zero exit, and every existing output file
//! left byte-identical with no temporary file beside it. The rows of docs/RELIABILITY.md,
//! "Linux I2C bus", quote these messages.

use ecompass_cli::capture::DriverSource;
use ecompass_cli::error::CliError;
use embedded_hal::i2c::{ErrorKind, NoAcknowledgeSource};
use embedded_hal_mock::eh1::i2c::{Mock, Transaction as T};
use lsm303_driver::sim::NoDelay;
use lsm303_driver::Chip;

const ACCEL: u8 = 0x19;
const MAG: u8 = 0x1E;
/// What Linux reports for an address nobody acknowledges (`ENXIO`, via linux-embedded-hal).
const NACK: ErrorKind = ErrorKind::NoAcknowledge(NoAcknowledgeSource::Address);

/// Register values of the datasheets (LSM303AGR §8: WHO_AM_I_A 0x0F = 0x33, WHO_AM_I_M
/// 0x4F = 0x40; LSM303DLHC: IRA/IRB/IRC_REG_M 0x0A..0x0C = 0x48 0x34 0x33).
const WHO_AM_I_A: u8 = 0x0F;
const WHO_AM_I_M: u8 = 0x4F;
const AGR_WHO_AM_I_M: u8 = 0x40;
const IRA_REG_M: u8 = 0x0A;

/// `DriverSource::open` on a mock bus playing `transactions` exactly (all of them consumed);
/// the error it gives.
fn open_fails(transactions: &[T], chip: Option<Chip>) -> CliError {
    let mock = Mock::new(transactions);
    let mut check = mock.clone();
    let result = DriverSource::open(mock, NoDelay, chip, "/dev/i2c-1", 0);
    check.done();
    match result {
        Ok(_) => panic!("the mock bus was opened"),
        Err(e) => e,
    }
}

fn hint(e: &CliError) -> &str {
    e.hint.as_deref().unwrap_or("")
}

#[test]
fn nothing_at_0x19_names_the_address_and_i2cdetect() {
    // The magnetometer answers as an LSM303AGR's; the accelerometer is silent.
    for chip in [None, Some(Chip::Agr)] {
        let e = open_fails(
            &[
                T::write_read(MAG, vec![WHO_AM_I_M], vec![AGR_WHO_AM_I_M]),
                T::write_read(ACCEL, vec![WHO_AM_I_A], vec![0]).with_error(NACK),
            ],
            chip,
        );
        assert_eq!(
            e.message,
            "nothing answers at 0x19 on /dev/i2c-1: no LSM303 accelerometer"
        );
        assert_eq!(
            hint(&e),
            "check the wiring (SDA, SCL, 3.3 V, GND), the power and --bus; \
             `i2cdetect -y 1` should show 19 and 1e"
        );
    }
}

#[test]
fn nothing_at_0x1e_names_the_magnetometer() {
    // Nothing wired, or only an unrelated device at 0x19: the magnetometer is probed first.
    let e = open_fails(
        &[
            T::write_read(MAG, vec![WHO_AM_I_M], vec![0]).with_error(NACK),
            T::write_read(MAG, vec![IRA_REG_M], vec![0; 3]).with_error(NACK),
        ],
        None,
    );
    assert_eq!(
        e.message,
        "nothing answers at 0x1e on /dev/i2c-1: no LSM303 magnetometer"
    );
    assert!(
        hint(&e).ends_with("`i2cdetect -y 1` should show 19 and 1e"),
        "{e}"
    );
}

#[test]
fn the_simulated_chip_without_a_device_is_not_found() {
    // The same through the register-level chip model with one device absent.
    use lsm303_driver::sim::{Constant, SimulatedLsm303};
    use lsm303_driver::Device;
    let source = Constant {
        accel_mg: [0.0, 0.0, 1000.0],
        mag_nt: [20_000.0, 0.0, -40_000.0],
        temperature_c: 25.0,
    };
    for (chip, device, shown) in [
        (Chip::Dlhc, Device::Accelerometer, "0x19"),
        (Chip::Agr, Device::Magnetometer, "0x1e"),
    ] {
        let mut sim = SimulatedLsm303::new(chip, source);
        sim.set_present(device, false);
        let e = DriverSource::open(sim, NoDelay, None, "/dev/i2c-3", 0).unwrap_err();
        assert!(
            e.message
                .starts_with(&format!("nothing answers at {shown} on /dev/i2c-3")),
            "{e}"
        );
        assert!(hint(&e).contains("`i2cdetect -y 3` should show"), "{e}");
    }
}

#[test]
fn another_chip_at_0x19_is_named_with_its_who_am_i() {
    // A magnetometer answering as an LSM303AGR's at 0x1e, and an unrelated accelerometer at
    // 0x19 whose WHO_AM_I reads 0x58.
    for chip in [None, Some(Chip::Agr), Some(Chip::Dlhc)] {
        let e = open_fails(
            &[
                T::write_read(MAG, vec![WHO_AM_I_M], vec![AGR_WHO_AM_I_M]),
                T::write_read(ACCEL, vec![WHO_AM_I_A], vec![0x58]),
            ],
            chip,
        );
        assert_eq!(
            e.message,
            "the chip at 0x19 on /dev/i2c-1 answers WHO_AM_I_A=0x58, \
             which is not an LSM303AGR accelerometer (0x33)"
        );
        assert!(
            hint(&e).starts_with(
                "another device answers at 0x19: this program reads the LSM303AGR and \
                 LSM303DLHC only"
            ),
            "{e}"
        );
        assert!(
            hint(&e).contains("(`i2cdetect -y 1` lists those in use)"),
            "{e}"
        );
    }
}

#[test]
fn another_chip_at_0x1e_is_named_with_its_ids() {
    let e = open_fails(
        &[
            T::write_read(MAG, vec![WHO_AM_I_M], vec![0x3D]),
            T::write_read(MAG, vec![IRA_REG_M], vec![0x10, 0x20, 0x30]),
        ],
        None,
    );
    assert_eq!(
        e.message,
        "the chip at 0x1e on /dev/i2c-1 is neither an LSM303AGR nor an LSM303DLHC magnetometer: \
         WHO_AM_I_M=0x3d (LSM303AGR: 0x40), IRA/IRB/IRC_REG_M=0x10 0x20 0x30 \
         (LSM303DLHC: 0x48 0x34 0x33)"
    );
    assert!(
        hint(&e).starts_with("another device answers at 0x1e"),
        "{e}"
    );
    // --chip does not get past it: the chip is probed before it is compared.
    let e = open_fails(
        &[
            T::write_read(MAG, vec![WHO_AM_I_M], vec![0x3D]),
            T::write_read(MAG, vec![IRA_REG_M], vec![0x10, 0x20, 0x30]),
        ],
        Some(Chip::Dlhc),
    );
    assert!(
        e.message
            .starts_with("the chip at 0x1e on /dev/i2c-1 is neither"),
        "{e}"
    );
}

/// A Raspberry Pi's bus with nothing wired: every transfer fails with `EREMOTEIO`, the errno
/// its I2C drivers (i2c-bcm2835, i2c-designware) give for a NACK.
#[cfg(target_os = "linux")]
mod pi {
    use super::*;
    use ecompass_cli::bus::LinuxBusError;
    use embedded_hal::i2c::{ErrorType, I2c, Operation};
    use linux_embedded_hal::i2cdev::linux::LinuxI2CError;
    use linux_embedded_hal::I2CError;

    const EREMOTEIO: i32 = 121;

    fn eremoteio() -> I2CError {
        I2CError::from(LinuxI2CError::Errno(EREMOTEIO))
    }

    /// The bus as `bus::open` gives it: linux-embedded-hal's errors behind `LinuxBusError`.
    struct NothingWired;
    impl ErrorType for NothingWired {
        type Error = LinuxBusError;
    }
    impl I2c for NothingWired {
        fn transaction(&mut self, _: u8, _: &mut [Operation<'_>]) -> Result<(), LinuxBusError> {
            Err(LinuxBusError(eremoteio()))
        }
    }

    /// The same bus with linux-embedded-hal's errors as they come.
    struct NothingWiredRaw;
    impl ErrorType for NothingWiredRaw {
        type Error = I2CError;
    }
    impl I2c for NothingWiredRaw {
        fn transaction(&mut self, _: u8, _: &mut [Operation<'_>]) -> Result<(), I2CError> {
            Err(eremoteio())
        }
    }

    #[test]
    fn the_pis_nack_is_reported_as_nothing_answering() {
        let e = DriverSource::open(NothingWired, NoDelay, None, "/dev/i2c-1", 0).unwrap_err();
        assert_eq!(
            e.message,
            "nothing answers at 0x1e on /dev/i2c-1: no LSM303 magnetometer"
        );
        // Why the wrapper exists: linux-embedded-hal calls EREMOTEIO `Other`, which the
        // driver can only report as a bus fault.
        let e = DriverSource::open(NothingWiredRaw, NoDelay, None, "/dev/i2c-1", 0).unwrap_err();
        assert!(
            e.message.starts_with("I2C error on /dev/i2c-1: Other"),
            "{e}"
        );
    }
}

/// The binary on a `--bus` that fails to open.
#[cfg(target_os = "linux")]
mod binary {
    use std::path::{Path, PathBuf};
    use std::process::Command;

    const BIN: &str = env!("CARGO_BIN_EXE_ecompass-cli");
    const OLD_CALIBRATION: &[u8] = b"{\"format\": \"an older calibration, kept byte for byte\"}\n";
    const OLD_SAMPLES: &[u8] = b"t,ax,ay,az,mx,my,mz\n0,1,2,3,4,5,6\n";
    const OLD_RECORDING: &[u8] = b"t,ax,ay,az,mx,my,mz\n0,9,9,9,9,9,9\n";

    /// A temporary folder, removed on drop.
    struct Tmp(PathBuf);

    impl Tmp {
        fn new(name: &str) -> Self {
            let dir =
                std::env::temp_dir().join(format!("ecompass-bus-{name}-{}", std::process::id()));
            let _ = std::fs::remove_dir_all(&dir);
            std::fs::create_dir_all(&dir).unwrap();
            Tmp(dir)
        }

        fn path(&self, name: &str) -> PathBuf {
            self.0.join(name)
        }

        fn names(&self) -> Vec<String> {
            let mut names: Vec<String> = std::fs::read_dir(&self.0)
                .unwrap()
                .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect();
            names.sort();
            names
        }
    }

    impl Drop for Tmp {
        fn drop(&mut self) {
            // A mode-000 file inside is removed with the folder (the folder is writable).
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    /// Runs `calibrate`, `record` and `heading` on `bus` with existing output files in `dir`
    /// (and the calibration `heading` reads), and checks each: exit code 1, nothing on stdout
    /// for `heading` (no header row), stderr `error: {message}` with a hint containing
    /// `hint`, every file in `dir` byte-identical and no new file.
    fn refused_everywhere(dir: &Tmp, bus: &Path, message: &str, hint: &str) {
        let calibration = dir.path("calibration.json");
        let samples = dir.path("calibration-samples.csv");
        let recording = dir.path("rotation.csv");
        let heading_cal = dir.path("heading-cal.json");
        let good_cal = std::fs::read(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/calibration.json"),
        )
        .unwrap();
        let files: [(&Path, &[u8]); 4] = [
            (&calibration, OLD_CALIBRATION),
            (&samples, OLD_SAMPLES),
            (&recording, OLD_RECORDING),
            (&heading_cal, &good_cal),
        ];
        for (path, bytes) in files {
            std::fs::write(path, bytes).unwrap();
        }
        let before = dir.names();
        let bus = bus.to_str().unwrap();
        let runs: [Vec<&str>; 3] = [
            vec![
                "calibrate",
                "--bus",
                bus,
                "--plain",
                "-o",
                calibration.to_str().unwrap(),
            ],
            vec![
                "record",
                "--bus",
                bus,
                "--duration",
                "5",
                "-o",
                recording.to_str().unwrap(),
            ],
            vec![
                "heading",
                "-c",
                heading_cal.to_str().unwrap(),
                "--bus",
                bus,
                "--count",
                "3",
            ],
        ];
        for args in runs {
            let out = Command::new(BIN).args(&args).output().unwrap();
            let stderr = String::from_utf8_lossy(&out.stderr);
            let command = args[0];
            assert_eq!(out.status.code(), Some(1), "{command}: {stderr}");
            if command == "heading" {
                assert!(
                    out.stdout.is_empty(),
                    "heading wrote rows: {:?}",
                    out.stdout
                );
            }
            let mut lines = stderr.lines();
            assert_eq!(
                lines.next(),
                Some(format!("error: {message}").as_str()),
                "{command}: {stderr}"
            );
            let hint_line = lines.next().unwrap_or("");
            assert!(
                hint_line.starts_with("  hint: ") && hint_line.contains(hint),
                "{command}: {stderr}"
            );
            assert!(!stderr.contains("panicked"), "{command}: {stderr}");
            for (path, bytes) in files {
                assert_eq!(
                    std::fs::read(path).unwrap(),
                    bytes,
                    "{command} changed {}",
                    path.display()
                );
            }
            assert_eq!(dir.names(), before, "{command} left a file behind");
        }
    }

    #[test]
    fn a_missing_bus_says_how_to_enable_i2c() {
        let dir = Tmp::new("missing");
        // Not /dev/i2c-1: that may exist where the tests run.
        let bus = dir.path("i2c-9");
        refused_everywhere(
            &dir,
            &bus,
            &format!("{} does not exist", bus.display()),
            "`sudo raspi-config` → Interface Options → I2C",
        );
    }

    /// Whether this process may open `path` for reading and writing (root may, whatever the
    /// mode bits say).
    fn may_open(path: &Path) -> bool {
        std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(path)
            .is_ok()
    }

    #[test]
    fn permission_denied_says_to_join_the_i2c_group() {
        use std::os::unix::fs::PermissionsExt;
        let dir = Tmp::new("denied");
        let locked = dir.path("i2c-locked");
        std::fs::write(&locked, b"").unwrap();
        std::fs::set_permissions(&locked, std::fs::Permissions::from_mode(0o000)).unwrap();
        // Root opens a mode-000 file: then a read-only sysctl, which refuses writers even to
        // root (EACCES); else the message is the mapping's (tested in `bus`).
        let sysctl = Path::new("/proc/sys/kernel/version");
        let bus = if !may_open(&locked) {
            locked.clone()
        } else if sysctl.exists() && !may_open(sysctl) {
            // The mode-000 file as root: it opens, and is no I2C bus.
            refused_everywhere(
                &dir,
                &locked,
                &format!("{} is not an I2C bus", locked.display()),
                "/dev/i2c-N",
            );
            sysctl.to_path_buf()
        } else {
            let e = ecompass_cli::bus::open_error(
                Path::new("/dev/i2c-1"),
                &std::io::Error::from_raw_os_error(13),
            );
            assert_eq!(e.message, "permission denied on /dev/i2c-1");
            return;
        };
        refused_everywhere(
            &dir,
            &bus,
            &format!("permission denied on {}", bus.display()),
            "`sudo adduser $USER i2c`",
        );
    }

    #[test]
    fn a_path_that_is_no_i2c_bus_is_named() {
        let dir = Tmp::new("notbus");
        // A regular file opens but refuses the I2C ioctl; it is not written to either.
        let file = dir.path("not-a-bus.txt");
        std::fs::write(&file, b"some text").unwrap();
        refused_everywhere(
            &dir,
            &file,
            &format!("{} is not an I2C bus", file.display()),
            "/dev/i2c-N",
        );
        assert_eq!(std::fs::read(&file).unwrap(), b"some text");
        // A character device that is not an I2C adapter, and a folder.
        for path in [Path::new("/dev/null"), dir.0.as_path()] {
            if path.exists() {
                refused_everywhere(
                    &dir,
                    path,
                    &format!("{} is not an I2C bus", path.display()),
                    "`ls /dev/i2c-*` lists them",
                );
            }
        }
    }
}
