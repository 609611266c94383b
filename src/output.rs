//! Result folders that change all at once or not at all.
//!
//! A run writes its whole set into a staging folder beside the target,
//! `.<name>.wingsweep-<id>`, invisible under the target's name. At commit the staging
//! folder becomes the target in one rename. If a folder is already there, the two are
//! swapped atomically (`renameat2` with `RENAME_EXCHANGE`), and the old set is then
//! deleted from the staging name. So after SIGKILL at any moment, the target holds either
//! the complete old set or the complete new one, never a mix.
//!
//! Each staging folder is locked (`flock`) for as long as its process lives. A later run
//! for the same target deletes every unlocked staging folder it finds, which is whatever
//! a killed run left behind. SIGINT, SIGTERM and SIGHUP remove the active staging folders
//! and the folders made for them, then exit with 128 + the signal
//! (`install_signal_cleanup`).
//!
//! A folder is only replaced when it is empty or holds an earlier result, which carries
//! the marker file `MARKER`. So `--out ~` is refused instead of deleting a home folder.
//! Late products, such as figures, may fail without losing the rest: `add_late` records
//! the failure, and `commit` writes everything else, then reports the failure in one line.

use std::borrow::Borrow;
use std::ffi::OsString;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Component, Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;

use serde::Serialize;

use crate::error::{Error, Result};

/// The file that marks a folder as a wingsweep result (its contents list the files).
pub const MARKER: &str = ".wingsweep-result.json";

/// What `MARKER` holds.
#[derive(Debug, Serialize)]
struct Manifest<'a> {
    tool: &'static str,
    version: &'static str,
    files: &'a [String],
    /// Products that failed (named with their reason); the rest of the set is complete.
    failed: &'a [(String, String)],
}

/// A staging folder in use, with the folders made for it (removed on a signal).
#[derive(Debug, Clone)]
struct Active {
    id: u64,
    staging: PathBuf,
    created: Vec<PathBuf>,
}

static ACTIVE: Mutex<Vec<Active>> = Mutex::new(Vec::new());
static NEXT_ID: AtomicU64 = AtomicU64::new(0);

/// A run's result folder, staged until `commit`.
#[derive(Debug)]
pub struct OutputSet {
    target: PathBuf,
    staging: PathBuf,
    /// Holds the staging folder's lock (so no later run takes it for stale).
    _lock: File,
    /// Folders made for the target's parent, deepest first (removed if the run fails).
    created: Vec<PathBuf>,
    files: Vec<String>,
    failed: Vec<(String, String)>,
    id: u64,
    committed: bool,
    /// Folders of the set written by others (`add_dir`), synced at `commit`.
    dirs: Vec<PathBuf>,
    /// Set by `prepare_into`: what the target already holds of the set (kept as it is).
    into: Option<Vec<String>>,
}

pub(crate) fn io_error<'a>(action: &'static str, path: &'a Path) -> impl FnOnce(std::io::Error) -> Error + 'a {
    move |cause| Error::Io { action, path: path.to_path_buf(), cause }
}

fn folder_error(path: &Path, reason: impl Into<String>) -> Error {
    Error::OutputFolder { path: path.to_path_buf(), reason: reason.into() }
}

/// The staging-name prefix of a target: `.<name>.wingsweep-`.
fn staging_prefix(target: &Path) -> OsString {
    let mut p = OsString::from(".");
    p.push(target.file_name().unwrap_or_default());
    p.push(".wingsweep-");
    p
}

