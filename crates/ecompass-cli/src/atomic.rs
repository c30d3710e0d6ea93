//! Output files written atomically: through a temporary file in the same folder, then renamed
//! over the path, so the path holds either the old content or the whole new one; the previous
//! file kept as `NAME.bak` on request; an output that is one of the inputs refused.

use crate::cli_err;
use crate::error::{CliError, CliResult};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Writes bytes to `path` as [`write_atomic_with`] does.
pub fn write_atomic(path: &Path, bytes: &[u8], backup: bool) -> CliResult<()> {
    write_atomic_with(path, backup, |out| out.write_all(bytes))
}

/// Temporary names made by this process so far (several writes to one folder never share one).
static TEMP_SERIAL: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// A temporary name next to `path`: `.NAME.WHAT-PID-N`.
fn temp_name(dir: &Path, name: &std::ffi::OsStr, what: &str) -> PathBuf {
    let n = TEMP_SERIAL.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    dir.join(format!(
        ".{}.{what}-{}-{n}",
        name.to_string_lossy(),
        std::process::id()
    ))
}

/// The hint for a failed write.
fn write_hint(e: &std::io::Error) -> &'static str {
    match e.kind() {
        std::io::ErrorKind::PermissionDenied => "choose a folder you can write to (-o)",
        std::io::ErrorKind::NotFound => "the folder does not exist: create it or choose another",
        _ => "check the free space and the folder",
    }
}

/// Writes what `write` produces to `path` so that the path holds either the old content or the
/// whole new one: through a temporary file in the same folder, synced, then renamed over the
/// path. With `backup`, an existing file is kept as `path.bak`, replaced atomically too (a hard
/// link of the old file under a temporary name renamed onto `path.bak`, never a copy in place),
/// so the backup is always one whole earlier file even with concurrent writers.
///
/// A path that exists and is not a regular file (a device such as `/dev/null`, a FIFO, or a
/// symlink to one) is written in place, never replaced by a regular file; a symlink to a
/// regular file is followed (the link stays, its target is replaced). The temporary files are
/// removed on failure and on Ctrl-C or SIGTERM ([`crate::signals`]).
pub fn write_atomic_with<F>(path: &Path, backup: bool, write: F) -> CliResult<()>
where
    F: FnOnce(&mut dyn Write) -> std::io::Result<()>,
{
    let fail = |what: &str, e: std::io::Error| -> CliError {
        cli_err!(Output, "cannot {what} {}: {e}", path.display()).hint(write_hint(&e))
    };
    let target = match std::fs::metadata(path) {
        Ok(meta) if meta.is_dir() => {
            return Err(
                cli_err!(Output, "cannot write {}: it is a folder", path.display())
                    .hint("give a file name inside it (-o)"),
            )
        }
        Ok(meta) if !meta.is_file() => return write_in_place(path, write),
        Ok(_) if is_symlink(path) => std::fs::canonicalize(path).map_err(|e| fail("write", e))?,
        _ => path.to_path_buf(),
    };
    let dir = match target.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = target
        .file_name()
        .ok_or_else(|| cli_err!(Output, "{} is not a file name", path.display()))?;
    let (tmp, mut out) = crate::signals::TempFile::create(temp_name(&dir, name, "tmp"), |p| {
        std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(p)
    })
    .map_err(|e| fail("write", e))?;
    let mut buffered = std::io::BufWriter::new(&mut out);
    write(&mut buffered)
        .and_then(|()| buffered.flush())
        .map_err(|e| fail("write", e))?;
    drop(buffered);
    out.sync_all().map_err(|e| fail("write", e))?;
    drop(out);
    if backup {
        back_up(&target, &dir, name).map_err(|e| fail("back up", e))?;
    }
    std::fs::rename(tmp.path(), &target).map_err(|e| fail("replace", e))?;
    tmp.keep();
    Ok(())
}

