//! Output files and folders. Files are written atomically: to a temporary file beside the
//! target, then renamed, so a crash or an error never leaves a partly written output; a
//! target that is not a regular file (a FIFO, a device, `/dev/stdout`) is written through
//! instead, and a symbolic link is followed to the file it names. A resumable run (`bench`,
//! `capture`, `thetaimu`, `train`) keeps a JSON manifest in its output folder
//! ([`RunFolder`]): a format tag and what identifies the run (a [`fingerprint`] of its
//! inputs, or its settings), checked before a run continues what the folder holds; while it
//! runs it holds the folder's advisory lock ([`FolderLock`]), and the temporary files a
//! killed run left behind are removed when the next run takes the lock.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use serde_json::Value;

/// The temporary name used while `path` is being written.
pub fn temporary_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}

/// Writes `path` through `fill` atomically (creating parent folders). A symbolic link is
/// followed: the file it names is replaced and the link stays. A target that exists and is
/// not a regular file (a FIFO, a character or block device, a socket) cannot be replaced by
/// a rename without destroying it, so it is opened and written through, in place.
pub fn write_atomic(
    path: &Path,
    fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let target = resolve_links(path)?;
    match std::fs::metadata(&target) {
        Ok(m) if m.is_dir() => {
            return Err(std::io::Error::new(
                std::io::ErrorKind::IsADirectory,
                format!("{} is a folder, not a file", target.display()),
            ));
        }
        Ok(m) if !m.is_file() => return write_through(&target, fill),
        _ => {}
    }
    if let Some(parent) = target.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)?;
    }
    let tmp = temporary_path(&target);
    let result = (|| {
        let file = std::fs::File::create(&tmp)?;
        let mut w = BufWriter::new(file);
        fill(&mut w)?;
        let file = w.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        std::fs::rename(&tmp, &target)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Writes `fill` into the existing special file `path` (no temporary file, no rename).
fn write_through(
    path: &Path,
    fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let file = std::fs::OpenOptions::new().write(true).open(path)?;
    let mut w = BufWriter::new(file);
    fill(&mut w)?;
    w.flush()
}

/// `path` with its symbolic links followed (at most 40, as the kernel does), so that an
/// atomic write replaces the file a link names instead of the link. A dangling link gives the
/// path it points to; a path that is no link is returned as it is.
pub fn resolve_links(path: &Path) -> std::io::Result<PathBuf> {
    let mut p = path.to_path_buf();
    for _ in 0..40 {
        match std::fs::symlink_metadata(&p) {
            Ok(m) if m.file_type().is_symlink() => {
                let to = std::fs::read_link(&p)?;
                p = if to.is_absolute() {
                    to
                } else {
                    p.parent().unwrap_or(Path::new("")).join(to)
                };
            }
            _ => return Ok(p),
        }
    }
    Err(std::io::Error::other(format!(
        "{}: too many levels of symbolic links",
        path.display()
    )))
}

/// Writes bytes to `path` atomically.
pub fn write_bytes_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_atomic(path, |w| w.write_all(bytes))
}

/// Reads a whole input file (a scene, map, scenario, weights file or recording), refusing one
/// over [`crate::limits::INPUT_FILE_BYTES`]: a regular file by its size before anything is
/// read, anything else (`/dev/zero`, a FIFO that never ends) once that many bytes came.
pub fn read_input(path: &Path) -> std::io::Result<Vec<u8>> {
    read_at_most(path, crate::limits::INPUT_FILE_BYTES)
}

fn read_at_most(path: &Path, limit: u64) -> std::io::Result<Vec<u8>> {
    use std::io::Read;
    let too_large = || {
        std::io::Error::new(
            std::io::ErrorKind::FileTooLarge,
            format!("the file is larger than the limit of {limit} bytes for an input file"),
        )
    };
    let file = std::fs::File::open(path)?;
    let meta = file.metadata()?;
    if meta.is_file() && meta.len() > limit {
        return Err(too_large());
    }
    let mut bytes = Vec::with_capacity(if meta.is_file() {
        meta.len() as usize
    } else {
        0
    });
    file.take(limit + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(too_large());
    }
    Ok(bytes)
}

/// [`read_input`] as UTF-8 text.
pub fn read_input_string(path: &Path) -> std::io::Result<String> {
    String::from_utf8(read_input(path)?).map_err(|_| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            "stream did not contain valid UTF-8",
        )
    })
}

