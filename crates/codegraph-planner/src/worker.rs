//! The planner worker subprocess, and the host side that drives it.
//!
//! Why a subprocess: memory limits need monty's counting allocator installed as the *global*
//! allocator, which counts every allocation of the process and ends the process at its hard
//! ceiling. In the host (a server with images, websockets and other threads) that would count
//! the wrong things and could kill the robot's runtime; in a small worker process the count is
//! exactly the planner's, the ceiling only ends the worker, and `RLIMIT_AS` backs it up. The
//! worker also starts with an empty environment, so even a sandbox escape finds nothing.
//!
//! Protocol: one JSON object per line. Host -> worker: `{"load": {source, filename, limits}}`
//! then `{"step": GraphView}`...; worker -> host: `{"ok": ...}` or `{"err": PlannerError}`.

use crate::error::{PlannerError, Result};
use crate::runtime::{PlanStep, Planner, PlannerLimits};
use crate::view::GraphView;
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::io::{BufRead, BufReader, Read, Write};
use std::path::PathBuf;
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::time::Duration;

/// Longest protocol line accepted, in bytes (a graph view is a few KiB).
const MAX_LINE_BYTES: usize = 16 << 20;
/// Extra time the host waits beyond the planner's own time limit before killing the worker.
const HOST_GRACE: Duration = Duration::from_secs(2);

/// Borrowed when sent (the host serializes the caller's view, no copy), owned when received.
#[derive(Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum Request<'a> {
    Load {
        source: Cow<'a, str>,
        filename: Cow<'a, str>,
        limits: PlannerLimits,
    },
    Step(Cow<'a, GraphView>),
}

#[derive(Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum Response {
    Ok(Option<PlanStep>),
    Err(PlannerError),
}

/// How to start a worker process.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct WorkerCommand {
    /// The executable.
    pub program: PathBuf,
    /// Its arguments (e.g. `["planner-worker"]` for the `codegraph` binary).
    pub args: Vec<String>,
}

/// Serves the worker protocol on `input`/`output` until `input` closes. Called by the worker
/// binaries, whose global allocator is `monty_alloc::LimitedAllocator`.
pub fn serve_worker(input: impl Read, mut output: impl Write) -> std::io::Result<()> {
    let mut reader = BufReader::new(input);
    let mut planner: Option<Planner> = None;
    let mut line = String::new();
    loop {
        line.clear();
        let n = reader
            .by_ref()
            .take(MAX_LINE_BYTES as u64)
            .read_line(&mut line)?;
        if n == 0 {
            return Ok(());
        }
        let response = match serde_json::from_str::<Request>(&line) {
            Err(e) => Response::Err(PlannerError::Worker {
                reason: format!("bad request: {e}"),
            }),
            Ok(Request::Load {
                source,
                filename,
                limits,
            }) => {
                // Address-space backstop well above the soft limit (set once; it only tightens).
                let cap = limits
                    .max_memory_bytes
                    .saturating_mul(4)
                    .saturating_add(1 << 30);
                let _ = rlimit::setrlimit(rlimit::Resource::CORE, 0, 0);
                // A worker that cannot bound a planner's memory refuses to run one.
                match memory_limits_armed(cap) {
                    Err(reason) => Response::Err(PlannerError::Worker { reason }),
                    Ok(()) => match Planner::compile(&source, &filename, limits) {
                        Ok(p) => {
                            planner = Some(p);
                            Response::Ok(None)
                        }
                        Err(e) => Response::Err(e),
                    },
                }
            }
            Ok(Request::Step(view)) => match &planner {
                None => Response::Err(PlannerError::Worker {
                    reason: "step before load".into(),
                }),
                Some(p) => {
                    let max_memory = usize::try_from(p.limits().max_memory_bytes).ok();
                    // Arms the allocator's soft limit for this call (fails only when the
                    // binary does not use monty's allocator; then memory is not enforced).
                    let _ = monty_alloc::set_limit(max_memory, false);
                    let result = p.step(&view);
                    let _ = monty_alloc::set_limit(None, false);
                    match result {
                        Ok(step) => Response::Ok(Some(step)),
                        Err(e) => Response::Err(e),
                    }
                }
            },
        };
        let text = serde_json::to_string(&response).unwrap_or_else(|e| {
            format!(r#"{{"err":{{"error":"worker","reason":"cannot encode response: {e}"}}}}"#)
        });
        writeln!(output, "{text}")?;
        output.flush()?;
    }
}

/// Sets the address-space ceiling and checks that monty's counting allocator is this process's
/// global allocator; either failing means planner memory cannot be bounded here.
fn memory_limits_armed(address_space_bytes: u64) -> std::result::Result<(), String> {
    // The allocator first: a process without it (a test harness) must not get its address
    // space capped either.
    monty_alloc::set_limit(None, false).map_err(|e| {
        format!("refusing to run planners: {e}, so the planner memory limit cannot be enforced (use `codegraph planner-worker` or `codegraph-planner-worker`)")
    })?;
    rlimit::setrlimit(rlimit::Resource::AS, address_space_bytes, address_space_bytes).map_err(
        |e| format!("refusing to run planners: cannot set the address-space limit (RLIMIT_AS) to {address_space_bytes} bytes: {e}"),
    )
}

struct Running {
    child: Child,
    stdin: ChildStdin,
    lines: Receiver<std::io::Result<String>>,
}

impl Drop for Running {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A planner running in a worker subprocess; a worker that dies (memory ceiling, crash, hang)
/// is reported as a typed error and replaced at the next call.
pub struct WorkerPlanner {
    command: WorkerCommand,
    source: String,
    filename: String,
    limits: PlannerLimits,
    running: Option<Running>,
}

impl std::fmt::Debug for WorkerPlanner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WorkerPlanner")
            .field("command", &self.command)
            .field("filename", &self.filename)
            .finish_non_exhaustive()
    }
}

