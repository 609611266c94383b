//! Output folders where nothing half-written ever appears: every file of a run is written
//! to a temporary file beside its destination (figures and JSON rendered in memory first,
//! CSV tables streamed row by row, so a million-instance table is never held whole), and
//! all are renamed into place only when every one has been written. The folder is checked
//! for writability before any work starts; a folder created for a run that then fails (and
//! stays empty) is removed again, with every temporary.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// A file staged for a run: bytes to write at commit, or a temporary already written.
#[derive(Debug)]
enum Staged {
    Bytes(String, Vec<u8>),
    Written(tempfile::NamedTempFile, PathBuf),
}

/// A run's output folder and the files staged for it.
#[derive(Debug)]
pub struct OutputSet {
    dir: PathBuf,
    files: Vec<Staged>,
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
        self.files.push(Staged::Bytes(name.to_string(), bytes));
    }

    /// Stages a value as pretty JSON.
    pub fn add_json<T: serde::Serialize>(&mut self, name: &str, value: &T) -> Result<()> {
        let mut bytes = serde_json::to_vec_pretty(value).map_err(|e| Error::Output { path: self.dir.join(name), reason: e.to_string() })?;
        bytes.push(b'\n');
        self.add(name, bytes);
        Ok(())
    }

    /// Stages rows as CSV with a header, streamed into its temporary as they come.
    pub fn add_csv<T: serde::Serialize>(&mut self, name: &str, rows: impl IntoIterator<Item = T>) -> Result<()> {
        let (tmp, dest) = self.temporary_for(name)?;
        let io = |cause| Error::Io { action: "cannot write", path: dest.clone(), cause };
        let mut w = csv::Writer::from_writer(BufWriter::new(tmp));
        for row in rows {
            w.serialize(row).map_err(|e| Error::Output { path: dest.clone(), reason: e.to_string() })?;
        }
        let tmp = w.into_inner().map_err(|e| Error::Output { path: dest.clone(), reason: e.to_string() })?;
        let tmp = tmp.into_inner().map_err(|e| io(e.into_error()))?;
        tmp.as_file().sync_all().map_err(io)?;
        self.files.push(Staged::Written(tmp, dest));
        Ok(())
    }

    /// A fresh temporary beside `name`'s destination (its folder made if needed).
    fn temporary_for(&self, name: &str) -> Result<(tempfile::NamedTempFile, PathBuf)> {
        let dest = self.dir.join(name);
        let parent = dest.parent().unwrap_or(&self.dir).to_path_buf();
        let io = |cause| Error::Io { action: "cannot write", path: dest.clone(), cause };
        std::fs::create_dir_all(&parent).map_err(io)?;
        let tmp = output_file_builder().tempfile_in(&parent).map_err(io)?;
        Ok((tmp, dest))
    }

    /// Writes every staged file still in memory to a temporary name, then renames them all
    /// into place. On any failure the temporaries are removed and no destination is touched.
    pub fn commit(mut self) -> Result<Vec<PathBuf>> {
        self.committed = true;
        let mut staged = Vec::with_capacity(self.files.len());
        for file in std::mem::take(&mut self.files) {
            match file {
                Staged::Written(tmp, dest) => staged.push((tmp, dest)),
                Staged::Bytes(name, bytes) => {
                    let (mut tmp, dest) = self.temporary_for(&name)?;
                    let io = |cause| Error::Io { action: "cannot write", path: dest.clone(), cause };
                    tmp.write_all(&bytes).map_err(io)?;
                    tmp.as_file().sync_all().map_err(io)?;
                    staged.push((tmp, dest));
                }
            }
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
        // The temporaries go first (each removes itself when dropped), then the folders.
        self.files.clear();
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

    #[test]
    fn streamed_tables_appear_only_at_commit_and_vanish_with_a_failed_run() {
        let root = tempfile::tempdir().unwrap();
        let listing = |d: &Path| {
            let mut v: Vec<String> = std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
            v.sort();
            v
        };
        let mut out = OutputSet::prepare(&root.path().join("run")).unwrap();
        out.add_csv("t.csv", (0..3).map(|k| (k, 2 * k))).unwrap();
        out.add("note.txt", b"n".to_vec());
        // Written, but under a temporary name only.
        assert!(listing(&root.path().join("run")).iter().all(|n| n.starts_with(".wingsweep-")));
        drop(out);
        assert!(!root.path().join("run").exists(), "a run that never commits leaves nothing");
        let mut out = OutputSet::prepare(&root.path().join("run")).unwrap();
        out.add_csv("t.csv", (0..3).map(|k| (k, 2 * k))).unwrap();
        out.add("note.txt", b"n".to_vec());
        out.commit().unwrap();
        assert_eq!(listing(&root.path().join("run")), ["note.txt", "t.csv"]);
        assert_eq!(std::fs::read_to_string(root.path().join("run/t.csv")).unwrap(), "0,0\n1,2\n2,4\n");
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
