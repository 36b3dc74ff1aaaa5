//! `codegraph serve --state-dir`: crash-safe tasks (copper-rs freeze/thaw). After every
//! request, a task with an episode id is written to `DIR/task-<hash>.json` (temporary file,
//! fsync, rename: a reader sees the old state or the new one, never half). After `kill -9` and a
//! restart, the robot's next request with the same episode id and prompt thaws it: same step,
//! same graph, same task memory, so no finished subtask is issued again.
//!
//! Bounds: a file older than `ttl` is never resumed and is deleted (at startup and when met);
//! when the directory's task files exceed `max_bytes`, the oldest others are deleted. A task
//! that the planner finished is deleted at once. A state that cannot be resumed (unreadable,
//! or written by another planner) is not deleted but renamed to `...json.rejected`.
//!
//! Every read is bounded: only a regular file is read (a symlink, a FIFO, a device or a
//! directory at a task's path is set aside unread, opened without following links and
//! without blocking), and only up to [`MAX_STATE_FILE_BYTES`]; a bigger one is set aside.

use crate::error::{Result, ServeError};
use codegraph_core::{fnv1a64, ObjectId, TrackerState};
use codegraph_planner::PlannerSnapshot;
use codegraph_policy::Value;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, PoisonError};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// Largest task state read back; a bigger file is set aside unread (a real one is a few
/// hundred KiB: the graph's masks as RLE, the planner's memory).
pub const MAX_STATE_FILE_BYTES: u64 = 64 << 20;

/// A temporary state file (`task-<hash>.json.<pid>.<n>.tmp`) older than this is a leftover of
/// a writer that died between creating and renaming it, and is deleted at startup; a live
/// writer renames its own within milliseconds.
pub const STALE_TMP_SECS: u64 = 600;

/// The `schema` of a task state file this build reads and writes.
pub const TASK_STATE_SCHEMA: &str = "codegraph.serve-task/v1";

/// Where and how long task states are kept.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct StateDirConfig {
    /// The directory (created if missing).
    pub dir: PathBuf,
    /// A state not written for this long is expired. Default 24 h.
    pub ttl: Duration,
    /// Most bytes of task files; past it the oldest go. Default 1 GiB.
    pub max_bytes: u64,
}

impl StateDirConfig {
    /// Defaults for `dir`.
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Self {
            dir: dir.into(),
            ttl: Duration::from_hours(24),
            max_bytes: 1 << 30,
        }
    }
}

/// One task, frozen.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct TaskFile {
    pub(crate) schema: String,
    pub(crate) saved_unix_ms: u64,
    pub(crate) instruction: String,
    /// The request's `codegraph/episode`: a JSON string or integer.
    pub(crate) episode: serde_json::Value,
    pub(crate) planner_file: String,
    pub(crate) planner_source: String,
    pub(crate) tracker: TrackerState,
    pub(crate) planner: PlannerSnapshot,
    pub(crate) last_subtask: String,
    pub(crate) last_relevant: Vec<ObjectId>,
    /// The task's relevance rule (the instruction rule with the labels its first frame told
    /// apart, or what a VLM picked); absent in older files: the instruction rule.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) relevance: Option<codegraph_perception::Relevance>,
    /// Unique to this write ([`fresh_write_id`]): a copy of the task parked in memory that
    /// remembers the id of its last write knows whether the file is still that write or a newer
    /// one of another serve sharing the directory. 0 in files of older builds.
    #[serde(default)]
    pub(crate) write_id: u64,
}

/// An id no other write of any process is likely to share: this process, a counter and the
/// clock, hashed.
pub(crate) fn fresh_write_id() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let nanos = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let mut bytes = Vec::with_capacity(28);
    bytes.extend_from_slice(&std::process::id().to_le_bytes());
    bytes.extend_from_slice(&NEXT.fetch_add(1, Ordering::Relaxed).to_le_bytes());
    bytes.extend_from_slice(&nanos.to_le_bytes());
    fnv1a64(&bytes).max(1)
}

/// The episode id as JSON (`None` for values that cannot be episode ids).
pub(crate) fn episode_json(episode: &Value) -> Option<serde_json::Value> {
    match episode {
        Value::Str(s) => Some(serde_json::Value::from(s.as_str())),
        Value::Int(i) => Some(serde_json::Value::from(*i)),
        _ => None,
    }
}

fn unix_ms(t: SystemTime) -> u64 {
    t.duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_millis()).unwrap_or(u64::MAX))
}

