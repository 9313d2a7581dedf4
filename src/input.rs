//! Reading what users hand us: every input file goes through here (mission files, plan
//! JSON, the service's configuration, its bearer token, signing keys), each kind with its
//! own size cap: [`MAX_INPUT_BYTES`] for missions and plans, [`MAX_CONFIG_BYTES`] for the
//! configuration, [`MAX_SECRET_BYTES`] for tokens and keys.
//!
//! Whole files are parsed in memory, so an unbounded read is a way to eat the machine
//! (`rendezvous plan /dev/zero` used to grow by gigabytes in seconds). A file is checked
//! before it is read: a directory, a device (`/dev/zero`, `/dev/urandom`), a FIFO or a
//! socket is refused at once (a FIFO is opened non-blocking, so a missing writer cannot
//! hang us), and so is a regular file over the limit. Standard input (`-`, where a caller
//! allows it) is read up to one byte past the limit. Text is UTF-8; a leading byte order
//! mark (which editors on Windows write) is dropped.

use std::io::Read;
use std::path::Path;

/// Largest input file read: 64 MiB (the largest shipped mission is 60 KB; a plan of 50
/// UAVs with every candidate's segments is a few MB).
pub const MAX_INPUT_BYTES: u64 = 64 * 1024 * 1024;
/// Largest configuration file: 1 MiB (the documented one is 2 KB).
pub const MAX_CONFIG_BYTES: u64 = 1024 * 1024;
/// Largest secret file (bearer token, signing key): 4 KiB.
pub const MAX_SECRET_BYTES: u64 = 4096;

/// Why an input could not be read. The callers name the file.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("cannot read: {0}")]
    Io(#[from] std::io::Error),
    #[error("is a directory, not a file")]
    Directory,
    #[error("is not a regular file (a device, FIFO or socket); give a file, or - for standard input")]
    NotRegular,
    #[error("is larger than the input limit of {}", size(*limit))]
    TooLarge { limit: u64 },
    #[error("is not UTF-8 text (invalid byte at offset {offset})")]
    NotUtf8 { offset: usize },
}

/// `n` bytes, in whole MiB or KiB where it is one (`64 MiB (67108864 bytes)`).
fn size(n: u64) -> String {
    match n {
        n if n >= 1 << 20 && n % (1 << 20) == 0 => format!("{} MiB ({n} bytes)", n >> 20),
        n if n >= 1 << 10 && n % (1 << 10) == 0 => format!("{} KiB ({n} bytes)", n >> 10),
        n => format!("{n} bytes"),
    }
}

/// How to name `path` in messages (`-` is standard input).
pub fn display_name(path: &Path) -> String {
    if is_stdin(path) { "standard input".into() } else { path.display().to_string() }
}

fn is_stdin(path: &Path) -> bool {
    path.as_os_str() == "-"
}

/// The bytes of a regular file, or of standard input for `-`, at most [`MAX_INPUT_BYTES`].
pub fn read_input(path: &Path) -> Result<Vec<u8>, ReadError> {
    read_limited(path, MAX_INPUT_BYTES)
}

/// Like [`read_input`], as UTF-8 text without a leading byte order mark.
pub fn read_input_text(path: &Path) -> Result<String, ReadError> {
    read_text_within(path, MAX_INPUT_BYTES)
}

/// The UTF-8 text of a regular file (or `-`), at most `limit` bytes, without a leading
/// byte order mark.
pub fn read_text_within(path: &Path, limit: u64) -> Result<String, ReadError> {
    let mut bytes = read_limited(path, limit)?;
    if bytes.starts_with(BOM) {
        bytes.drain(..BOM.len());
    }
    String::from_utf8(bytes).map_err(|e| ReadError::NotUtf8 { offset: e.utf8_error().valid_up_to() })
}

/// The bytes of a regular file (or `-`), at most `limit`.
pub fn read_bytes_within(path: &Path, limit: u64) -> Result<Vec<u8>, ReadError> {
    read_limited(path, limit)
}

/// UTF-8's byte order mark.
pub const BOM: &[u8] = b"\xEF\xBB\xBF";

