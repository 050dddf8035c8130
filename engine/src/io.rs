//! Output files and folders. Files are written atomically: to a temporary file beside the
//! target, then renamed, so a crash or an error never leaves a partly written output. A
//! resumable run (`bench`, `capture`, `thetaimu`) keeps a JSON manifest in its output folder
//! ([`RunFolder`]): a format tag and what identifies the run (a [`fingerprint`] of its
//! inputs, or its settings), checked before a run continues what the folder holds.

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

/// Writes `path` through `fill` atomically (creating parent folders).
pub fn write_atomic(
    path: &Path,
    fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> std::io::Result<()> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)?;
    }
    let tmp = temporary_path(path);
    let result = (|| {
        let file = std::fs::File::create(&tmp)?;
        let mut w = BufWriter::new(file);
        fill(&mut w)?;
        let file = w.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Writes bytes to `path` atomically.
pub fn write_bytes_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_atomic(path, |w| w.write_all(bytes))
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
    /// accepted it (it returns why not). The folder is created.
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
        let non_empty = std::fs::read_dir(dir).is_ok_and(|mut d| d.next().is_some());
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
}
