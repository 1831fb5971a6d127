//! Output files: images ([`image`]: PNG, OpenEXR, Radiance HDR, PFM) and meshes ([`ply`], and
//! baked glTF [`glb`]).
//!
//! Every writer goes through [`write_atomic`]: the bytes are written to a fresh temporary file
//! in the destination folder, flushed and synced, and only then renamed over the destination.
//! A write that fails at any point removes its temporary file and leaves whatever was at the
//! destination untouched; a reader never sees a half-written file. Errors are
//! [`Error::Write`] naming the destination path.
//!
//! Cost: one extra rename per file. Limits: the rename is atomic only on file systems where
//! `rename(2)` is (all local POSIX file systems; NTFS through `MoveFileEx`).

pub mod factors;
pub mod glb;
pub mod image;
pub mod npz;
pub mod ply;

pub use self::glb::write_glb;
pub use self::image::{auto_exposure, Display, Image, ImageFormat, Tonemap};
pub use self::ply::{read_ply, write_ply, PlyData, PlyFormat};

use crate::error::{Error, Result};
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Writes `path` atomically: `write` fills a buffered temporary file in the same folder, which
/// is renamed onto `path` only when `write` succeeded and the data reached the disk. On any
/// failure the temporary file is removed, the old `path` (if any) is left as it was, and the
/// error is [`Error::Write`] naming `path`.
pub fn write_atomic<F, E>(path: &Path, write: F) -> Result<()>
where
    F: FnOnce(&mut BufWriter<File>) -> std::result::Result<(), E>,
    E: std::fmt::Display,
{
    let fail = |message: String| Error::Write {
        path: path.to_path_buf(),
        message,
    };
    let (tmp, file) =
        create_temp(path).map_err(|e| fail(format!("cannot create a temporary file: {e}")))?;
    let mut w = BufWriter::new(file);
    let result = write(&mut w)
        .map_err(|e| e.to_string())
        .and_then(|()| w.flush().map_err(|e| e.to_string()))
        .and_then(|()| w.get_ref().sync_all().map_err(|e| e.to_string()));
    drop(w);
    let result = result.and_then(|()| std::fs::rename(&tmp, path).map_err(|e| e.to_string()));
    if let Err(message) = result {
        // Best effort: the temporary may already be gone; the first error is the one to report.
        let _ = std::fs::remove_file(&tmp);
        return Err(fail(message));
    }
    Ok(())
}

/// A new file next to `path`, named `.<name>.<pid>.<n>.tmp`, created exclusively.
fn create_temp(path: &Path) -> std::io::Result<(PathBuf, File)> {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let name = path
        .file_name()
        .ok_or_else(|| std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a file name"))?
        .to_string_lossy()
        .into_owned();
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    loop {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let tmp = dir.join(format!(".{name}.{}.{n}.tmp", std::process::id()));
        match OpenOptions::new().write(true).create_new(true).open(&tmp) {
            Ok(f) => return Ok((tmp, f)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entries(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn success_replaces_and_leaves_no_temp() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("out.txt");
        std::fs::write(&p, b"old").unwrap();
        write_atomic(&p, |w| w.write_all(b"new contents")).unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"new contents");
        assert_eq!(entries(dir.path()), vec!["out.txt".to_string()]);
    }

    #[test]
    fn failure_keeps_old_file_and_names_path() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("out.txt");
        std::fs::write(&p, b"old").unwrap();
        let err = write_atomic(&p, |w| {
            w.write_all(b"partial")?;
            Err(std::io::Error::other("boom"))
        })
        .unwrap_err();
        match &err {
            Error::Write { path, message } => {
                assert_eq!(path, &p);
                assert!(message.contains("boom"), "{message}");
            }
            other => panic!("wrong error {other:?}"),
        }
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        assert_eq!(entries(dir.path()), vec!["out.txt".to_string()]);
    }

    #[test]
    fn missing_folder_is_a_write_error() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("no/such/dir/out.txt");
        let err = write_atomic(&p, |w| w.write_all(b"x")).unwrap_err();
        assert!(matches!(err, Error::Write { ref path, .. } if path == &p));
    }
}