fn is_symlink(path: &Path) -> bool {
    std::fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_symlink())
}

/// Writes to a path that is not a regular file (a device, a FIFO) in place.
fn write_in_place<F>(path: &Path, write: F) -> CliResult<()>
where
    F: FnOnce(&mut dyn Write) -> std::io::Result<()>,
{
    let fail = |e: std::io::Error| {
        cli_err!(Output, "cannot write {}: {e}", path.display()).hint(write_hint(&e))
    };
    let mut out = std::fs::OpenOptions::new()
        .write(true)
        .open(path)
        .map_err(fail)?;
    let mut buffered = std::io::BufWriter::new(&mut out);
    write(&mut buffered)
        .and_then(|()| buffered.flush())
        .map_err(fail)
}

/// Keeps the file at `target` (if any) as `target.bak`: a hard link under a temporary name,
/// renamed onto the backup's name. Where hard links are not possible (some file systems), a
/// copy under the temporary name is renamed instead: still never a copy in place.
fn back_up(target: &Path, dir: &Path, name: &std::ffi::OsStr) -> std::io::Result<()> {
    let mut bak = target.as_os_str().to_owned();
    bak.push(".bak");
    let (tmp, linked) =
        crate::signals::TempFile::create(
            temp_name(dir, name, "bak"),
            |p| match std::fs::hard_link(target, p) {
                Ok(()) => Ok(Ok(())),
                Err(e) => Ok(Err(e)),
            },
        )?;
    match linked {
        Ok(()) => {}
        // Nothing to back up (the first write), or the old file is gone.
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(_) => {
            std::fs::copy(target, tmp.path())?;
            std::fs::File::open(tmp.path())?.sync_all()?;
        }
    }
    std::fs::rename(tmp.path(), PathBuf::from(bak))?;
    // Dropping `tmp` removes the temporary name if it is still there: a rename between two
    // links of one file (another writer just backed up the same old file) does nothing.
    drop(tmp);
    Ok(())
}

/// Refuses an output that is one of the inputs (the same file, by any path): writing it would
/// destroy the input.
pub fn refuse_same_file(output: &Path, inputs: &[&Path]) -> CliResult<()> {
    let Ok(out) = std::fs::metadata(output) else {
        return Ok(());
    };
    if !out.is_file() {
        return Ok(());
    }
    for input in inputs {
        if std::fs::metadata(input).is_ok_and(|m| same_file(&m, &out)) {
            return Err(cli_err!(
                Usage,
                "the output {} is the input {}: writing it would destroy the input",
                output.display(),
                input.display()
            )
            .hint("choose another output name (-o)"));
        }
    }
    Ok(())
}

/// Refuses a samples file that is the calibration output (the same path, or one file by two
/// names): the second write would replace the first.
pub fn refuse_samples_at_output(first: &Path, second: &Path) -> CliResult<()> {
    let absolute = |p: &Path| std::path::absolute(p).ok();
    let same_name = first == second || absolute(first).is_some_and(|a| absolute(second) == Some(a));
    let same_file = match (std::fs::metadata(first), std::fs::metadata(second)) {
        (Ok(a), Ok(b)) => same_file(&a, &b),
        _ => false,
    };
    if same_name || same_file {
        return Err(cli_err!(
            Usage,
            "the samples file {} is the calibration output {}: one would overwrite the other",
            first.display(),
            second.display()
        )
        .hint("give --samples and -o different names"));
    }
    Ok(())
}

#[cfg(unix)]
fn same_file(a: &std::fs::Metadata, b: &std::fs::Metadata) -> bool {
    use std::os::unix::fs::MetadataExt;
    a.dev() == b.dev() && a.ino() == b.ino()
}

#[cfg(not(unix))]
fn same_file(a: &std::fs::Metadata, b: &std::fs::Metadata) -> bool {
    a.len() == b.len() && a.modified().ok() == b.modified().ok()
}