/// The folder a run may replace: absolute, symbolic links followed, and either missing,
/// empty, or an earlier result. Returns it and the ancestors that do not exist yet.
fn resolve_target(dir: &Path) -> Result<(PathBuf, Vec<PathBuf>)> {
    let abs = std::path::absolute(dir).map_err(io_error("cannot resolve output folder", dir))?;
    match std::fs::metadata(&abs) {
        Ok(m) if !m.is_dir() => return Err(folder_error(dir, "is a file, not a folder")),
        Ok(_) => {
            let target = abs.canonicalize().map_err(io_error("cannot resolve output folder", dir))?;
            if target.parent().is_none() {
                return Err(folder_error(dir, "is the root folder; give a folder for the results"));
            }
            check_replaceable(&target, dir)?;
            return Ok((target, Vec::new()));
        }
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            return Err(io_error("cannot read output folder", dir)(e))
        }
        Err(_) if std::fs::symlink_metadata(&abs).is_ok() => {
            return Err(folder_error(dir, "is a broken symbolic link"))
        }
        Err(_) => {}
    }
    let name = match abs.components().next_back() {
        Some(Component::Normal(n)) => n.to_os_string(),
        _ => return Err(folder_error(dir, "does not end in a folder name")),
    };
    let parent = abs.parent().ok_or_else(|| folder_error(dir, "has no parent folder"))?;
    let created: Vec<PathBuf> = parent.ancestors().take_while(|a| !a.exists()).map(Path::to_path_buf).collect();
    std::fs::create_dir_all(parent).map_err(io_error("cannot create output folder", parent))?;
    let parent = parent.canonicalize().map_err(io_error("cannot resolve output folder", parent))?;
    Ok((parent.join(name), created))
}

/// An existing folder may be replaced when it is empty or carries the result marker.
fn check_replaceable(target: &Path, shown: &Path) -> Result<()> {
    let mut entries = std::fs::read_dir(target).map_err(io_error("cannot read output folder", shown))?;
    if entries.next().is_none() || target.join(MARKER).is_file() {
        return Ok(());
    }
    Err(folder_error(
        shown,
        format!("holds files that no wingsweep run wrote (there is no {MARKER}), and a run replaces its whole folder; give a new or empty folder, or an earlier result folder"),
    ))
}

/// Deletes the staging folders of `target` that no live process holds: a killed run's.
/// A set swapped out by the rename fallback (`-old`) is put back if the target is missing.
fn remove_stale_staging(target: &Path) {
    let (Some(parent), prefix) = (target.parent(), staging_prefix(target)) else { return };
    let Ok(entries) = std::fs::read_dir(parent) else { return };
    for entry in entries.flatten() {
        let name = entry.file_name();
        if !name.as_encoded_bytes().starts_with(prefix.as_encoded_bytes())
            || !entry.file_type().is_ok_and(|t| t.is_dir())
        {
            continue;
        }
        let path = entry.path();
        let Ok(folder) = File::open(&path) else { continue };
        if folder.try_lock().is_err() {
            continue;
        }
        if name.as_encoded_bytes().ends_with(b"-old") && !target.exists() && std::fs::rename(&path, target).is_ok() {
            continue;
        }
        let _ = std::fs::remove_dir_all(&path);
    }
}

/// A new staging folder beside `target`, made as `mkdir` makes one (0777 less the umask),
/// with the permissions of the folder it replaces.
fn create_staging(target: &Path, id: u64) -> Result<(PathBuf, File)> {
    let parent = target.parent().expect("a resolved target has a parent");
    let mut attempt = 0u32;
    let staging = loop {
        let mut name = staging_prefix(target);
        name.push(format!("{}-{id}-{attempt}", std::process::id()));
        let path = parent.join(name);
        match std::fs::create_dir(&path) {
            Ok(()) => break path,
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && attempt < 100 => attempt += 1,
            Err(e) => {
                return Err(Error::Io {
                    action: "output folder is not writable:",
                    path: parent.to_path_buf(),
                    cause: e,
                })
            }
        }
    };
    if let Ok(m) = std::fs::metadata(target) {
        let _ = std::fs::set_permissions(&staging, m.permissions());
    }
    let lock = File::open(&staging).map_err(io_error("cannot open", &staging))?;
    if lock.try_lock().is_err() {
        let _ = std::fs::remove_dir(&staging);
        return Err(folder_error(&staging, "cannot be locked"));
    }
    Ok((staging, lock))
}

/// A file name inside the set: relative, without `..`.
fn checked_name(name: &str) -> Result<&Path> {
    let p = Path::new(name);
    if name.is_empty() || p.components().any(|c| !matches!(c, Component::Normal(_))) {
        return Err(Error::invalid(
            "output file name",
            format!("{name:?} must be a relative path inside the result folder"),
        ));
    }
    Ok(p)
}

impl OutputSet {
    /// Resolves the folder, refuses one that holds other files, clears a killed run's
    /// leftovers, and creates the locked staging folder (proof that the place is writable).
    pub fn prepare(dir: &Path) -> Result<Self> {
        let (target, created) = resolve_target(dir)?;
        Self::staged(target, created, None)
    }

