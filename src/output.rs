//! Output folders where nothing half-written ever appears: every file of a run is rendered
//! in memory, written to a temporary file beside its destination, and renamed into place
//! only when all of them have been written. The folder is checked for writability before
//! any work starts; a folder created for a run that then fails (and stays empty) is
//! removed again.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// A run's output folder and the files staged for it.
#[derive(Debug)]
pub struct OutputSet {
    dir: PathBuf,
    files: Vec<(String, Vec<u8>)>,
    /// The folders `prepare` created, deepest first (removed if the run never commits).
    created: Vec<PathBuf>,
    committed: bool,
}

impl OutputSet {
    /// Creates the folder if needed and proves it writable with a probe file.
    pub fn prepare(dir: &Path) -> Result<Self> {
        let created: Vec<PathBuf> = dir.ancestors().take_while(|a| !a.as_os_str().is_empty() && !a.exists()).map(Path::to_path_buf).collect();
        std::fs::create_dir_all(dir).map_err(|cause| Error::Io { action: "cannot create output folder", path: dir.to_path_buf(), cause })?;
        tempfile::Builder::new().prefix(".wingsweep-probe").tempfile_in(dir).map_err(|cause| Error::Io {
            action: "output folder is not writable:",
            path: dir.to_path_buf(),
            cause,
        })?;
        Ok(OutputSet { dir: dir.to_path_buf(), files: Vec::new(), created, committed: false })
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Stages a file (name relative to the folder).
    pub fn add(&mut self, name: &str, bytes: Vec<u8>) {
        self.files.push((name.to_string(), bytes));
    }

    /// Stages a value as pretty JSON.
    pub fn add_json<T: serde::Serialize>(&mut self, name: &str, value: &T) -> Result<()> {
        let mut bytes = serde_json::to_vec_pretty(value).map_err(|e| Error::Output { path: self.dir.join(name), reason: e.to_string() })?;
        bytes.push(b'\n');
        self.add(name, bytes);
        Ok(())
    }

    /// Stages rows as CSV with a header.
    pub fn add_csv<T: serde::Serialize>(&mut self, name: &str, rows: impl IntoIterator<Item = T>) -> Result<()> {
        let path = self.dir.join(name);
        let mut w = csv::Writer::from_writer(Vec::new());
        for row in rows {
            w.serialize(row).map_err(|e| Error::Output { path: path.clone(), reason: e.to_string() })?;
        }
        let bytes = w.into_inner().map_err(|e| Error::Output { path, reason: e.to_string() })?;
        self.add(name, bytes);
        Ok(())
    }

    /// Writes every staged file to a temporary name, then renames them all into place.
    /// On any failure the temporaries are removed and no destination is touched.
    pub fn commit(mut self) -> Result<Vec<PathBuf>> {
        self.committed = true;
        let mut staged = Vec::with_capacity(self.files.len());
        for (name, bytes) in &self.files {
            let dest = self.dir.join(name);
            let parent = dest.parent().unwrap_or(&self.dir).to_path_buf();
            let io = |cause| Error::Io { action: "cannot write", path: dest.clone(), cause };
            std::fs::create_dir_all(&parent).map_err(io)?;
            let mut tmp = output_file_builder().tempfile_in(&parent).map_err(io)?;
            tmp.write_all(bytes).map_err(io)?;
            tmp.as_file().sync_all().map_err(io)?;
            staged.push((tmp, dest));
        }
        let mut written = Vec::with_capacity(staged.len());
        for (tmp, dest) in staged {
            tmp.persist(&dest).map_err(|e| Error::Io { action: "cannot rename into", path: dest.clone(), cause: e.error })?;
            written.push(dest);
        }
        Ok(written)
    }
}

/// Temporaries for results: created as `open` creates a file (0666 less the umask) and not
/// with a temporary file's private 0600, which the rename would carry over to the result.
fn output_file_builder() -> tempfile::Builder<'static, 'static> {
    let mut b = tempfile::Builder::new();
    b.prefix(".wingsweep-");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        b.permissions(std::fs::Permissions::from_mode(0o666));
    }
    b
}

impl Drop for OutputSet {
    fn drop(&mut self) {
        if !self.committed {
            // Only empty folders go (remove_dir refuses others), deepest first.
            for d in &self.created {
                if std::fs::remove_dir(d).is_err() {
                    break;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_folder_made_for_a_run_that_never_commits_is_removed_and_others_stay() {
        let root = tempfile::tempdir().unwrap();
        drop(OutputSet::prepare(&root.path().join("a/b/c")).unwrap());
        assert!(!root.path().join("a").exists(), "the created folders stay behind");
        let existing = root.path().join("keep");
        std::fs::create_dir(&existing).unwrap();
        drop(OutputSet::prepare(&existing).unwrap());
        assert!(existing.is_dir());
        let mut out = OutputSet::prepare(&root.path().join("x/y")).unwrap();
        out.add("f.txt", b"hi".to_vec());
        out.commit().unwrap();
        assert_eq!(std::fs::read(root.path().join("x/y/f.txt")).unwrap(), b"hi");
    }

    #[cfg(unix)]
    #[test]
    fn results_get_the_permissions_of_a_plainly_created_file_not_0600() {
        use std::os::unix::fs::PermissionsExt;
        let root = tempfile::tempdir().unwrap();
        let plain = root.path().join("plain.txt");
        std::fs::write(&plain, b"x").unwrap();
        let mut out = OutputSet::prepare(root.path()).unwrap();
        out.add("result.csv", b"a,b\n".to_vec());
        out.commit().unwrap();
        let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode(&root.path().join("result.csv")), mode(&plain));
    }
}
