//! `codegraph serve --log-dir`: per connection, a JSON-lines log (one line per request: the
//! graph, the planner's output, task memory, timings) and, whenever the subtask changes, a PNG
//! of each masked view: what the VLA was shown. A failing disk is reported once (a `tracing`
//! warning) and never stops the robot.

use crate::contract::{LogTimings, ServeLogLine};
use crate::keys::ViewKeys;
use codegraph_core::SemanticGraph;
use codegraph_planner::PlanStep;
use codegraph_policy::Value;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The log of one connection.
#[derive(Debug)]
pub(crate) struct ConnectionLog {
    dir: PathBuf,
    connection: u64,
    file: Option<std::io::BufWriter<std::fs::File>>,
    failed: bool,
}

/// What one request did, for the log.
pub(crate) struct Entry<'a> {
    pub(crate) instruction: &'a str,
    pub(crate) plan: &'a PlanStep,
    pub(crate) graph: &'a SemanticGraph,
    pub(crate) timing_us: [u64; 4],
    pub(crate) subtask_changed: bool,
}

impl ConnectionLog {
    /// The log of connection number `connection` under `dir`.
    pub(crate) fn new(dir: &Path, connection: u64) -> Self {
        Self {
            dir: dir.to_owned(),
            connection,
            file: None,
            failed: false,
        }
    }

    /// Appends a request; writes the masked views when the subtask changed.
    pub(crate) fn record(&mut self, entry: &Entry<'_>, keys: &ViewKeys, request: &Value) {
        if self.failed {
            return;
        }
        if let Err(e) = self.write(entry, keys, request) {
            self.failed = true;
            tracing::warn!(
                connection = self.connection,
                dir = %self.dir.display(),
                "cannot write the connection log: {e}; logging stops for it"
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
        let line = ServeLogLine {
            step,
            instruction: entry.instruction.to_owned(),
            subtask: entry.plan.subtask.clone(),
            relevant: entry.plan.relevant.clone(),
            done: entry.plan.done,
            task_memory: entry.plan.task_memory.clone(),
            timing_us: LogTimings {
                perception,
                graph: graph_us,
                planner,
                prompt,
            },
            graph,
        };
        let line = serde_json::to_string(&line).map_err(std::io::Error::other)?;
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
                    let png = codegraph_core::encode_png(
                        w,
                        h,
                        codegraph_core::PngColour::Rgb,
                        &image.data,
                    )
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
