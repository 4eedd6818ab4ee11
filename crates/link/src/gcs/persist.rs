//! Files the GCS side writes: the parameter file (atomically: temporary file, fsync, rename,
//! fsync of the directory — a reader sees the old file or the new one, never a torn one) and
//! the `.tlog` of each link (the format pymavlink's `mavlogdump.py`, MAVProxy and
//! QGroundControl read: per frame, an 8-byte big-endian timestamp in µs since the Unix epoch,
//! then the raw MAVLink frame).

use fcs::params::{LoadReport, ParamStore};
use std::ffi::{OsStr, OsString};
use std::fs::{self, File, OpenOptions};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

/// Writes `bytes` to `path` so that `path` holds either its old content or all of `bytes`,
/// even if the process is killed or the machine loses power: write a temporary file in the
/// same directory (`.NAME.tmpPID`), fsync it, rename it over `path`, fsync the directory.
///
/// A SIGKILL between the write and the rename leaves the temporary behind; each call first
/// removes those of dead processes ([`remove_stale_temporaries`]), so they never accumulate.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> io::Result<()> {
    write_atomically_with(path, bytes, |_| {})
}

/// [`write_atomically`], calling `before_rename` with the temporary's path just before each
/// rename (tests remove it there, as a misjudging sweep of another process would).
fn write_atomically_with(
    path: &Path,
    bytes: &[u8],
    mut before_rename: impl FnMut(&Path),
) -> io::Result<()> {
    let (dir, name) = dir_and_name(path)?;
    // Never fails the write: a directory that cannot be listed fails below anyway.
    let _ = remove_stale_temporaries(path);
    let tmp = dir.join(temporary_name(name, std::process::id()));
    let attempt = |before_rename: &mut dyn FnMut(&Path)| -> io::Result<()> {
        let mut f = OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(true)
            .open(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        drop(f);
        before_rename(&tmp);
        fs::rename(&tmp, path)?;
        // The rename is durable once the directory entry is.
        if let Ok(d) = File::open(&dir) {
            let _ = d.sync_all();
        }
        Ok(())
    };
    let mut result = attempt(&mut before_rename);
    if matches!(&result, Err(e) if e.kind() == io::ErrorKind::NotFound) {
        // The temporary vanished between write and rename: another process took it for a
        // dead one's (its PID not visible here: another PID namespace, `hidepid`). Once more.
        result = attempt(&mut before_rename);
    }
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

/// The directory of `path` (`.` for a bare name) and its file name.
fn dir_and_name(path: &Path) -> io::Result<(PathBuf, &OsStr)> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path
        .file_name()
        .ok_or_else(|| io::Error::other(format!("{}: not a file path", path.display())))?;
    Ok((dir, name))
}

/// The temporary [`write_atomically`] uses for the file `name` in process `pid`.
fn temporary_name(name: &OsStr, pid: u32) -> OsString {
    let mut tmp = OsString::from(".");
    tmp.push(name);
    tmp.push(format!(".tmp{pid}"));
    tmp
}

/// The PID in `entry` if it is a temporary of [`write_atomically`] for the file `name`:
/// exactly `.NAME.tmp` followed by decimal digits that fit a PID.
fn temporary_pid(name: &str, entry: &str) -> Option<u32> {
    let digits = entry
        .strip_prefix('.')?
        .strip_prefix(name)?
        .strip_prefix(".tmp")?;
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    digits.parse().ok()
}

/// Whether process `pid` exists (`/proc/PID`), or `None` where that cannot be told (no
/// `/proc`). This process counts as alive. A zombie, or a thread id, counts as alive too.
fn process_alive(pid: u32) -> Option<bool> {
    if pid == std::process::id() {
        return Some(true);
    }
    if !Path::new("/proc/self").exists() {
        return None;
    }
    Some(Path::new("/proc").join(pid.to_string()).exists())
}

/// Removes the temporaries [`write_atomically`] left beside `path` in processes that were
/// killed between write and rename, and returns how many it removed.
///
/// Only regular files named exactly `.NAME.tmpPID`, and only when process PID no longer
/// exists: two autopilots may share a parameter file, and the other one's temporary may be
/// being written right now (its process exists, so it is kept). This process's own PID is
/// never taken for dead: a leftover of an earlier process that had the same PID (in a
/// container, the PID is often the same every run) is overwritten by this process's next
/// write. Without `/proc` nothing is removed. What is left: a PID recycled between the check
/// and the removal (the writer then finds its temporary gone and writes once more).
pub fn remove_stale_temporaries(path: &Path) -> io::Result<usize> {
    let (dir, name) = dir_and_name(path)?;
    let Some(name) = name.to_str() else {
        return Ok(0); // not a name this can match without guessing at its encoding
    };
    let mut removed = 0;
    for entry in fs::read_dir(&dir)? {
        let entry = entry?;
        let Some(pid) = entry
            .file_name()
            .to_str()
            .and_then(|e| temporary_pid(name, e))
        else {
            continue;
        };
        if !entry.file_type().is_ok_and(|t| t.is_file()) || process_alive(pid) != Some(false) {
            continue;
        }
        match fs::remove_file(entry.path()) {
            Ok(()) => removed += 1,
            // Another process removed it first.
            Err(e) if e.kind() == io::ErrorKind::NotFound => {}
            Err(e) => return Err(e),
        }
    }
    Ok(removed)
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
///
/// Temporaries that killed writers left beside it are removed first
/// ([`remove_stale_temporaries`]; a failure to do so does not stop the load).
pub fn load_params(path: &Path) -> Result<(ParamStore, Option<LoadReport>), ParamFileError> {
    let _ = remove_stale_temporaries(path);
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

    /// A PID that no process has: a child's, once it has exited and been reaped (PIDs are
    /// handed out in increasing order, so it is not reused within the test).
    fn dead_pid() -> u32 {
        let mut c = std::process::Command::new("true").spawn().unwrap();
        let pid = c.id();
        assert!(c.wait().unwrap().success());
        assert_eq!(process_alive(pid), Some(false), "pid {pid}");
        pid
    }

    /// A child that is killed and reaped however the test ends.
    struct KillOnDrop(std::process::Child);

    impl Drop for KillOnDrop {
        fn drop(&mut self) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn temporaries_of_dead_writers_are_removed_and_nothing_else() {
        assert!(
            Path::new("/proc/self").exists(),
            "this test needs /proc to tell a dead PID"
        );
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        let path = d.join("params.txt");
        write_atomically(&path, ParamStore::new().to_text().as_bytes()).unwrap();
        // A writer alive right now (another autopilot sharing the file), and this process.
        let live = KillOnDrop(
            std::process::Command::new("sleep")
                .arg("30")
                .spawn()
                .unwrap(),
        );
        let (dead1, dead2) = (dead_pid(), dead_pid());
        let keep = [
            format!(".params.txt.tmp{}", live.0.id()),
            format!(".params.txt.tmp{}", std::process::id()),
            format!(".params.txt.tmp{dead1}x"),
            ".params.txt.tmp".to_string(),
            format!(".params.txt.tmp+{dead1}"),
            format!("params.txt.tmp{dead1}"),
            format!(".other.txt.tmp{dead1}"),
            format!(".params.txt.tmp99999999999{dead1}"), // no such PID: not ours
        ];
        for k in &keep {
            fs::write(d.join(k), b"x").unwrap();
        }
        fs::create_dir(d.join(format!(".params.txt.tmp{dead2}"))).unwrap(); // not a file
        fs::write(d.join(format!(".params.txt.tmp{dead1}")), b"torn").unwrap();
        let mut expected: Vec<String> = keep.to_vec();
        expected.push(format!(".params.txt.tmp{dead2}"));
        expected.push("params.txt".to_string());
        expected.sort();

        // On load: the dead writer's temporary goes, the file is read as it is.
        assert!(load_params(&path).unwrap().1.is_some());
        assert_eq!(names(d), expected);
        // On write, too (the autopilot loads through its own reader, and writes through this).
        let dead3 = dead_pid();
        fs::write(d.join(format!(".params.txt.tmp{dead3}")), b"torn").unwrap();
        write_atomically(&path, b"v2").unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"v2");
        // This process's own name was its write's temporary, renamed over the file.
        let own = format!(".params.txt.tmp{}", std::process::id());
        expected.retain(|n| *n != own);
        assert_eq!(names(d), expected);
        assert_eq!(remove_stale_temporaries(&path).unwrap(), 0);
        // The live writer's is removed once it is gone.
        let live_pid = live.0.id();
        drop(live);
        assert_eq!(remove_stale_temporaries(&path).unwrap(), 1);
        assert!(!d.join(format!(".params.txt.tmp{live_pid}")).exists());
    }

    #[test]
    fn a_temporary_removed_before_the_rename_is_written_again() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("params.txt");
        write_atomically(&path, b"old").unwrap();
        // Removed once (a sweep that misjudged): the write goes through the second time.
        let mut calls = 0;
        write_atomically_with(&path, b"new", |tmp| {
            calls += 1;
            if calls == 1 {
                fs::remove_file(tmp).unwrap();
            }
        })
        .unwrap();
        assert_eq!(calls, 2);
        assert_eq!(fs::read(&path).unwrap(), b"new");
        // Removed every time: an error, the old content, no temporary.
        let err = write_atomically_with(&path, b"newer", |tmp| fs::remove_file(tmp).unwrap())
            .unwrap_err();
        assert_eq!(err.kind(), io::ErrorKind::NotFound);
        assert_eq!(fs::read(&path).unwrap(), b"new");
        assert_eq!(names(dir.path()), ["params.txt"]);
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