fn read_limited(path: &Path, limit: u64) -> Result<Vec<u8>, ReadError> {
    if is_stdin(path) {
        return read_to_limit(std::io::stdin().lock(), limit);
    }
    let file = open_nonblocking(path)?;
    let meta = file.metadata()?;
    if meta.is_dir() {
        return Err(ReadError::Directory);
    }
    if !meta.is_file() {
        return Err(ReadError::NotRegular);
    }
    if meta.len() > limit {
        return Err(ReadError::TooLarge { limit });
    }
    // The file may still grow while we read it.
    read_to_limit(file, limit)
}

fn read_to_limit(r: impl Read, limit: u64) -> Result<Vec<u8>, ReadError> {
    let mut buf = Vec::new();
    r.take(limit + 1).read_to_end(&mut buf)?;
    if buf.len() as u64 > limit {
        return Err(ReadError::TooLarge { limit });
    }
    Ok(buf)
}

#[cfg(unix)]
fn open_nonblocking(path: &Path) -> std::io::Result<std::fs::File> {
    use std::os::unix::fs::OpenOptionsExt;
    // Without O_NONBLOCK, opening a FIFO blocks until someone opens it for writing. For
    // regular files the flag changes nothing.
    std::fs::OpenOptions::new().read(true).custom_flags(libc::O_NONBLOCK).open(path)
}

#[cfg(not(unix))]
fn open_nonblocking(path: &Path) -> std::io::Result<std::fs::File> {
    std::fs::File::open(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn regular_files_within_the_limit_are_read() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.toml");
        std::fs::write(&p, "x = 1\n").unwrap();
        assert_eq!(read_input_text(&p).unwrap(), "x = 1\n");
        assert_eq!(read_limited(&p, 6).unwrap().len(), 6);
        assert!(matches!(read_limited(&p, 5), Err(ReadError::TooLarge { limit: 5 })));
        std::fs::write(&p, [b'a', 0xFF, b'b']).unwrap();
        assert!(matches!(read_input_text(&p), Err(ReadError::NotUtf8 { offset: 1 })));
        std::fs::write(&p, b"\xEF\xBB\xBFx = 1\n").unwrap();
        assert_eq!(read_input_text(&p).unwrap(), "x = 1\n", "the byte order mark is dropped");
        assert_eq!(read_bytes_within(&p, 64).unwrap().len(), 9, "bytes are read as they are");
        let e = read_text_within(&p, 4).unwrap_err();
        assert_eq!(e.to_string(), "is larger than the input limit of 4 bytes");
        assert_eq!(size(MAX_SECRET_BYTES), "4 KiB (4096 bytes)");
        assert_eq!(size(MAX_CONFIG_BYTES), "1 MiB (1048576 bytes)");
    }

    #[test]
    fn a_sparse_file_over_the_limit_is_refused_without_reading_it() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("big.json");
        std::fs::File::create(&p).unwrap().set_len(MAX_INPUT_BYTES + 1).unwrap();
        let e = read_input(&p).unwrap_err();
        assert_eq!(e.to_string(), "is larger than the input limit of 64 MiB (67108864 bytes)");
    }

    #[cfg(unix)]
    #[test]
    fn devices_directories_and_fifos_are_refused_at_once() {
        for dev in ["/dev/zero", "/dev/urandom", "/dev/null"] {
            assert!(matches!(read_input(Path::new(dev)), Err(ReadError::NotRegular)), "{dev}");
        }
        let dir = tempfile::tempdir().unwrap();
        assert!(matches!(read_input(dir.path()), Err(ReadError::Directory)));
        let fifo = dir.path().join("fifo");
        let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
        // SAFETY: a valid NUL-terminated path; mkfifo only reads it.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        // No writer: a blocking open would hang here.
        assert!(matches!(read_input(&fifo), Err(ReadError::NotRegular)));
        assert!(matches!(read_input(&dir.path().join("missing")), Err(ReadError::Io(_))));
        assert_eq!(display_name(Path::new("-")), "standard input");
    }
}