    /// A set completed inside the existing folder `dir`, beside `kept` (entries `dir`
    /// already holds, such as a sharded sweep's store): the new files are staged as by
    /// `prepare`, and `commit` renames each into `dir`, the marker last. So the folder is
    /// a result (carries `MARKER`) only once every file is in place; a run killed before
    /// that leaves no marker, and running it again completes the set.
    pub fn prepare_into(dir: &Path, kept: &[&str]) -> Result<Self> {
        let target = dir.canonicalize().map_err(io_error("cannot resolve output folder", dir))?;
        Self::staged(target, Vec::new(), Some(kept.iter().map(|k| k.to_string()).collect()))
    }

    /// Clears a killed run's leftovers beside `target` and makes the locked staging folder,
    /// registered for the signal cleanup with the folders `created` for it.
    fn staged(target: PathBuf, created: Vec<PathBuf>, into: Option<Vec<String>>) -> Result<Self> {
        remove_stale_staging(&target);
        let id = NEXT_ID.fetch_add(1, Ordering::Relaxed);
        // A signal between making the staging folder and registering it would leave it:
        // the cleanup waits for this hold, then finds it registered.
        let hold = hold_staging();
        let (staging, lock) = match create_staging(&target, id) {
            Ok(s) => s,
            Err(e) => {
                remove_empty(&created);
                return Err(e);
            }
        };
        lock_active().push(Active { id, staging: staging.clone(), created: created.clone() });
        drop(hold);
        Ok(OutputSet {
            target,
            staging,
            _lock: lock,
            created,
            files: Vec::new(),
            failed: Vec::new(),
            id,
            committed: false,
            dirs: Vec::new(),
            into,
        })
    }

    /// The folder the results will be in.
    pub fn dir(&self) -> &Path {
        &self.target
    }