/// 64-bit FNV-1a over `parts`, each followed by a separator byte: identifies the inputs of a
/// resumable run (scene text, options) in its manifest.
pub fn fingerprint(parts: &[&[u8]]) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for p in parts {
        for &b in p.iter().chain(&[0xffu8]) {
            h ^= b as u64;
            h = h.wrapping_mul(0x0000_0100_0000_01B3);
        }
    }
    h
}

/// Why a run's output folder cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum RunFolderError {
    /// The output path is a file.
    #[error("{}: the output path is a file, not a folder; pass a folder to --out (it is created when missing)", path.display())]
    NotFolder {
        /// The path.
        path: PathBuf,
    },
    /// The folder holds something and the run was not asked to resume.
    #[error("{}: the output folder is not empty; choose an empty folder, or pass --resume to continue the {what} written there", path.display())]
    NotEmpty {
        /// The folder.
        path: PathBuf,
        /// What the run writes (`capture`, `recording`).
        what: &'static str,
    },
    /// What the folder holds is not this run's.
    #[error("{}: cannot resume: {reason}; {fix}", path.display())]
    Mismatch {
        /// The manifest.
        path: PathBuf,
        /// Why.
        reason: String,
        /// How to go on.
        fix: String,
    },
    /// The manifest cannot be read.
    #[error("{}: cannot read: {source}", path.display())]
    Read {
        /// The manifest.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// Another run holds the folder, or its lock cannot be taken.
    #[error(transparent)]
    Lock(#[from] LockError),
    /// The manifest cannot be written.
    #[error("{}: cannot write: {source}; check free space and permissions", path.display())]
    Write {
        /// The manifest.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
}

/// A resumable run's output folder and its manifest, a JSON object whose `format` names the
/// kind of run (`"panofleet capture v1"`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RunFolder {
    dir: PathBuf,
    manifest: PathBuf,
    format: &'static str,
}

impl RunFolder {
    /// The folder `dir` with its manifest `manifest_name` of format `format`.
    pub fn new(dir: impl Into<PathBuf>, manifest_name: &str, format: &'static str) -> Self {
        let dir = dir.into();
        Self {
            manifest: dir.join(manifest_name),
            dir,
            format,
        }
    }

    /// The folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The manifest file.
    pub fn manifest_path(&self) -> &Path {
        &self.manifest
    }

    /// The manifest, if the folder has one; a manifest that is not JSON or of another format
    /// is refused.
    pub fn read(&self) -> Result<Option<Value>, RunFolderError> {
        let path = &self.manifest;
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(source) => {
                return Err(RunFolderError::Read {
                    path: path.clone(),
                    source,
                });
            }
        };
        let m: Value = serde_json::from_str(&text).map_err(|e| RunFolderError::Mismatch {
            path: path.clone(),
            reason: format!("the manifest is not valid JSON (line {}: {e})", e.line()),
            fix: "restore the file, or use a new output folder".into(),
        })?;
        if m["format"].as_str() != Some(self.format) {
            return Err(RunFolderError::Mismatch {
                path: path.clone(),
                reason: format!(
                    "the manifest's format is {}, not {:?}",
                    m["format"], self.format
                ),
                fix: "use a folder written by this version of panofleet, or a new one".into(),
            });
        }
        Ok(Some(m))
    }

    /// Opens the folder for a run that starts in an empty (or missing) folder unless it
    /// resumes: `None` for a fresh folder; when resuming, the manifest, once `same_run`
    /// accepted it (it returns why not). The folder is created. Prefer [`Self::open_locked`],
    /// which also keeps other runs out while this one writes.
    pub fn open(
        &self,
        resume: bool,
        what: &'static str,
        same_run: impl FnOnce(&Value) -> Result<(), String>,
    ) -> Result<Option<Value>, RunFolderError> {
        let dir = &self.dir;
        if dir.exists() && !dir.is_dir() {
            return Err(RunFolderError::NotFolder { path: dir.clone() });
        }
        // The lock file and the temporary files of a killed run are not content.
        let non_empty = std::fs::read_dir(dir).is_ok_and(|d| {
            d.flatten().any(|e| {
                let name = e.file_name();
                let name = name.to_string_lossy();
                name != LOCK_FILE && temporary_owner(&name).is_none()
            })
        });
        let manifest = if non_empty {
            if !resume {
                return Err(RunFolderError::NotEmpty {
                    path: dir.clone(),
                    what,
                });
            }
            let m = self.read()?.ok_or_else(|| RunFolderError::Mismatch {
                path: self.manifest.clone(),
                reason: format!("the folder holds no {what} (the manifest is missing)"),
                fix: "use a new output folder".into(),
            })?;
            same_run(&m).map_err(|reason| RunFolderError::Mismatch {
                path: self.manifest.clone(),
                reason,
                fix: "use a new output folder".into(),
            })?;
            Some(m)
        } else {
            None
        };
        std::fs::create_dir_all(dir).map_err(|source| RunFolderError::Write {
            path: dir.clone(),
            source,
        })?;
        Ok(manifest)
    }

    /// Takes the folder's lock ([`FolderLock`]: a second run into it is refused while this
    /// one holds it; a killed run's temporary files are removed), then opens it as
    /// [`Self::open`] does. The run keeps the lock until it ends.
    pub fn open_locked(
        &self,
        resume: bool,
        what: &'static str,
        same_run: impl FnOnce(&Value) -> Result<(), String>,
    ) -> Result<(Option<Value>, FolderLock), RunFolderError> {
        let lock = self.lock()?;
        let manifest = self.open(resume, what, same_run)?;
        Ok((manifest, lock))
    }

    /// Takes the folder's lock (creating the folder); see [`FolderLock`].
    pub fn lock(&self) -> Result<FolderLock, RunFolderError> {
        if self.dir.exists() && !self.dir.is_dir() {
            return Err(RunFolderError::NotFolder {
                path: self.dir.clone(),
            });
        }
        Ok(FolderLock::acquire(&self.dir)?)
    }

    /// Writes the manifest atomically, with this folder's `format` (the object's other
    /// fields as given).
    pub fn write(&self, mut manifest: Value) -> Result<(), RunFolderError> {
        if let Some(m) = manifest.as_object_mut() {
            m.insert("format".into(), Value::from(self.format));
        }
        let text = serde_json::to_string_pretty(&manifest).expect("JSON values serialise");
        write_atomic(&self.manifest, |w| {
            w.write_all(format!("{text}\n").as_bytes())
        })
        .map_err(|source| RunFolderError::Write {
            path: self.manifest.clone(),
            source,
        })
    }
}

