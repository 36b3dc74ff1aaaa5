//! A planner session: one planner driving one task, with its task memory snapshotted after
//! every step, so a runtime that crashed resumes without repeating completed subtasks.

use crate::error::{PlannerError, Result};
use crate::runtime::{PlanStep, Planner, PlannerLimits};
use crate::view::GraphView;
use crate::worker::{WorkerCommand, WorkerPlanner};
use codegraph_core::{ObjectId, SemanticGraph};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The `schema` of snapshot files this build reads and writes.
pub const SNAPSHOT_SCHEMA: &str = "codegraph.planner-snapshot/v1";

/// Where `policy(graph)` runs: in this process, or in a worker subprocess.
#[derive(Debug)]
pub enum PlannerBackend {
    /// In-process: time, recursion and output limits; memory is not bounded.
    InProcess(Box<Planner>),
    /// Worker subprocess: all limits, crash isolation.
    Worker(WorkerPlanner),
}

/// Anything that answers `policy(graph)`: an in-process planner, a worker, a backend.
pub trait PolicyStep {
    /// One `policy(graph)` call.
    fn policy_step(&mut self, view: &GraphView) -> Result<PlanStep>;
}

impl PolicyStep for Planner {
    fn policy_step(&mut self, view: &GraphView) -> Result<PlanStep> {
        self.step(view)
    }
}

impl PolicyStep for WorkerPlanner {
    fn policy_step(&mut self, view: &GraphView) -> Result<PlanStep> {
        self.step(view)
    }
}

impl PolicyStep for PlannerBackend {
    fn policy_step(&mut self, view: &GraphView) -> Result<PlanStep> {
        self.step(view)
    }
}

impl PlannerBackend {
    /// Compiles `source` in the sandbox `worker` subprocess when one is given (recommended for
    /// untrusted code), else in this process; compile errors surface here either way.
    pub fn start(
        worker: Option<WorkerCommand>,
        source: &str,
        filename: &str,
        limits: PlannerLimits,
    ) -> Result<Self> {
        Ok(match worker {
            Some(command) => Self::Worker(WorkerPlanner::spawn(command, source, filename, limits)?),
            None => Self::InProcess(Box::new(Planner::compile(source, filename, limits)?)),
        })
    }

    /// One `policy(graph)` call.
    pub fn step(&mut self, view: &GraphView) -> Result<PlanStep> {
        match self {
            Self::InProcess(p) => p.step(view),
            Self::Worker(w) => w.step(view),
        }
    }
}

/// What persists of a planner between steps.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerSnapshot {
    /// Always [`SNAPSHOT_SCHEMA`].
    pub schema: String,
    /// Fingerprint of the planner source (a resumed session must run the same planner).
    pub planner_fingerprint: String,
    /// Steps taken so far.
    pub steps: u64,
    /// `graph.task_memory` after the last step.
    pub task_memory: Vec<serde_json::Value>,
    /// The last step's output.
    pub last: Option<PlanStep>,
}

/// FNV-1a (64-bit) of the source: identifies a planner version, not a security digest.
pub fn fingerprint(source: &str) -> String {
    format!(
        "fnv1a64:{:016x}",
        codegraph_core::fnv1a64(source.as_bytes())
    )
}

impl PlannerSnapshot {
    /// Reads a snapshot; `Ok(None)` when the file does not exist.
    pub fn load(path: &Path) -> Result<Option<Self>> {
        let err = |reason: String| PlannerError::Snapshot {
            path: path.display().to_string(),
            reason,
        };
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(err(e.to_string())),
        };
        let snapshot: Self = serde_json::from_str(&text).map_err(|e| err(e.to_string()))?;
        if snapshot.schema != SNAPSHOT_SCHEMA {
            return Err(err(format!(
                "schema `{}`, expected `{SNAPSHOT_SCHEMA}`",
                snapshot.schema
            )));
        }
        Ok(Some(snapshot))
    }

    /// Writes atomically: a temporary file in the same directory, synced, then renamed over.
    pub fn save(&self, path: &Path) -> Result<()> {
        let err = |reason: String| PlannerError::Snapshot {
            path: path.display().to_string(),
            reason,
        };
        let text = serde_json::to_string_pretty(self).map_err(|e| err(e.to_string()))?;
        write_atomically(path, text.as_bytes()).map_err(|e| err(e.to_string()))
    }
}