    /// A staged file's path, its folders made inside the staging folder (never above it).
    fn staged_path(&mut self, name: &str) -> Result<PathBuf> {
        let rel = checked_name(name)?.to_path_buf();
        let mut dir = self.staging.clone();
        for part in rel.parent().into_iter().flat_map(Path::components) {
            dir.push(part);
            match std::fs::create_dir(&dir) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && dir.is_dir() => {}
                Err(e) => return Err(Error::Io { action: "cannot write", path: self.target.join(&rel), cause: e }),
            }
        }
        self.files.retain(|f| f != name);
        self.files.push(name.to_string());
        Ok(self.staging.join(rel))
    }

    /// Writes a file of the set.
    pub fn add(&mut self, name: &str, bytes: Vec<u8>) -> Result<()> {
        let path = self.staged_path(name)?;
        let dest = self.target.join(name);
        let written = File::create(&path).and_then(|mut f| f.write_all(&bytes).and_then(|()| f.sync_all()));
        written.map_err(io_error("cannot write", &dest))
    }

    /// Writes a late product (a figure): a failure is recorded, not returned, so the rest
    /// of the set still commits; `commit` then reports it.
    pub fn add_late(&mut self, name: &str, product: Result<Vec<u8>>) -> Result<()> {
        match product {
            Ok(bytes) => self.add(name, bytes),
            Err(e) => {
                self.failed.push((name.to_string(), e.to_string()));
                Ok(())
            }
        }
    }

    /// Writes a value as pretty JSON.
    pub fn add_json<T: Serialize>(&mut self, name: &str, value: &T) -> Result<()> {
        let mut bytes = serde_json::to_vec_pretty(value)
            .map_err(|e| Error::Output { path: self.target.join(name), reason: e.to_string() })?;
        bytes.push(b'\n');
        self.add(name, bytes)
    }

    /// Streams rows as CSV with a header, never whole in memory. A table without rows
    /// still has its header (taken from the row type's default).
    pub fn add_csv<R: Serialize + Default>(
        &mut self,
        name: &str,
        rows: impl IntoIterator<Item = impl Borrow<R>>,
    ) -> Result<()> {
        let path = self.staged_path(name)?;
        let dest = self.target.join(name);
        let out_err = |e: csv::Error| Error::Output { path: dest.clone(), reason: e.to_string() };
        let file = File::create(&path).map_err(io_error("cannot write", &dest))?;
        let mut w = csv::Writer::from_writer(BufWriter::new(file));
        let mut any = false;
        for row in rows {
            w.serialize(row.borrow()).map_err(out_err)?;
            any = true;
        }
        let mut buffered = w.into_inner().map_err(|e| Error::Output { path: dest.clone(), reason: e.to_string() })?;
        if !any {
            let mut probe = csv::Writer::from_writer(Vec::new());
            probe.serialize(R::default()).map_err(out_err)?;
            let text = probe.into_inner().map_err(|e| Error::Output { path: dest.clone(), reason: e.to_string() })?;
            let header = text.split_inclusive(|&b| b == b'\n').next().unwrap_or_default();
            buffered.write_all(header).map_err(io_error("cannot write", &dest))?;
        }
        let file = buffered.into_inner().map_err(|e| Error::Io {
            action: "cannot write",
            path: dest.clone(),
            cause: e.into_error(),
        })?;
        file.sync_all().map_err(io_error("cannot write", &dest))
    }

    /// Streams rows as CSV under the given header, never whole in memory: for tables whose
    /// columns depend on the run (a row is a tuple of flat structs and lists of scalars).
    pub fn add_table(
        &mut self,
        name: &str,
        header: &[String],
        rows: impl IntoIterator<Item = impl Serialize>,
    ) -> Result<()> {
        let path = self.staged_path(name)?;
        let dest = self.target.join(name);
        write_table(&path, &dest, header, rows)
    }

    /// A folder of the set for a writer that makes its own files (the Zarr store); its
    /// files are synced at `commit` like the rest.
    pub fn add_dir(&mut self, name: &str) -> Result<PathBuf> {
        let path = self.staged_path(name)?;
        std::fs::create_dir(&path).map_err(io_error("cannot write", &self.target.join(name)))?;
        self.dirs.push(path.clone());
        Ok(path)
    }

    /// Takes a folder of `add_dir` out of the set again (a store made only to be read
    /// back), and deletes it.
    pub fn remove_dir(&mut self, name: &str) -> Result<()> {
        let path = self.staging.join(checked_name(name)?);
        self.dirs.retain(|d| d != &path);
        self.files.retain(|f| f != name);
        std::fs::remove_dir_all(&path).map_err(io_error("cannot delete", &self.target.join(name)))
    }

    /// Writes the marker, then puts the set in place in one rename (or one atomic swap with
    /// the earlier set, which is then deleted). Returns the files' final paths; when a late
    /// product failed, everything else is in place and the failure is the error.
    pub fn commit(mut self) -> Result<Vec<PathBuf>> {
        for dir in std::mem::take(&mut self.dirs) {
            sync_tree(&dir)?;
        }
        self.files.sort();
        let mut listed = self.files.clone();
        listed.extend(self.into.iter().flatten().cloned());
        listed.sort();
        let manifest =
            Manifest { tool: "wingsweep", version: env!("CARGO_PKG_VERSION"), files: &listed, failed: &self.failed };
        let mut bytes = serde_json::to_vec_pretty(&manifest)
            .map_err(|e| Error::Output { path: self.target.join(MARKER), reason: e.to_string() })?;
        bytes.push(b'\n');
        if self.into.is_some() {
            self.move_into_place(&bytes)?;
        } else {
            let marker_path = self.staging.join(MARKER);
            std::fs::write(&marker_path, bytes)
                .and_then(|()| File::open(&marker_path)?.sync_all())
                .map_err(io_error("cannot write", &marker_path))?;
            File::open(&self.staging).and_then(|d| d.sync_all()).map_err(io_error("cannot write", &self.staging))?;
            swap_into_place(&self.staging, &self.target)?;
        }
        self.committed = true;
        lock_active().retain(|a| a.id != self.id);
        if let Some(parent) = self.target.parent() {
            let _ = File::open(parent).and_then(|d| d.sync_all());
        }
        if !self.failed.is_empty() {
            let what: Vec<String> = self.failed.iter().map(|(n, why)| format!("{n} ({why})")).collect();
            return Err(Error::Incomplete { dir: self.target.clone(), failed: what.join("; ") });
        }
        Ok(self.files.iter().map(|f| self.target.join(f)).collect())
    }
}