/// Name of the advisory lock file a run keeps in its output folder while it runs.
pub const LOCK_FILE: &str = ".panofleet.lock";

/// Who holds a folder's lock: written as JSON into [`LOCK_FILE`].
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct LockHolder {
    /// Process id.
    pub pid: u32,
    /// Host name (a lock from another host is never taken over: its process cannot be seen).
    pub host: String,
    /// When the run started, seconds since the Unix epoch.
    pub started: u64,
    /// The process's start time in clock ticks since boot (Linux, `/proc/PID/stat`), so that a
    /// reused process id is not mistaken for the holder; 0 where unknown.
    #[serde(default)]
    pub process_start: u64,
    /// The command line.
    pub command: String,
}

impl LockHolder {
    /// This process.
    pub fn current() -> Self {
        let pid = std::process::id();
        Self {
            pid,
            host: host_name(),
            started: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_secs()),
            process_start: process_start_ticks(pid).unwrap_or(0),
            command: std::env::args().collect::<Vec<_>>().join(" "),
        }
    }

    /// Whether the holder is known to have ended: it ran on this host and its process is
    /// gone (or its id now belongs to a process started later). A holder on another host, or
    /// on a system where processes cannot be looked up, is taken to be alive.
    pub fn is_dead(&self) -> bool {
        if self.host != host_name() || !Path::new("/proc/self/stat").exists() {
            return false;
        }
        match process_start_ticks(self.pid) {
            None => true,
            Some(t) => self.process_start != 0 && t != self.process_start,
        }
    }
}

