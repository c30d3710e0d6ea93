//! Ctrl-C (SIGINT), SIGTERM and SIGHUP: no temporary file is left behind.
//!
//! One handler serves every command. Files being written are registered here while they exist
//! ([`TempFile`]); on a signal they are removed and the process exits with code 130. A command
//! that stops gracefully (`calibrate` saves the samples captured so far) asks for a
//! [`stop_flag`]: the first signal then only sets the flag, a second one ends the process as
//! above (for when the first one is not seen, a hung bus).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, OnceLock};

/// Exit code after Ctrl-C or SIGTERM (128 + SIGINT), as shells report an interrupted command.
pub const INTERRUPTED_EXIT_CODE: i32 = 130;

/// Temporary files that exist now, removed on a signal.
fn live_files() -> MutexGuard<'static, Vec<PathBuf>> {
    static FILES: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());
    // A panic while holding the lock leaves the list as it was: still usable.
    FILES
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// The stop flag of a graceful command, when one asked for it.
static STOP: OnceLock<Arc<AtomicBool>> = OnceLock::new();

/// Installs the handler (once; later calls do nothing). Without it (another handler is
/// installed, as in a test harness) signals keep their default action.
pub fn install() {
    static INSTALLED: OnceLock<()> = OnceLock::new();
    INSTALLED.get_or_init(|| {
        let _ = ctrlc::set_handler(on_signal);
    });
}

fn on_signal() {
    if let Some(flag) = STOP.get() {
        if !flag.swap(true, Ordering::SeqCst) {
            return;
        }
    }
    // Held until the process ends, so no new temporary file appears after the clean-up.
    let files = live_files();
    for path in files.iter() {
        let _ = std::fs::remove_file(path);
    }
    std::process::exit(INTERRUPTED_EXIT_CODE);
}

/// The flag the first signal sets instead of ending the process (the handler is installed).
pub fn stop_flag() -> Arc<AtomicBool> {
    install();
    STOP.get_or_init(|| Arc::new(AtomicBool::new(false)))
        .clone()
}

/// A temporary file registered for removal on a signal; dropping it removes the file (if it
/// still exists) and the registration. [`TempFile::keep`] ends the registration once the file
/// was renamed into place.
#[derive(Debug)]
pub struct TempFile {
    path: PathBuf,
    /// Renamed into place: nothing to remove on drop.
    kept: bool,
}

impl TempFile {
    /// Registers `path` and runs `create` under the registry's lock, so a signal either
    /// removes what `create` made or ends the process before it runs.
    pub fn create<T>(
        path: PathBuf,
        create: impl FnOnce(&Path) -> std::io::Result<T>,
    ) -> std::io::Result<(TempFile, T)> {
        let mut files = live_files();
        let made = create(&path)?;
        files.push(path.clone());
        Ok((TempFile { path, kept: false }, made))
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The file was renamed into place: forget it without removing anything.
    pub fn keep(mut self) {
        self.kept = true;
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        if !self.kept {
            let _ = std::fs::remove_file(&self.path);
        }
        unregister(&self.path);
    }
}

fn unregister(path: &Path) {
    let mut files = live_files();
    if let Some(i) = files.iter().position(|p| p == path) {
        files.swap_remove(i);
    }
}
