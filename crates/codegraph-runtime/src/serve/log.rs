//! `codegraph serve --log-dir`: per connection, a JSON-lines log (one line per request: the
//! graph, the planner's output, task memory, timings) and, whenever the subtask changes, a PNG
//! of each masked view: what the VLA was shown. A failing disk is reported once on stderr and
//! never stops the robot.

use super::ViewKeys;
use codegraph_core::SemanticGraph;
use codegraph_planner::PlanStep;
use codegraph_policy::Value;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The log of one connection.
#[derive(Debug)]
pub(super) struct ConnectionLog {
    dir: PathBuf,
    connection: u64,
    file: Option<std::io::BufWriter<std::fs::File>>,
    failed: bool,
}

/// What one request did, for the log.
pub(super) struct Entry<'a> {
    pub(super) instruction: &'a str,
    pub(super) plan: &'a PlanStep,
    pub(super) graph: &'a SemanticGraph,
    pub(super) timing_us: [u64; 4],
    pub(super) subtask_changed: bool,
}

impl ConnectionLog {
    /// The log of connection number `connection` under `dir`.
    pub(super) fn new(dir: &Path, connection: u64) -> Self {
        Self {
            dir: dir.to_owned(),
            connection,
            file: None,
            failed: false,
        }
    }

    /// Appends a request; writes the masked views when the subtask changed.
    pub(super) fn record(&mut self, entry: &Entry<'_>, keys: &ViewKeys, request: &Value) {
        if self.failed {
            return;
        }
        if let Err(e) = self.write(entry, keys, request) {
            self.failed = true;
            eprintln!(
                "codegraph serve: cannot write the log of connection {} under {}: {e}; logging stops for it",
                self.connection,
                self.dir.display()
            );
        }
    }

    fn write(
        &mut self,
        entry: &Entry<'_>,
        keys: &ViewKeys,
        request: &Value,
    ) -> std::io::Result<()> {
        let step = entry.graph.step.0;
        let graph = entry
            .graph
            .to_json_value()
            .map_err(|e| std::io::Error::other(e.to_string()))?;
        let [perception, graph_us, planner, prompt] = entry.timing_us;
        let line = serde_json::json!({
            "step": step,
            "instruction": entry.instruction,
            "subtask": entry.plan.subtask,
            "relevant": entry.plan.relevant,
            "done": entry.plan.done,
            "task_memory": entry.plan.task_memory,
            "timing_us": {"perception": perception, "graph": graph_us, "planner": planner, "prompt": prompt},
            "graph": graph,
        });
        if self.file.is_none() {
            std::fs::create_dir_all(&self.dir)?;
            let path = self
                .dir
                .join(format!("connection-{:04}.jsonl", self.connection));
            self.file = Some(std::io::BufWriter::new(std::fs::File::create(path)?));
        }
        if let Some(f) = &mut self.file {
            writeln!(f, "{line}")?;
            f.flush()?;
        }
        if entry.subtask_changed {
            for (view, key) in &keys.views {
                if let Some(Value::NdArray(image)) = request.get(key) {
                    let (h, w) = (image.shape[0] as u32, image.shape[1] as u32);
                    let png = codegraph_sim::rgb_png(w, h, &image.data)
                        .map_err(|e| std::io::Error::other(e.to_string()))?;
                    let name = format!(
                        "connection-{:04}-step-{step:04}-{}.png",
                        self.connection,
                        view.as_str()
                    );
                    std::fs::write(self.dir.join(name), png)?;
                }
            }
        }
        Ok(())
    }
}
