//! Fixtures shared by the binary's reliability tests: a temporary folder and a run of the CLI.
// Not every part is used by the tests that are built.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

/// The CLI binary under test.
pub const BIN: &str = env!("CARGO_BIN_EXE_ecompass-cli");

/// A temporary folder, removed on drop.
pub struct Tmp(pub PathBuf);

impl Tmp {
    pub fn new(name: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("ecompass-test-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Tmp(dir)
    }

    pub fn path(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }

    pub fn write(&self, name: &str, bytes: impl AsRef<[u8]>) -> PathBuf {
        let path = self.path(name);
        std::fs::write(&path, bytes).unwrap();
        path
    }

    /// The names in the folder, sorted.
    pub fn names(&self) -> Vec<String> {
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
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

#[derive(Debug)]
pub struct Outcome {
    pub code: Option<i32>,
    pub stdout: String,
    pub stderr: String,
}

pub fn outcome(out: std::process::Output) -> Outcome {
    Outcome {
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

pub fn cli<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> Outcome {
    outcome(Command::new(BIN).args(args).output().unwrap())
}

pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A recording shipped in the repository's `tests/data` (see its README); a missing file fails
/// the test.
pub fn data(path: &str) -> PathBuf {
    let p = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/data")).join(path);
    assert!(
        p.is_file(),
        "{} is missing (the recordings ship in tests/data)",
        p.display()
    );
    p
}

/// The fit settings of a file in body axes with nothing else given.
pub fn plain_settings() -> ecompass_cli::fitting::FitSettings {
    ecompass_cli::fitting::FitSettings {
        axes: (
            ecompass_core::AxisMap::IDENTITY,
            ecompass_core::AxisMap::IDENTITY,
        ),
        accel_given: None,
        field_ut: None,
        sensor: None,
        model: None,
        accept_mismatch: false,
        shots: false,
        auto_axes: false,
    }
}

/// One static shot as a row: the means of its samples' raw accelerometer and magnetometer.
pub fn shot_means(shot: &ecompass_sim::TestPose) -> ([f64; 3], [f64; 3]) {
    let n = shot.samples.len() as f64;
    let mean = |f: fn(&ecompass_sim::Sample) -> [i16; 3]| {
        shot.samples.iter().fold([0.0; 3], |acc, s| {
            let v = f(s);
            [0, 1, 2].map(|i| acc[i] + f64::from(v[i]) / n)
        })
    };
    (mean(|s| s.accel), mean(|s| s.mag))
}