/// The task states of one directory, with a byte count kept in memory.
#[derive(Debug)]
pub(crate) struct StateStore {
    config: StateDirConfig,
    /// File -> (bytes, written at, unix ms).
    files: Mutex<BTreeMap<PathBuf, (u64, u64)>>,
}

impl StateStore {
    /// Opens (creating) the directory, deletes expired states and enforces the byte bound.
    pub(crate) fn open(config: StateDirConfig) -> Result<Self> {
        let err = |e: std::io::Error| state_error(&config.dir, &e.to_string());
        std::fs::create_dir_all(&config.dir).map_err(err)?;
        let mut files = BTreeMap::new();
        for entry in std::fs::read_dir(&config.dir).map_err(err)? {
            let Ok(entry) = entry else { continue };
            let path = entry.path();
            let name = entry.file_name().to_string_lossy().into_owned();
            let Ok(meta) = entry.metadata() else { continue };
            if name.starts_with("task-")
                && path.extension().is_some_and(|x| x == "tmp")
                && meta.is_file()
            {
                let age = meta.modified().ok().and_then(|t| t.elapsed().ok());
                if age.is_some_and(|a| a.as_secs() > STALE_TMP_SECS) {
                    tracing::info!("deleting the leftover temporary file {}", path.display());
                    let _ = std::fs::remove_file(&path);
                }
                continue;
            }
            let is_task = name.starts_with("task-")
                && path
                    .extension()
                    .is_some_and(|x| x.eq_ignore_ascii_case("json"));
            if !is_task {
                continue;
            }
            let written = meta.modified().map_or(0, unix_ms);
            files.insert(path, (meta.len(), written));
        }
        let store = Self {
            config,
            files: Mutex::new(files),
        };
        store.enforce(None);
        Ok(store)
    }

    fn path_for(&self, instruction: &str, episode: &serde_json::Value) -> PathBuf {
        let key = format!("{instruction}\0{episode}");
        self.config
            .dir
            .join(format!("task-{:016x}.json", fnv1a64(key.as_bytes())))
    }

    /// Writes a task's state atomically, then enforces the bounds (never deleting this one).
    pub(crate) fn save(&self, task: &TaskFile) -> Result<()> {
        let path = self.path_for(&task.instruction, &task.episode);
        let text = serde_json::to_vec(task)
            .map_err(|e| state_error(&path, &format!("cannot encode: {e}")))?;
        codegraph_planner::write_atomically(&path, &text)
            .map_err(|e| state_error(&path, &e.to_string()))?;
        self.files
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .insert(path.clone(), (text.len() as u64, task.saved_unix_ms));
        self.enforce(Some(&path));
        Ok(())
    }

    /// The saved state of this task, if there is one that is not expired and reads back.
    pub(crate) fn load(&self, instruction: &str, episode: &serde_json::Value) -> Option<TaskFile> {
        let path = self.path_for(instruction, episode);
        let text = match read_bounded(&path) {
            Ok(Some(t)) => t,
            Ok(None) => return None,
            Err(Unreadable::Io(e)) => {
                tracing::warn!("cannot read the task state {}: {e}", path.display());
                return None;
            }
            Err(Unreadable::Unusable(why)) => {
                tracing::warn!("the task state {} is {why}", path.display());
                self.set_aside(&path);
                return None;
            }
        };
        let task: TaskFile = match serde_json::from_slice(&text) {
            Ok(t) => t,
            Err(e) => {
                tracing::warn!("the task state {} is unreadable ({e})", path.display());
                self.set_aside(&path);
                return None;
            }
        };
        if task.schema != TASK_STATE_SCHEMA
            || task.instruction != instruction
            || &task.episode != episode
        {
            tracing::warn!(
                "the task state {} is of another schema or task; starting over",
                path.display()
            );
            return None;
        }
        if self.expired(task.saved_unix_ms) {
            tracing::info!("the task state {} expired", path.display());
            self.delete(&path);
            return None;
        }
        Some(task)
    }

    /// Deletes a task's state (it finished, or its robot reset it).
    pub(crate) fn remove(&self, instruction: &str, episode: &serde_json::Value) {
        let path = self.path_for(instruction, episode);
        self.delete(&path);
    }

    /// Keeps a task's state that cannot be resumed (damaged, or of another planner) as
    /// `task-<hash>.json.rejected` for the operator, out of the way of the task that starts
    /// over (one per task; a later rejection replaces it).
    pub(crate) fn reject(&self, instruction: &str, episode: &serde_json::Value) {
        let path = self.path_for(instruction, episode);
        self.set_aside(&path);
    }