impl std::fmt::Display for LockHolder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "process {} on {}, started at {} (Unix time), running `{}`",
            self.pid, self.host, self.started, self.command
        )
    }
}

/// This machine's host name (`/proc/sys/kernel/hostname`, else `$HOSTNAME`, else `localhost`).
pub fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .or_else(|| std::env::var("HOSTNAME").ok())
        .map(|h| h.trim().to_string())
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "localhost".into())
}

/// Field 22 of `/proc/PID/stat` (start time in clock ticks since boot); `None` when the
/// process does not exist (or the system has no `/proc`).
fn process_start_ticks(pid: u32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name (field 2) is in parentheses and may hold spaces: count after it.
    let rest = &stat[stat.rfind(')')? + 1..];
    rest.split_whitespace().nth(19)?.parse().ok()
}

/// Why a folder's lock could not be taken.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// Another run holds it.
    #[error("{}: the folder is in use by another run ({holder}); two runs into one folder would lose records. Wait for that run to finish or use another folder; if it is not running any more (e.g. it ran on another machine that crashed), delete {}", dir.display(), lock.display())]
    Held {
        /// The folder.
        dir: PathBuf,
        /// The lock file.
        lock: PathBuf,
        /// Who holds it.
        holder: Box<LockHolder>,
    },
    /// The lock file cannot be written or read.
    #[error("{}: cannot lock the folder: {source}; check the path and its permissions", path.display())]
    Io {
        /// The lock file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
}

/// A folder's advisory lock ([`LOCK_FILE`], naming its holder), held until dropped. Taking it
/// also removes the temporary files (`.NAME.PID.tmp`) that killed runs left in the folder
/// ([`remove_stale_temporaries`]).
/// Runs that honour it (every panofleet command that writes a run folder) never write one
/// folder at once; a lock whose process has ended on this host is taken over.
#[derive(Debug)]
pub struct FolderLock {
    path: PathBuf,
    holder: LockHolder,
}

impl FolderLock {
    /// Takes the lock of `dir` (creating the folder).
    pub fn acquire(dir: &Path) -> Result<FolderLock, LockError> {
        let path = dir.join(LOCK_FILE);
        let io = |source| LockError::Io {
            path: path.clone(),
            source,
        };
        std::fs::create_dir_all(dir).map_err(io)?;
        let holder = LockHolder::current();
        let text = serde_json::to_string_pretty(&holder).expect("holder serialises") + "\n";
        // Written whole beside the lock, then linked in: the lock file never exists half
        // written, and the link fails when another run holds it.
        let tmp = temporary_path(&path);
        std::fs::write(&tmp, &text).map_err(io)?;
        let result = Self::link(dir, &path, &tmp);
        let _ = std::fs::remove_file(&tmp);
        result?;
        let lock = FolderLock { path, holder };
        remove_stale_temporaries(dir);
        Ok(lock)
    }

