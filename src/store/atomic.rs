//! A filesystem Zarr store whose every write is whole or absent: each value is written
//! under a temporary name beside its key, synced, and renamed onto the key. zarrs' own
//! filesystem store truncates and rewrites a file in place, so a process killed in a
//! write (a shard cancelled by Slurm, say) would leave a torn chunk that a later reader
//! decodes as garbage or an error. With this store it leaves the old value, or none, and
//! at worst a temporary file that `remove_temporaries` deletes.
//!
//! Reads, listings and erasures go to the filesystem store unchanged.

use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

use zarrs::filesystem::FilesystemStore;
use zarrs::storage::byte_range::ByteRangeIterator;
use zarrs::storage::{
    AtomicRenameStorageTraits, Bytes, ListableStorageTraits, MaybeBytesIterator, OffsetBytesIterator,
    ReadableStorageTraits, StorageError, StoreKey, StoreKeys, StoreKeysPrefixes, StorePrefix, WritableStorageTraits,
};

/// What a temporary file's name carries after its key's name.
pub const TEMPORARY_MARK: &str = ".wingsweep-tmp-";

static NEXT: AtomicU64 = AtomicU64::new(0);

/// The filesystem store, written by rename (module docs).
#[derive(Debug)]
pub struct AtomicStore {
    inner: FilesystemStore,
}

impl AtomicStore {
    pub fn new(dir: &Path) -> Result<Self, zarrs::filesystem::FilesystemStoreCreateError> {
        Ok(AtomicStore { inner: FilesystemStore::new(dir)? })
    }

    /// A name beside `key` that no other write of any process uses.
    fn temporary(key: &StoreKey) -> Result<StoreKey, StorageError> {
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        StoreKey::new(format!("{}{TEMPORARY_MARK}{}-{n}", key.as_str(), std::process::id()))
            .map_err(|e| StorageError::Other(e.to_string()))
    }
}

impl ReadableStorageTraits for AtomicStore {
    fn get_partial_many<'a>(
        &'a self,
        key: &StoreKey,
        byte_ranges: ByteRangeIterator<'a>,
    ) -> Result<MaybeBytesIterator<'a>, StorageError> {
        self.inner.get_partial_many(key, byte_ranges)
    }

    fn size_key(&self, key: &StoreKey) -> Result<Option<u64>, StorageError> {
        self.inner.size_key(key)
    }

    fn supports_get_partial(&self) -> bool {
        self.inner.supports_get_partial()
    }
}

impl WritableStorageTraits for AtomicStore {
    fn set(&self, key: &StoreKey, value: Bytes) -> Result<(), StorageError> {
        let tmp = Self::temporary(key)?;
        // The filesystem store syncs the file before it returns.
        self.inner.set(&tmp, value)?;
        self.inner.rename(&tmp, key).inspect_err(|_| {
            let _ = self.inner.erase(&tmp);
        })
    }

    /// A partial write is a read, a change and a whole write: still all or nothing.
    fn set_partial_many(&self, key: &StoreKey, offset_values: OffsetBytesIterator) -> Result<(), StorageError> {
        zarrs::storage::store_set_partial_many(self, key, offset_values)
    }

    fn erase(&self, key: &StoreKey) -> Result<(), StorageError> {
        self.inner.erase(key)
    }

    fn erase_prefix(&self, prefix: &StorePrefix) -> Result<(), StorageError> {
        self.inner.erase_prefix(prefix)
    }

    fn supports_set_partial(&self) -> bool {
        false
    }
}

impl ListableStorageTraits for AtomicStore {
    fn list(&self) -> Result<StoreKeys, StorageError> {
        self.inner.list()
    }

    fn list_prefix(&self, prefix: &StorePrefix) -> Result<StoreKeys, StorageError> {
        self.inner.list_prefix(prefix)
    }

    fn list_dir(&self, prefix: &StorePrefix) -> Result<StoreKeysPrefixes, StorageError> {
        self.inner.list_dir(prefix)
    }

    fn size_prefix(&self, prefix: &StorePrefix) -> Result<u64, StorageError> {
        self.inner.size_prefix(prefix)
    }
}

/// Deletes the temporary files a killed writer left under `dir` (no writer may be
/// running); returns how many.
pub fn remove_temporaries(dir: &Path) -> std::io::Result<usize> {
    let mut removed = 0;
    let mut pending = vec![dir.to_path_buf()];
    while let Some(d) = pending.pop() {
        for entry in std::fs::read_dir(&d)? {
            let entry = entry?;
            let path = entry.path();
            if entry.file_type()?.is_dir() {
                pending.push(path);
            } else if entry.file_name().to_string_lossy().contains(TEMPORARY_MARK) {
                std::fs::remove_file(&path)?;
                removed += 1;
            }
        }
    }
    Ok(removed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_write_replaces_the_value_whole_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let store = AtomicStore::new(dir.path()).unwrap();
        let key = StoreKey::new("a/c.0.1").unwrap();
        store.set(&key, Bytes::from_static(b"first value")).unwrap();
        store.set(&key, Bytes::from_static(b"second")).unwrap();
        assert_eq!(store.get(&key).unwrap().unwrap().as_ref(), b"second");
        store.set_partial_many(&key, Box::new([(2u64, Bytes::from_static(b"XY"))].into_iter())).unwrap();
        assert_eq!(store.get(&key).unwrap().unwrap().as_ref(), b"seXYnd");
        assert_eq!(remove_temporaries(dir.path()).unwrap(), 0);
        // A temporary a killed writer left is found and removed; the value stays.
        std::fs::write(dir.path().join(format!("a/c.0.1{TEMPORARY_MARK}1-0")), b"torn").unwrap();
        assert_eq!(remove_temporaries(dir.path()).unwrap(), 1);
        assert_eq!(store.get(&key).unwrap().unwrap().as_ref(), b"seXYnd");
    }
}