impl OutputSet {
    /// `prepare_into`'s commit: the old marker out, each staged file renamed into the
    /// target, the new marker (`marker`) last, the staging folder deleted.
    fn move_into_place(&self, marker: &[u8]) -> Result<()> {
        let marker_path = self.target.join(MARKER);
        match std::fs::remove_file(&marker_path) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err(io_error("cannot delete", &marker_path)(e))
            }
            _ => {}
        }
        for name in &self.files {
            let (from, to) = (self.staging.join(name), self.target.join(name));
            if let Some(parent) = to.parent() {
                std::fs::create_dir_all(parent).map_err(io_error("cannot create folder", parent))?;
            }
            std::fs::rename(&from, &to).map_err(io_error("cannot rename into", &to))?;
        }
        File::open(&self.target).and_then(|d| d.sync_all()).map_err(io_error("cannot write", &self.target))?;
        write_file_atomically(&marker_path, marker)?;
        let _ = std::fs::remove_dir_all(&self.staging);
        Ok(())
    }
}

/// `staging` becomes `target`: a plain rename when the target is missing or empty, else
/// an atomic exchange; where the file system cannot exchange, the old set is renamed
/// aside first (a later run puts it back if it was killed in between).
fn swap_into_place(staging: &Path, target: &Path) -> Result<()> {
    let rename_err = |cause| Error::Io { action: "cannot rename into", path: target.to_path_buf(), cause };
    match std::fs::rename(staging, target) {
        Ok(()) => return Ok(()),
        Err(e) if !matches!(e.raw_os_error(), Some(libc::ENOTEMPTY) | Some(libc::EEXIST)) => return Err(rename_err(e)),
        Err(_) => {}
    }
    match exchange(staging, target) {
        Ok(()) => {
            // The staging name now holds the old set.
            let _ = std::fs::remove_dir_all(staging);
            Ok(())
        }
        Err(e) if matches!(e.raw_os_error(), Some(libc::EINVAL) | Some(libc::ENOSYS) | Some(libc::EOPNOTSUPP)) => {
            let old = with_suffix(staging, "-old");
            std::fs::rename(target, &old).map_err(rename_err)?;
            std::fs::rename(staging, target).map_err(rename_err)?;
            let _ = std::fs::remove_dir_all(&old);
            Ok(())
        }
        Err(e) => Err(rename_err(e)),
    }
}

#[cfg(target_os = "linux")]
fn exchange(a: &Path, b: &Path) -> std::io::Result<()> {
    use std::os::unix::ffi::OsStrExt;
    let c = |p: &Path| {
        std::ffi::CString::new(p.as_os_str().as_bytes()).map_err(|_| std::io::Error::from_raw_os_error(libc::EINVAL))
    };
    let (ca, cb) = (c(a)?, c(b)?);
    // SAFETY: both are NUL-terminated paths that outlive the call.
    let rc =
        unsafe { libc::renameat2(libc::AT_FDCWD, ca.as_ptr(), libc::AT_FDCWD, cb.as_ptr(), libc::RENAME_EXCHANGE) };
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

#[cfg(not(target_os = "linux"))]
fn exchange(_: &Path, _: &Path) -> std::io::Result<()> {
    Err(std::io::Error::from_raw_os_error(libc::ENOSYS))
}

fn lock_active() -> std::sync::MutexGuard<'static, Vec<Active>> {
    ACTIVE.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// `path` with `suffix` appended to its last component (a staging folder's other names).
fn with_suffix(path: &Path, suffix: &str) -> PathBuf {
    let mut name = path.as_os_str().to_os_string();
    name.push(suffix);
    PathBuf::from(name)
}

/// Removes the folders in `created` that are empty, deepest first.
fn remove_empty(created: &[PathBuf]) {
    for d in created {
        if std::fs::remove_dir(d).is_err() {
            break;
        }
    }
}

/// Removes a staging folder: renamed away first (atomic), so a writer still at work can
/// no longer add to it by its name, then deleted.
fn discard(staging: &Path) {
    let doomed = with_suffix(staging, "-discarded");
    let gone = if std::fs::rename(staging, &doomed).is_ok() { doomed } else { staging.to_path_buf() };
    let _ = std::fs::remove_dir_all(gone);
}

impl Drop for OutputSet {
    fn drop(&mut self) {
        if !self.committed {
            lock_active().retain(|a| a.id != self.id);
            discard(&self.staging);
            remove_empty(&self.created);
        }
    }
}

/// Held by a writer that makes folders as it writes (the Zarr store's chunks: its
/// filesystem store creates each file's folders), for one write at a time: a signal's
/// cleanup waits for that write to end and then lets no other begin, so no writer can make
/// a staging folder again after it was discarded.
static STAGING_WRITES: std::sync::RwLock<()> = std::sync::RwLock::new(());

/// Holds off a signal's cleanup for one write (`STAGING_WRITES`).
pub fn hold_staging() -> std::sync::RwLockReadGuard<'static, ()> {
    STAGING_WRITES.read().unwrap_or_else(|e| e.into_inner())
}