/// Writes `bytes` to `path` so that a reader (or a process killed midway) sees the old file or
/// the new one, never half: a temporary file beside it, synced, then renamed over. The
/// temporary file has a name of its own (`PATH.<pid>.<n>.tmp`) and is created exclusively, so
/// a file or symlink planted at any name is never written through, and two writers of one
/// path never rename each other's half-written file (the last rename wins). It is removed if
/// any step fails. (Planner snapshots and serve's task states are written this way.)
pub fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write;
    use std::sync::atomic::{AtomicU64, Ordering};
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(format!(
        ".{}.{}.tmp",
        std::process::id(),
        NEXT.fetch_add(1, Ordering::Relaxed)
    ));
    let tmp = PathBuf::from(tmp);
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&tmp)?;
    let written = f
        .write_all(bytes)
        .and_then(|()| f.sync_all())
        .and_then(|()| std::fs::rename(&tmp, path));
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

/// A planner plus its persisted state.
#[derive(Debug)]
pub struct PlannerSession {
    backend: PlannerBackend,
    snapshot_path: Option<PathBuf>,
    snapshot: PlannerSnapshot,
}

impl PlannerSession {
    /// A session for the planner whose source is `source`; with a `snapshot_path`, resumes from
    /// it when it exists (refusing a snapshot of another planner) and saves after every step.
    pub fn new(
        backend: PlannerBackend,
        source: &str,
        snapshot_path: Option<PathBuf>,
    ) -> Result<Self> {
        let existing = match &snapshot_path {
            Some(path) => PlannerSnapshot::load(path)?,
            None => None,
        };
        let where_ = snapshot_path
            .as_ref()
            .map(|p| p.display().to_string())
            .unwrap_or_default();
        let snapshot = match existing {
            Some(s) => checked(s, source, &where_)?,
            None => PlannerSnapshot {
                schema: SNAPSHOT_SCHEMA.to_owned(),
                planner_fingerprint: fingerprint(source),
                steps: 0,
                task_memory: Vec::new(),
                last: None,
            },
        };
        Ok(Self {
            backend,
            snapshot_path,
            snapshot,
        })
    }

    /// A session that continues from `snapshot` (kept by its caller, e.g. in serve's state
    /// directory); refuses a snapshot of another planner or schema.
    pub fn resume(
        backend: PlannerBackend,
        source: &str,
        snapshot: PlannerSnapshot,
    ) -> Result<Self> {
        Ok(Self {
            backend,
            snapshot_path: None,
            snapshot: checked(snapshot, source, "the resumed session")?,
        })
    }

    /// Forgets the task memory and the last step (the planner binds its roles again at the
    /// next step), e.g. when an object it may have bound no longer exists; saves.
    pub fn reset_memory(&mut self) -> Result<()> {
        self.snapshot.task_memory.clear();
        self.snapshot.last = None;
        if let Some(path) = &self.snapshot_path {
            self.snapshot.save(path)?;
        }
        Ok(())
    }

    /// Goes back to an earlier snapshot of this session (a step its caller undid); saves. A
    /// snapshot of another planner is refused.
    pub fn rewind(&mut self, snapshot: PlannerSnapshot) -> Result<()> {
        if snapshot.planner_fingerprint != self.snapshot.planner_fingerprint {
            return Err(PlannerError::Snapshot {
                path: String::new(),
                reason: "a snapshot of another planner".into(),
            });
        }
        self.snapshot = snapshot;
        if let Some(path) = &self.snapshot_path {
            self.snapshot.save(path)?;
        }
        Ok(())
    }