    fn set_aside(&self, path: &Path) {
        let mut aside = path.as_os_str().to_owned();
        aside.push(".rejected");
        match std::fs::rename(path, &aside) {
            Ok(()) => tracing::warn!(
                "kept it as {}; the task starts over",
                Path::new(&aside).display()
            ),
            Err(e) => tracing::warn!("cannot set {} aside: {e}", path.display()),
        }
        self.files
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .remove(path);
    }

    fn delete(&self, path: &Path) {
        let _ = std::fs::remove_file(path);
        self.files
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .remove(path);
    }

    fn expired(&self, saved_unix_ms: u64) -> bool {
        let age_ms = unix_ms(SystemTime::now()).saturating_sub(saved_unix_ms);
        u128::from(age_ms) > self.config.ttl.as_millis()
    }

    /// Deletes expired files, then the oldest until the total fits (`keep` is never deleted).
    fn enforce(&self, keep: Option<&Path>) {
        let mut files = self.files.lock().unwrap_or_else(PoisonError::into_inner);
        let expired: Vec<PathBuf> = files
            .iter()
            .filter(|(p, (_, t))| Some(p.as_path()) != keep && self.expired(*t))
            .map(|(p, _)| p.clone())
            .collect();
        for p in expired {
            let _ = std::fs::remove_file(&p);
            files.remove(&p);
        }
        let mut total: u64 = files.values().map(|(n, _)| n).sum();
        if total <= self.config.max_bytes {
            return;
        }
        let mut by_age: Vec<(u64, PathBuf, u64)> = files
            .iter()
            .filter(|(p, _)| Some(p.as_path()) != keep)
            .map(|(p, (n, t))| (*t, p.clone(), *n))
            .collect();
        by_age.sort();
        for (_, p, n) in by_age {
            if total <= self.config.max_bytes {
                break;
            }
            tracing::warn!(
                "the state directory is over its {} bytes: deleting the oldest task state {}",
                self.config.max_bytes,
                p.display()
            );
            let _ = std::fs::remove_file(&p);
            files.remove(&p);
            total = total.saturating_sub(n);
        }
    }
}

/// Why a task state was not read.
enum Unreadable {
    /// The file system said no (permissions, I/O).
    Io(std::io::Error),
    /// What is there is no task state this store would read: set it aside.
    Unusable(String),
}

/// The bytes of the regular file at `path` (`None`: nothing there), never following a
/// symlink, never blocking on a FIFO, never reading past [`MAX_STATE_FILE_BYTES`].
fn read_bounded(path: &Path) -> std::result::Result<Option<Vec<u8>>, Unreadable> {
    use std::io::Read;
    use std::os::unix::fs::OpenOptionsExt;
    let regular = |meta: &std::fs::Metadata| {
        if !meta.file_type().is_file() {
            return Err(Unreadable::Unusable(format!(
                "not a regular file ({:?})",
                meta.file_type()
            )));
        }
        if meta.len() > MAX_STATE_FILE_BYTES {
            return Err(Unreadable::Unusable(format!(
                "{} bytes, more than the {MAX_STATE_FILE_BYTES} a task state may have",
                meta.len()
            )));
        }
        Ok(())
    };
    match std::fs::symlink_metadata(path) {
        Ok(meta) => regular(&meta)?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(Unreadable::Io(e)),
    }
    // Checked again on the open file: what is at the path may have changed since.
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NOFOLLOW | libc::O_NONBLOCK)
        .open(path)
        .map_err(|e| match e.raw_os_error() {
            Some(libc::ELOOP) => Unreadable::Unusable("a symlink".into()),
            _ => Unreadable::Io(e),
        })?;
    regular(&file.metadata().map_err(Unreadable::Io)?)?;
    let mut text = Vec::new();
    file.take(MAX_STATE_FILE_BYTES + 1)
        .read_to_end(&mut text)
        .map_err(Unreadable::Io)?;
    if text.len() as u64 > MAX_STATE_FILE_BYTES {
        return Err(Unreadable::Unusable("growing past the bound".into()));
    }
    Ok(Some(text))
}

/// Whether a planner the synthesis cache `dir` holds (a `.py` file of at most 1 MiB, among its
/// first 10 000 entries) has exactly `source`: synthesis writes only verified planners there.
pub(crate) fn in_synth_cache(dir: &std::path::Path, source: &str) -> bool {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return false;
    };
    entries.take(10_000).flatten().any(|entry| {
        let path = entry.path();
        let small_file = entry
            .metadata()
            .is_ok_and(|m| m.is_file() && m.len() == source.len() as u64 && m.len() <= 1 << 20);
        small_file
            && path.extension().is_some_and(|x| x == "py")
            && std::fs::read(&path).is_ok_and(|bytes| bytes == source.as_bytes())
    })
}

