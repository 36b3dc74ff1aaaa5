//! Files written to a temporary name in the same directory and renamed into place, so a crash
//! never leaves a half-written file under its final name.

use crate::error::{io_err, Result};
use std::fs::File;
use std::path::{Path, PathBuf};

/// The temporary name beside `path`.
pub(crate) fn tmp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}

/// Creates `path`'s parent directories.
pub(crate) fn ensure_parent(path: &Path) -> Result<()> {
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent).map_err(io_err(parent))?;
    }
    Ok(())
}

/// Writes `path` through `write` on a temporary file, then renames it into place.
pub(crate) fn write_atomic(path: &Path, write: impl FnOnce(File) -> Result<()>) -> Result<()> {
    ensure_parent(path)?;
    let tmp = tmp_path(path);
    let file = File::create(&tmp).map_err(io_err(&tmp))?;
    if let Err(e) = write(file) {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    std::fs::rename(&tmp, path).map_err(io_err(path))
}

/// Writes bytes atomically.
pub(crate) fn write_bytes(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic(path, |mut f| {
        use std::io::Write;
        f.write_all(bytes).map_err(io_err(path))?;
        f.sync_all().map_err(io_err(path))
    })
}

/// Renames a finished temporary file into place.
pub(crate) fn commit(tmp: &Path, path: &Path) -> Result<()> {
    ensure_parent(path)?;
    std::fs::rename(tmp, path).map_err(io_err(path))
}