    /// Follows the tracker's merges (`UpdateReport::merged`, `(retired, survivor)` pairs):
    /// the task memory and the last step name each survivor wherever they named the retired
    /// node ([`codegraph_core::rename_in_memory`]); saves.
    pub fn rename_in_memory(&mut self, merged: &[(ObjectId, ObjectId)]) -> Result<()> {
        if merged.is_empty() {
            return Ok(());
        }
        for (retired, survivor) in merged {
            codegraph_core::rename_in_memory(&mut self.snapshot.task_memory, retired, survivor);
            if let Some(last) = &mut self.snapshot.last {
                codegraph_core::rename_in_memory(&mut last.task_memory, retired, survivor);
                for id in &mut last.relevant {
                    if id == retired {
                        id.clone_from(survivor);
                    }
                }
            }
        }
        if let Some(path) = &self.snapshot_path {
            self.snapshot.save(path)?;
        }
        Ok(())
    }

    /// The persisted state.
    pub fn snapshot(&self) -> &PlannerSnapshot {
        &self.snapshot
    }

    /// Plans one step on `view` (its `task_memory` is replaced by the session's), then saves.
    pub fn step_view(&mut self, mut view: GraphView) -> Result<PlanStep> {
        view.task_memory = self.snapshot.task_memory.clone();
        let step = self.backend.step(&view)?;
        self.snapshot.steps += 1;
        self.snapshot.task_memory.clone_from(&step.task_memory);
        self.snapshot.last = Some(step.clone());
        if let Some(path) = &self.snapshot_path {
            self.snapshot.save(path)?;
        }
        Ok(step)
    }

    /// Plans one step on the graph and writes the task memory back into it.
    pub fn step(&mut self, graph: &mut SemanticGraph) -> Result<PlanStep> {
        let step = self.step_view(GraphView::of(graph))?;
        graph.task_memory.clone_from(&step.task_memory);
        Ok(step)
    }
}

/// `snapshot` if it belongs to the planner `source` and this build's schema.
fn checked(snapshot: PlannerSnapshot, source: &str, path: &str) -> Result<PlannerSnapshot> {
    let planner_fingerprint = fingerprint(source);
    if snapshot.schema != SNAPSHOT_SCHEMA {
        return Err(PlannerError::Snapshot {
            path: path.to_owned(),
            reason: format!("schema `{}`, expected `{SNAPSHOT_SCHEMA}`", snapshot.schema),
        });
    }
    if snapshot.planner_fingerprint != planner_fingerprint {
        return Err(PlannerError::Snapshot {
            path: path.to_owned(),
            reason: format!(
                "it was written by another planner ({}, this one is {planner_fingerprint}); delete it to start over",
                snapshot.planner_fingerprint
            ),
        });
    }
    Ok(snapshot)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fingerprints_are_stable_and_distinct() {
        assert_eq!(fingerprint(""), "fnv1a64:cbf29ce484222325");
        assert_ne!(fingerprint("a"), fingerprint("b"));
    }

    #[test]
    fn an_atomic_write_never_writes_through_a_planted_file_and_writers_do_not_collide() {
        let dir = std::env::temp_dir().join(format!("codegraph-atomic-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("state.json");
        let victim = dir.join("victim");
        std::fs::write(&victim, "precious").unwrap();
        // A symlink planted where a fixed temporary name would be.
        std::os::unix::fs::symlink(&victim, dir.join("state.json.tmp")).unwrap();
        write_atomically(&path, b"new").unwrap();
        assert_eq!(std::fs::read_to_string(&victim).unwrap(), "precious");
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "new");
        assert!(!std::fs::symlink_metadata(&path).unwrap().is_symlink());
        // Two writers of one path, many times: every write succeeds, the file is whole.
        let writers: Vec<_> = ["a", "b"]
            .into_iter()
            .map(|w| {
                let path = path.clone();
                std::thread::spawn(move || {
                    for _ in 0..200 {
                        write_atomically(&path, w.repeat(1000).as_bytes()).unwrap();
                    }
                })
            })
            .collect();
        for w in writers {
            w.join().unwrap();
        }
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text == "a".repeat(1000) || text == "b".repeat(1000));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