/// Removes every active staging folder and the folders made for them (a signal's cleanup;
/// the process ends after it, with the writers held off: `hold_staging`).
pub fn discard_all_active() {
    std::mem::forget(STAGING_WRITES.write().unwrap_or_else(|e| e.into_inner()));
    let active = std::mem::take(&mut *lock_active());
    for a in active {
        discard(&a.staging);
        remove_empty(&a.created);
    }
}

/// SIGINT, SIGTERM and SIGHUP discard the active staging folders and end the process at
/// once with 128 + the signal (130, 143, 129), whatever it is doing. SIGXFSZ is ignored,
/// so a file-size limit is a write error with its one line instead of a silent kill.
pub fn install_signal_cleanup() -> Result<()> {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    // SAFETY: setting a signal's disposition to SIG_IGN has no preconditions.
    unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
    let mut signals = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP])
        .map_err(|e| Error::Output { path: "signal handler".into(), reason: e.to_string() })?;
    std::thread::Builder::new()
        .name("signal-cleanup".into())
        .spawn(move || {
            if let Some(sig) = signals.forever().next() {
                discard_all_active();
                // SAFETY: _exit ends the process without running atexit handlers, which
                // could wait on a GPU driver that another thread is inside.
                unsafe { libc::_exit(128 + sig) };
            }
        })
        .map_err(|e| Error::Output { path: "signal handler".into(), reason: e.to_string() })?;
    Ok(())
}

/// Streams `rows` as CSV under `header` into `path` (`dest` names it in errors), synced.
pub fn write_table(
    path: &Path,
    dest: &Path,
    header: &[String],
    rows: impl IntoIterator<Item = impl Serialize>,
) -> Result<()> {
    let out_err = |e: csv::Error| Error::Output { path: dest.to_path_buf(), reason: e.to_string() };
    let file = File::create(path).map_err(io_error("cannot write", dest))?;
    let mut w = csv::WriterBuilder::new().has_headers(false).from_writer(BufWriter::new(file));
    w.write_record(header).map_err(out_err)?;
    for row in rows {
        w.serialize(row).map_err(out_err)?;
    }
    let buffered = w.into_inner().map_err(|e| Error::Output { path: dest.to_path_buf(), reason: e.to_string() })?;
    let file = buffered.into_inner().map_err(|e| Error::Io {
        action: "cannot write",
        path: dest.to_path_buf(),
        cause: e.into_error(),
    })?;
    file.sync_all().map_err(io_error("cannot write", dest))
}

/// Syncs every file and folder under `dir`, the folders after their contents.
fn sync_tree(dir: &Path) -> Result<()> {
    let entries = std::fs::read_dir(dir).map_err(io_error("cannot read", dir))?;
    for entry in entries {
        let path = entry.map_err(io_error("cannot read", dir))?.path();
        if path.is_dir() {
            sync_tree(&path)?;
        } else {
            File::open(&path).and_then(|f| f.sync_all()).map_err(io_error("cannot write", &path))?;
        }
    }
    File::open(dir).and_then(|d| d.sync_all()).map_err(io_error("cannot write", dir))
}

/// Writes one file atomically (a temporary beside it, then a rename): for single files
/// that are not a result folder, such as the workgroup tuning cache.
pub fn write_file_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    let parent = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).map_err(io_error("cannot create folder", parent))?;
    let mut tmp =
        tempfile::Builder::new().prefix(".wingsweep-").tempfile_in(parent).map_err(io_error("cannot write", path))?;
    tmp.write_all(bytes).and_then(|()| tmp.as_file().sync_all()).map_err(io_error("cannot write", path))?;
    tmp.persist(path).map_err(|e| Error::Io {
        action: "cannot rename into",
        path: path.to_path_buf(),
        cause: e.error,
    })?;
    Ok(())
}

#[cfg(test)]
mod tests;
