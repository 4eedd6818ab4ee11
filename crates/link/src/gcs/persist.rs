//! Files the GCS side writes: the parameter file (atomically: temporary file, fsync, rename,
//! fsync of the directory — a reader sees the old file or the new one, never a torn one) and
//! the `.tlog` of each link (the format pymavlink's `mavlogdump.py`, MAVProxy and
//! QGroundControl read: per frame, an 8-byte big-endian timestamp in µs since the Unix epoch,
//! then the raw MAVLink frame).

use fcs::params::{LoadReport, ParamStore};
use std::fs::{self, File, OpenOptions};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

/// Writes `bytes` to `path` so that `path` holds either its old content or all of `bytes`,
/// even if the process is killed or the machine loses power: write a temporary file in the
/// same directory, fsync it, rename it over `path`, fsync the directory.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path
        .file_name()
        .ok_or_else(|| io::Error::other(format!("{}: not a file path", path.display())))?;
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(name);
    tmp_name.push(format!(".tmp{}", std::process::id()));
    let tmp = dir.join(tmp_name);
    let result = (|| {
        let mut f = OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(true)
            .open(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        drop(f);
        fs::rename(&tmp, path)?;
        // The rename is durable once the directory entry is.
        if let Ok(d) = File::open(&dir) {
            let _ = d.sync_all();
        }
        Ok(())
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

/// Why the parameter file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ParamFileError {
    /// It exists but cannot be read.
    #[error("parameter file {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: io::Error,
    },
    /// It is not a whole, valid parameter file (torn, truncated, another format).
    #[error("parameter file {path}: {source}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: fcs::params::LoadError,
    },
}

/// Loads the parameter file at `path` over the defaults. A missing file gives the defaults
/// and `None`; a whole file gives the store and what was applied or skipped.
pub fn load_params(path: &Path) -> Result<(ParamStore, Option<LoadReport>), ParamFileError> {
    match fs::read_to_string(path) {
        Ok(text) => {
            let (store, report) =
                ParamStore::from_text(&text).map_err(|source| ParamFileError::Invalid {
                    path: path.to_path_buf(),
                    source,
                })?;
            Ok((store, Some(report)))
        }
        Err(e) if e.kind() == io::ErrorKind::NotFound => Ok((ParamStore::new(), None)),
        Err(source) => Err(ParamFileError::Read {
            path: path.to_path_buf(),
            source,
        }),
    }
}

/// Microseconds since the Unix epoch (the `.tlog` timestamp).
pub fn unix_time_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64)
}

/// A `.tlog` being written.
#[derive(Debug)]
pub struct Tlog {
    path: PathBuf,
    out: BufWriter<File>,
    records: u64,
}

impl Tlog {
    /// Creates (truncates) `path`.
    pub fn create(path: &Path) -> io::Result<Self> {
        if let Some(dir) = path.parent()
            && !dir.as_os_str().is_empty()
        {
            fs::create_dir_all(dir)?;
        }
        Ok(Self {
            path: path.to_path_buf(),
            out: BufWriter::with_capacity(64 * 1024, File::create(path)?),
            records: 0,
        })
    }

    /// Appends one frame with its timestamp.
    pub fn record(&mut self, unix_us: u64, frame: &[u8]) -> io::Result<()> {
        self.out.write_all(&unix_us.to_be_bytes())?;
        self.out.write_all(frame)?;
        self.records += 1;
        Ok(())
    }

    /// Writes buffered records to the file.
    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Frames recorded.
    pub fn records(&self) -> u64 {
        self.records
    }
}

impl Drop for Tlog {
    fn drop(&mut self) {
        let _ = self.out.flush();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_replaces_whole_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("params.txt");
        write_atomically(&path, b"one").unwrap();
        write_atomically(&path, b"two, longer").unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"two, longer");
        let names: Vec<_> = fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names.len(), 1, "{names:?}");
    }

    #[test]
    fn params_round_trip_through_the_file_and_a_torn_file_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.txt");
        assert!(
            load_params(&path).unwrap().1.is_none(),
            "missing file gives defaults"
        );
        let mut p = ParamStore::new();
        p.set("DOBC_A2", 20.0).unwrap();
        write_atomically(&path, p.to_text().as_bytes()).unwrap();
        let (q, report) = load_params(&path).unwrap();
        assert_eq!(q.get("DOBC_A2"), Some(20.0));
        assert!(report.unwrap().problems.is_empty());
        let text = p.to_text();
        fs::write(&path, &text[..text.len() / 2]).unwrap();
        assert!(matches!(
            load_params(&path),
            Err(ParamFileError::Invalid { .. })
        ));
    }

    #[test]
    fn tlog_records_are_timestamp_then_frame() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.tlog");
        let mut t = Tlog::create(&path).unwrap();
        t.record(0x0102_0304_0506_0708, &[0xFD, 9]).unwrap();
        drop(t);
        assert_eq!(fs::read(&path).unwrap(), [1, 2, 3, 4, 5, 6, 7, 8, 0xFD, 9]);
    }
}