impl WorkerPlanner {
    /// Starts a worker and compiles the planner in it (compile errors surface here).
    pub fn spawn(
        command: WorkerCommand,
        source: &str,
        filename: &str,
        limits: PlannerLimits,
    ) -> Result<Self> {
        limits.validate()?;
        let mut planner = Self {
            command,
            source: source.to_owned(),
            filename: filename.to_owned(),
            limits,
            running: None,
        };
        planner.ensure_running()?;
        Ok(planner)
    }

    /// The worker's process id, while one runs.
    pub fn worker_pid(&self) -> Option<u32> {
        self.running.as_ref().map(|r| r.child.id())
    }

    /// Calls `policy(graph)` in the worker.
    pub fn step(&mut self, view: &GraphView) -> Result<PlanStep> {
        self.ensure_running()?;
        match self.request(&Request::Step(Cow::Borrowed(view)))? {
            Response::Ok(Some(step)) => Ok(step),
            Response::Ok(None) => Err(PlannerError::Worker {
                reason: "empty step response".into(),
            }),
            Response::Err(e) => Err(e),
        }
    }

    fn ensure_running(&mut self) -> Result<()> {
        if self.running.is_some() {
            return Ok(());
        }
        let mut child = Command::new(&self.command.program)
            .args(&self.command.args)
            .env_clear()
            .current_dir(std::env::temp_dir())
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .map_err(|e| PlannerError::Worker {
                reason: format!("cannot start `{}`: {e}", self.command.program.display()),
            })?;
        let (Some(stdin), Some(stdout)) = (child.stdin.take(), child.stdout.take()) else {
            return Err(PlannerError::Worker {
                reason: "worker pipes unavailable".into(),
            });
        };
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            let mut reader = BufReader::new(stdout);
            loop {
                let mut line = String::new();
                match reader
                    .by_ref()
                    .take(MAX_LINE_BYTES as u64)
                    .read_line(&mut line)
                {
                    Ok(0) => return,
                    Ok(_) => {
                        if tx.send(Ok(line)).is_err() {
                            return;
                        }
                    }
                    Err(e) => {
                        let _ = tx.send(Err(e));
                        return;
                    }
                }
            }
        });
        self.running = Some(Running {
            child,
            stdin,
            lines: rx,
        });
        let (source, filename) = (self.source.clone(), self.filename.clone());
        let load = Request::Load {
            source: Cow::Borrowed(&source),
            filename: Cow::Borrowed(&filename),
            limits: self.limits.clone(),
        };
        match self.request(&load)? {
            Response::Ok(_) => Ok(()),
            Response::Err(e) => {
                self.running = None;
                Err(e)
            }
        }
    }

    /// Sends one request and waits for its response; kills and forgets the worker on failure.
    fn request(&mut self, request: &Request<'_>) -> Result<Response> {
        let budget = Duration::from_millis(self.limits.time_ms) + HOST_GRACE;
        let Some(running) = self.running.as_mut() else {
            return Err(PlannerError::Worker {
                reason: "worker not running".into(),
            });
        };
        let text = serde_json::to_string(request).map_err(|e| PlannerError::Worker {
            reason: e.to_string(),
        })?;
        let sent = writeln!(running.stdin, "{text}").and_then(|()| running.stdin.flush());
        let received = match sent {
            Ok(()) => running.lines.recv_timeout(budget),
            Err(_) => Err(RecvTimeoutError::Disconnected),
        };
        let outcome = match received {
            Ok(Ok(line)) => {
                serde_json::from_str::<Response>(&line).map_err(|e| PlannerError::Worker {
                    reason: format!("unreadable worker response: {e}"),
                })
            }
            Ok(Err(e)) => Err(PlannerError::Worker {
                reason: format!("reading from the worker: {e}"),
            }),
            Err(RecvTimeoutError::Timeout) => Err(PlannerError::Timeout {
                limit_ms: self.limits.time_ms,
                traceback: format!("the worker did not answer within {budget:?} and was killed"),
            }),
            Err(RecvTimeoutError::Disconnected) => Err(self.death()),
        };
        if outcome.is_err() {
            self.running = None; // Drop kills and reaps it.
        }
        outcome
    }

    /// Why the worker went away.
    fn death(&mut self) -> PlannerError {
        let status = self.running.as_mut().and_then(|r| r.child.wait().ok());
        // An allocation refused by RLIMIT_AS ends a Rust process with SIGABRT: that is the
        // planner's memory, not a broken worker.
        #[cfg(unix)]
        let aborted = {
            use std::os::unix::process::ExitStatusExt;
            status.and_then(|s| s.signal()) == Some(6)
        };
        #[cfg(not(unix))]
        let aborted = false;
        if aborted {
            return PlannerError::Memory {
                limit_bytes: self.limits.max_memory_bytes,
                traceback:
                    "the worker ran out of address space (its RLIMIT_AS backstop) and aborted"
                        .into(),
            };
        }
        match status.and_then(|s| s.code()) {
            Some(monty_types::OOM_EXIT_CODE) => PlannerError::Memory {
                limit_bytes: self.limits.max_memory_bytes,
                traceback: "the worker reached its hard memory ceiling and was stopped".into(),
            },
            _ => PlannerError::Worker {
                reason: format!(
                    "the worker exited ({})",
                    status.map_or_else(|| "unknown status".into(), |s| s.to_string())
                ),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_worker_without_the_counting_allocator_refuses_to_load() {
        // This test binary uses the system allocator, as a misbuilt worker would.
        let load = serde_json::json!({"load": {"source": "def policy(graph):\n    return ('done', [])\n", "filename": "p.py", "limits": PlannerLimits::default()}});
        let mut out = Vec::new();
        serve_worker(format!("{load}\n").as_bytes(), &mut out).unwrap_or_else(|e| panic!("{e}"));
        let text = String::from_utf8_lossy(&out);
        assert!(text.contains("refusing to run planners"), "{text}");
        assert!(
            text.contains("not installed as the global allocator"),
            "{text}"
        );
    }
}