    fn link(dir: &Path, path: &Path, tmp: &Path) -> Result<(), LockError> {
        let io = |source| LockError::Io {
            path: path.to_path_buf(),
            source,
        };
        for _ in 0..8 {
            match std::fs::hard_link(tmp, path) {
                Ok(()) => return Ok(()),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
                Err(e) => return Err(io(e)),
            }
            let Some(holder) = read_holder(path).map_err(io)? else {
                continue; // removed meanwhile: try again
            };
            if !holder.is_dead() {
                return Err(LockError::Held {
                    dir: dir.to_path_buf(),
                    lock: path.to_path_buf(),
                    holder: Box::new(holder),
                });
            }
            // Stale: move it aside under a name of our own (only one run can), and check
            // that what was moved is still the dead holder's before deleting it.
            let aside =
                path.with_file_name(format!("{LOCK_FILE}.stale.{}.tmp", std::process::id()));
            match std::fs::rename(path, &aside) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
                Err(e) => return Err(io(e)),
            }
            match read_holder(&aside).map_err(io)? {
                Some(h) if h != holder && !h.is_dead() => {
                    // Another run took it over in between: give it back.
                    let _ = std::fs::hard_link(&aside, path);
                    let _ = std::fs::remove_file(&aside);
                    return Err(LockError::Held {
                        dir: dir.to_path_buf(),
                        lock: path.to_path_buf(),
                        holder: Box::new(h),
                    });
                }
                _ => {
                    let _ = std::fs::remove_file(&aside);
                }
            }
        }
        Err(io(std::io::Error::other(
            "the lock file keeps changing; another run is starting in this folder",
        )))
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Who holds it (this process).
    pub fn holder(&self) -> &LockHolder {
        &self.holder
    }
}