fn state_error(path: &Path, reason: &str) -> ServeError {
    ServeError::State {
        path: path.display().to_string(),
        reason: reason.to_owned(),
    }
}

/// Now, in unix milliseconds.
pub(crate) fn now_unix_ms() -> u64 {
    unix_ms(SystemTime::now())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// A fresh directory under the system temp dir, removed at the end.
    struct Dir(PathBuf);

    impl Dir {
        fn new(name: &str) -> Self {
            let dir = std::env::temp_dir().join(format!(
                "codegraph-state-{name}-{}-{}",
                std::process::id(),
                now_unix_ms()
            ));
            std::fs::create_dir_all(&dir).unwrap();
            Self(dir)
        }

        /// A task file of `bytes` bytes last written `age` ago.
        fn file(&self, name: &str, bytes: usize, age: Duration) -> PathBuf {
            let path = self.0.join(name);
            std::fs::write(&path, vec![b' '; bytes]).unwrap();
            let f = std::fs::File::options().write(true).open(&path).unwrap();
            f.set_modified(SystemTime::now() - age).unwrap();
            path
        }
    }

    impl Drop for Dir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    #[test]
    fn expired_states_and_the_oldest_past_the_byte_bound_are_deleted() {
        let dir = Dir::new("bounds");
        let hour = Duration::from_hours(1);
        let expired = dir.file("task-0000000000000001.json", 10, 30 * hour);
        let oldest = dir.file("task-0000000000000002.json", 100, 3 * hour);
        let middle = dir.file("task-0000000000000003.json", 100, 2 * hour);
        let newest = dir.file("task-0000000000000004.json", 100, hour);
        let other = dir.file("notes.txt", 1000, 100 * hour);
        // A writer killed between creating its temporary file and renaming it left these.
        let stale_tmp = dir.file("task-0000000000000004.json.77.0.tmp", 10, hour);
        let live_tmp = dir.file("task-0000000000000004.json.78.0.tmp", 10, Duration::ZERO);
        let store = StateStore::open(StateDirConfig {
            dir: dir.0.clone(),
            ttl: Duration::from_hours(24),
            max_bytes: 250,
        })
        .unwrap();
        assert!(!expired.exists(), "older than the TTL");
        assert!(!oldest.exists(), "300 bytes > 250: the oldest goes");
        assert!(middle.exists() && newest.exists());
        assert!(
            other.exists(),
            "files that are not task states are left alone"
        );
        assert_eq!(store.files.lock().unwrap().len(), 2);
        assert!(!stale_tmp.exists(), "a leftover temporary file is deleted");
        assert!(live_tmp.exists(), "a writer may still rename a fresh one");
    }

    #[test]
    fn a_state_that_is_no_regular_file_or_too_big_is_set_aside_unread() {
        let dir = Dir::new("hostile");
        let store = StateStore::open(StateDirConfig::new(&dir.0)).unwrap();
        let episode = serde_json::json!("e");
        let path = store.path_for("task", &episode);
        let aside = dir.0.join(format!(
            "{}.rejected",
            path.file_name().unwrap().to_string_lossy()
        ));
        let set_aside = |what: &str| {
            // Reading any of these whole would block forever or exhaust memory.
            assert!(store.load("task", &episode).is_none(), "{what}");
            assert!(
                std::fs::symlink_metadata(&aside).is_ok() && !path.exists(),
                "{what} is set aside"
            );
            if aside.is_dir() {
                std::fs::remove_dir(&aside).unwrap();
            } else {
                std::fs::remove_file(&aside).unwrap();
            }
        };
        let made = std::process::Command::new("mkfifo")
            .arg(&path)
            .status()
            .unwrap();
        assert!(made.success());
        set_aside("a FIFO");
        std::os::unix::fs::symlink("/dev/zero", &path).unwrap();
        set_aside("a symlink to /dev/zero");
        std::fs::create_dir(&path).unwrap();
        set_aside("a directory");
        let big = std::fs::File::create(&path).unwrap();
        big.set_len(MAX_STATE_FILE_BYTES + 1).unwrap(); // sparse: nothing is written
        set_aside("a file past the bound");
        assert!(store.load("task", &episode).is_none(), "nothing there");
    }

    #[test]
    fn an_unusable_directory_is_an_error_at_open() {
        let dir = Dir::new("unusable");
        let file = dir.file("not-a-dir", 1, Duration::ZERO);
        let err = StateStore::open(StateDirConfig::new(&file)).unwrap_err();
        assert!(err.to_string().starts_with("task state "), "{err}");
    }
}