impl Drop for FolderLock {
    fn drop(&mut self) {
        // Remove the file only while it is still ours.
        if let Ok(Some(h)) = read_holder(&self.path)
            && h == self.holder
        {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

/// The holder named in a lock file; `None` when it does not exist. A file that is not a
/// holder (written by hand, cut short) counts as a dead holder's.
fn read_holder(path: &Path) -> std::io::Result<Option<LockHolder>> {
    match std::fs::read_to_string(path) {
        Ok(text) => Ok(Some(serde_json::from_str(&text).unwrap_or(LockHolder {
            pid: 0,
            host: host_name(),
            started: 0,
            process_start: 0,
            command: String::new(),
        }))),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(e),
    }
}

/// The holder of `dir`'s lock while it is alive (or on another host); `None` when the
/// folder is not locked or its holder has ended.
pub fn live_holder(dir: &Path) -> Option<LockHolder> {
    read_holder(&dir.join(LOCK_FILE))
        .ok()
        .flatten()
        .filter(|h| !h.is_dead())
}

/// Whether `name` is a temporary name of [`temporary_path`] (`.NAME.PID.tmp`), and its PID.
pub fn temporary_owner(name: &str) -> Option<u32> {
    let inner = name.strip_prefix('.')?.strip_suffix(".tmp")?;
    let (stem, pid) = inner.rsplit_once('.')?;
    (!stem.is_empty()).then_some(())?;
    pid.parse().ok()
}

/// Removes, under `dir` (recursively, not following links, nor into a subfolder whose lock a
/// live run holds), the temporary files of atomic writes whose process has ended — a killed run's
/// `.NAME.PID.tmp`. Called with the folder's lock held; a temporary file of a process that
/// is still running (or on a system where that cannot be seen, any) is left alone. Returns
/// how many were removed.
pub fn remove_stale_temporaries(dir: &Path) -> usize {
    // Run folders are shallow (a capture's deepest files are `cam/color/NAME`); a deeper
    // tree is someone else's data, not searched.
    const MAX_TEMPORARY_DEPTH: usize = 8;
    if !Path::new("/proc/self").exists() {
        return 0;
    }
    let own = std::process::id();
    let ended = |pid: u32| pid != own && !Path::new(&format!("/proc/{pid}")).exists();
    let mut removed = 0;
    let mut stack = vec![(dir.to_path_buf(), 0usize)];
    while let Some((d, depth)) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in entries.flatten() {
            let Ok(t) = e.file_type() else { continue };
            let name = e.file_name();
            let name = name.to_string_lossy();
            if t.is_dir() {
                if depth < MAX_TEMPORARY_DEPTH && live_holder(&e.path()).is_none() {
                    stack.push((e.path(), depth + 1));
                }
            } else if t.is_file()
                && temporary_owner(&name).is_some_and(ended)
                && std::fs::remove_file(e.path()).is_ok()
            {
                removed += 1;
            }
        }
    }
    removed
}

/// A [`RunFolder::open`] check: the manifest's `fingerprint` is `fingerprint` (hex).
pub fn same_fingerprint(fingerprint: u64) -> impl FnOnce(&Value) -> Result<(), String> {
    move |m| {
        if m["fingerprint"].as_str() == Some(&format!("{fingerprint:016x}")) {
            Ok(())
        } else {
            Err("it was written for another scene, seed or set of options".into())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failed_write_leaves_nothing() {
        let dir = std::env::temp_dir().join(format!("panofleet-io-{}", std::process::id()));
        let target = dir.join("out.txt");
        let e = write_atomic(&target, |w| {
            w.write_all(b"half")?;
            Err(std::io::Error::other("boom"))
        });
        assert!(e.is_err());
        assert!(!target.exists());
        assert!(!temporary_path(&target).exists());
        write_bytes_atomic(&target, b"whole").unwrap();
        assert_eq!(std::fs::read(&target).unwrap(), b"whole");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_run_folder_resumes_only_its_own_run() {
        let dir = std::env::temp_dir().join(format!("panofleet-runfolder-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let f = RunFolder::new(&dir, "run.json", "test v1");
        assert!(f.open(false, "run", same_fingerprint(7)).unwrap().is_none());
        f.write(serde_json::json!({"fingerprint": format!("{:016x}", 7u64), "done": 3}))
            .unwrap();
        let e = f.open(false, "run", same_fingerprint(7)).unwrap_err();
        assert!(e.to_string().contains("not empty") && e.to_string().contains("--resume"));
        let m = f.open(true, "run", same_fingerprint(7)).unwrap().unwrap();
        assert_eq!(
            (m["done"].as_u64(), m["format"].as_str()),
            (Some(3), Some("test v1"))
        );
        let e = f.open(true, "run", same_fingerprint(8)).unwrap_err();
        assert!(e.to_string().contains("cannot resume"), "{e}");
        let other = RunFolder::new(&dir, "run.json", "test v2");
        assert!(other.read().unwrap_err().to_string().contains("format"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn fingerprints_separate_their_parts() {
        assert_ne!(fingerprint(&[b"ab", b"c"]), fingerprint(&[b"a", b"bc"]));
        assert_eq!(fingerprint(&[b"ab"]), fingerprint(&[b"ab"]));
    }

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("panofleet-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[cfg(unix)]
    #[test]
    fn atomic_writes_follow_links_and_write_through_special_files() {
        use std::io::Read;
        use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
        let dir = scratch("special");
        // A symbolic link stays a link; the file it names gets the content.
        let target = dir.join("real.txt");
        std::fs::write(&target, "old").unwrap();
        let link = dir.join("link.txt");
        std::os::unix::fs::symlink("real.txt", &link).unwrap();
        write_bytes_atomic(&link, b"new").unwrap();
        assert!(
            std::fs::symlink_metadata(&link)
                .unwrap()
                .file_type()
                .is_symlink()
        );
        assert_eq!(std::fs::read(&target).unwrap(), b"new");
        // A dangling link creates the file it names.
        let dangling = dir.join("dangling.txt");
        std::os::unix::fs::symlink("made.txt", &dangling).unwrap();
        write_bytes_atomic(&dangling, b"made").unwrap();
        assert_eq!(std::fs::read(dir.join("made.txt")).unwrap(), b"made");
        assert!(
            std::fs::symlink_metadata(&dangling)
                .unwrap()
                .file_type()
                .is_symlink()
        );
        // A FIFO is written through and stays a FIFO.
        let fifo = dir.join("pipe");
        let made = std::process::Command::new("mkfifo").arg(&fifo).status();
        if made.is_ok_and(|s| s.success()) {
            // O_NONBLOCK (Linux): the reader opens at once, so the writer's open does not block.
            let mut reader = std::fs::OpenOptions::new()
                .read(true)
                .custom_flags(0o4000)
                .open(&fifo)
                .unwrap();
            write_bytes_atomic(&fifo, b"through the pipe").unwrap();
            assert!(std::fs::metadata(&fifo).unwrap().file_type().is_fifo());
            let mut got = Vec::new();
            let _ = reader.read_to_end(&mut got);
            assert_eq!(got, b"through the pipe");
        }
        // A folder is refused, not replaced.
        let e = write_bytes_atomic(&dir, b"x").unwrap_err();
        assert!(e.to_string().contains("folder"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_second_lock_is_refused_and_names_the_holder() {
        let dir = scratch("lock");
        let lock = FolderLock::acquire(&dir).unwrap();
        let e = FolderLock::acquire(&dir).unwrap_err();
        let text = e.to_string();
        assert!(
            text.contains(&format!("process {}", std::process::id()))
                && text.contains("in use by another run")
                && text.contains(LOCK_FILE),
            "{text}"
        );
        drop(lock);
        assert!(!dir.join(LOCK_FILE).exists());
        let again = FolderLock::acquire(&dir).unwrap();
        assert_eq!(again.holder().pid, std::process::id());
        drop(again);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn a_dead_holders_lock_is_taken_over() {
        let dir = scratch("stale-lock");
        let dead = LockHolder {
            pid: 999_999_999, // above any Linux pid_max
            process_start: 1,
            ..LockHolder::current()
        };
        assert!(dead.is_dead());
        std::fs::write(dir.join(LOCK_FILE), serde_json::to_string(&dead).unwrap()).unwrap();
        let lock = FolderLock::acquire(&dir).unwrap();
        assert_eq!(lock.holder().pid, std::process::id());
        // A holder on another host is never taken over.
        drop(lock);
        let remote = LockHolder {
            host: "some-other-host.invalid".into(),
            ..dead
        };
        std::fs::write(dir.join(LOCK_FILE), serde_json::to_string(&remote).unwrap()).unwrap();
        let e = FolderLock::acquire(&dir).unwrap_err();
        assert!(e.to_string().contains("some-other-host.invalid"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn taking_the_lock_removes_a_killed_runs_temporary_files() {
        let dir = scratch("leftovers");
        std::fs::create_dir_all(dir.join("cam/color")).unwrap();
        let leftovers = [
            dir.join(".episodes.jsonl.999999999.tmp"),
            dir.join("cam/color/.000001.jpg.999999998.tmp"),
        ];
        for l in &leftovers {
            std::fs::write(l, "half").unwrap();
        }
        let ours = temporary_path(&dir.join("inflight.json"));
        std::fs::write(&ours, "mine").unwrap();
        // A live process's file (pid 1 runs for as long as the system does) is kept, and so
        // is anything in a folder another run holds.
        let live = dir.join(".other.json.1.tmp");
        std::fs::write(&live, "in flight").unwrap();
        let held_lock = FolderLock::acquire(&dir.join("held")).unwrap();
        let held = dir.join("held/.x.999999999.tmp");
        std::fs::write(&held, "theirs").unwrap();
        let kept = dir.join("cam/color/000001.jpg");
        std::fs::write(&kept, "frame").unwrap();
        let _lock = FolderLock::acquire(&dir).unwrap();
        assert!(leftovers.iter().all(|l| !l.exists()));
        assert!(ours.exists() && kept.exists() && live.exists() && held.exists());
        // Once that run has ended (its lock released), its leftovers go too.
        drop(held_lock);
        assert_eq!(remove_stale_temporaries(&dir), 1);
        assert!(!held.exists());
        assert_eq!(temporary_owner(".a.b.17.tmp"), Some(17));
        assert_eq!(temporary_owner("a.17.tmp"), None);
        assert_eq!(temporary_owner("..17.tmp"), None);
        drop(_lock);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn an_endless_input_is_cut_off_at_the_limit() {
        // /dev/zero never ends; read whole it would take all memory.
        if Path::new("/dev/zero").exists() {
            let e = read_at_most(Path::new("/dev/zero"), 1 << 16).unwrap_err();
            assert_eq!(e.kind(), std::io::ErrorKind::FileTooLarge, "{e}");
        }
        let dir = scratch("input");
        std::fs::write(dir.join("a.txt"), "text").unwrap();
        assert_eq!(read_input_string(&dir.join("a.txt")).unwrap(), "text");
        std::fs::write(dir.join("b.bin"), [0xff, 0xfe]).unwrap();
        assert!(read_input_string(&dir.join("b.bin")).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
