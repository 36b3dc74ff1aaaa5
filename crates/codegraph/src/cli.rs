//! Clap definitions only; the command code lives in `commands/`.

use clap::{Parser, Subcommand};
use codegraph_tasks::TaskSelection;

mod eval;
pub(crate) use eval::EvalArgs;

/// CodeGraph: semantic-graph state and code-as-planner for long-horizon VLA manipulation.
#[derive(Debug, Parser)]
#[command(name = "codegraph", version, about, propagate_version = true)]
pub(crate) struct Cli {
    #[command(subcommand)]
    pub(crate) command: Command,
}

#[derive(Debug, Subcommand)]
pub(crate) enum Command {
    /// Run the paper's three tasks in the built-in simulator and write a report.
    Demo(DemoArgs),
    /// Evaluate methods on the simulator's tasks (the paper's Tables 1 and 3).
    Eval(EvalArgs),
    /// Re-run a logged episode and check it is reproduced step for step.
    Replay(ReplayArgs),
    /// Have an LLM write (and repair) a planner for an instruction, verified before it is saved.
    Synth(SynthArgs),
    /// Check a planner symbolically before it touches a robot.
    Verify(VerifyArgs),
    /// Run one planner step: policy(graph) on a graph JSON file.
    Plan(PlanArgs),
    /// Build G_0 from real photos: instance segmentation (YOLO-seg on ONNX Runtime), crop
    /// embeddings, relevance (a VLM over Set-of-Mark images, or the instruction rule).
    Perceive(PerceiveArgs),
    /// An openpi-compatible policy server in front of a real VLA server: graph, planner,
    /// masked images and the subtask prompt, then the VLA's actions.
    Serve(Box<ServeArgs>),
    /// Turn recorded LeRobot demonstrations into CodeGraph training data: every camera frame
    /// masked to the planner's relevant objects, every frame's task its subtask.
    Relabel(Box<RelabelArgs>),
    /// The relation benchmark on scenes another simulator rendered (LIBERO, by
    /// tools/libero/render_scenes.py): `on` and `in` precision and recall against its own
    /// predicates, with masks only, cameras and depth, errors by class, a picture of each.
    Relations(RelationsArgs),
    /// The built-in simulator.
    #[command(subcommand)]
    Sim(SimCommand),
    /// Serve planner calls over stdin/stdout (internal: the sandbox worker process).
    #[command(hide = true)]
    PlannerWorker,
}

#[derive(Debug, clap::Args)]
pub(crate) struct ServeArgs {
    /// Address to listen on (loopback by default; binding another address without --api-key
    /// prints a warning).
    #[arg(long, default_value = "127.0.0.1:8000")]
    pub(crate) listen: String,
    /// Require `Authorization: Api-Key KEY` from robot clients (what
    /// `openpi_client.WebsocketClientPolicy(api_key=KEY)` sends). `GET /healthz` stays open.
    #[arg(long, env = crate::env::API_KEY, hide_env_values = true)]
    pub(crate) api_key: Option<String>,
    /// The API key the upstream VLA server requires, sent as `Authorization: Api-Key KEY`.
    #[arg(long, env = crate::env::UPSTREAM_API_KEY, hide_env_values = true)]
    pub(crate) upstream_api_key: Option<String>,
    /// The real VLA server (an openpi websocket server), e.g. ws://gpu-box:8000.
    #[arg(long)]
    pub(crate) upstream: String,
    /// The planner (Python defining `policy(graph)`) for every instruction; without it (and
    /// without --reference-planners), one is synthesized by the LLM endpoint at the first
    /// request of each instruction.
    #[arg(long, conflicts_with = "reference_planners")]
    pub(crate) planner: Option<std::path::PathBuf>,
    /// Serve the built-in tasks' instructions with their reference planners (one server for
    /// every simulator task, e.g. behind `eval --executor serve --task all`).
    #[arg(long)]
    pub(crate) reference_planners: bool,
    /// Request keys of the views: libero, droid, or view=key,view=key (default: detected).
    #[arg(long)]
    pub(crate) views: Option<String>,
    /// OpenAI-compatible base URL for synthesis (default: $OPENAI_BASE_URL).
    #[arg(long)]
    pub(crate) base_url: Option<String>,
    /// Model name for synthesis.
    #[arg(long)]
    pub(crate) model: Option<String>,
    /// Cache directory for synthesized planners.
    #[arg(long, default_value = ".codegraph-cache/planners")]
    pub(crate) cache: std::path::PathBuf,
    /// Black out the robot's own pixels too (ids listed under `robot`).
    #[arg(long)]
    pub(crate) hide_robot: bool,
    /// Relation settings as JSON (any fields of RelationConfig: thresholds, and the vocabulary
    /// `container_classes`, `support_classes`, `flat_support_classes`, `class_aliases` mapping
    /// your segmenter's labels onto them); absent fields keep their defaults.
    #[arg(long)]
    pub(crate) relations: Option<std::path::PathBuf>,
    /// Most concurrent robot clients.
    #[arg(long, default_value_t = 8)]
    pub(crate) max_clients: usize,
    /// Close a robot connection that sends no request for this long, freeing its slot (pings
    /// do not count; an unfinished task with an episode id is parked for its reconnect);
    /// 0 never closes.
    #[arg(long, default_value_t = 600)]
    pub(crate) idle_timeout_secs: u64,
    /// Longest wait for a robot client's HTTP request head and websocket handshake, in seconds.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..))]
    pub(crate) handshake_timeout_secs: u64,
    /// Most open connections from one IP address; past it, that address's oldest connection
    /// still waiting for its request head is dropped, or the new one gets HTTP 429.
    #[arg(long, default_value_t = 16, value_parser = clap::value_parser!(u64).range(1..))]
    pub(crate) max_connections_per_address: u64,
    /// Largest request frame a robot client may send, in MiB (openpi frames are a few hundred
    /// KB to a few MB); a larger one gets an openpi error before it is decoded.
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u64).range(1..=4096))]
    pub(crate) max_frame_mb: u64,
    /// Most request bytes being decoded or handled at once across all clients, in MiB; a
    /// request past it gets an openpi error ("server busy").
    #[arg(long, default_value_t = 1024, value_parser = clap::value_parser!(u64).range(1..))]
    pub(crate) max_inflight_mb: u64,
    /// Longest wait for one upstream inference, in seconds.
    #[arg(long, default_value_t = 60)]
    pub(crate) upstream_timeout_secs: u64,
    /// One deadline for reaching the upstream (TCP connect, websocket handshake, metadata),
    /// all attempts together, in seconds; past it the client's request gets the openpi error.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..))]
    pub(crate) upstream_connect_timeout_secs: u64,
    /// Run the planner in this process instead of the sandbox worker (trusted planners only).
    #[arg(long)]
    pub(crate) in_process: bool,
    /// Keep each task that has a `codegraph/episode` id here, written atomically after every
    /// request (graph tracker, planner task memory, step), so a restarted serve resumes it
    /// when the robot reconnects with the same episode id and prompt.
    #[arg(long)]
    pub(crate) state_dir: Option<std::path::PathBuf>,
    /// A task state not written for this long is not resumed (and is deleted), in seconds.
    #[arg(long, default_value_t = 86_400, value_parser = clap::value_parser!(u64).range(1..))]
    pub(crate) state_ttl_secs: u64,
    /// Most megabytes of task states in --state-dir; past it the oldest are deleted.
    #[arg(long, default_value_t = 1024, value_parser = clap::value_parser!(u64).range(1..))]
    pub(crate) state_max_mb: u64,
    /// Write per-connection logs here: JSON lines (graph, subtask, task memory, timings) and a
    /// PNG of each masked view whenever the subtask changes.
    #[arg(long)]
    pub(crate) log_dir: Option<std::path::PathBuf>,
    #[command(flatten)]
    pub(crate) seg: SegModelArgs,
    /// --seg-model sessions loaded, so requests of different robots segment at once (each
    /// with --ort-threads threads; default: the machine's cores / --ort-threads, at least
    /// --parallel-views). Requests wait for a free session in arrival order.
    #[arg(long, requires = "seg_model", value_parser = clap::value_parser!(u16).range(1..=64))]
    pub(crate) seg_sessions: Option<u16>,
    /// Run one request's views on up to this many --seg-model sessions at once (default 1:
    /// its views in turn on one session, whose --ort-threads share the cores).
    #[arg(long, default_value_t = 1, requires = "seg_model", value_parser = clap::value_parser!(u16).range(1..=16))]
    pub(crate) parallel_views: u16,
    #[command(flatten)]
    pub(crate) vlm: VlmArgs,
    #[command(flatten)]
    pub(crate) onnx: OnnxArgs,
}

/// The YOLO-seg segmenter of `serve` and `relabel`.
#[derive(Debug, clap::Args)]
pub(crate) struct SegModelArgs {
    /// Segment images with this YOLO-seg model (.onnx). In serve: requests without a
    /// `codegraph/segmentation` (robot-sent segmentation still wins where present).
    #[arg(long, env = crate::env::SEG_MODEL)]
    pub(crate) seg_model: Option<std::path::PathBuf>,
    /// Class names for --seg-model when it has no `names` metadata.
    #[arg(long, requires = "seg_model")]
    pub(crate) seg_labels: Option<std::path::PathBuf>,
    /// An ONNX image encoder for crop embeddings of --seg-model's detections.
    #[arg(long, requires = "seg_model")]
    pub(crate) embedder: Option<std::path::PathBuf>,
}

/// The VLM that picks relevant objects (shared by `perceive` and `serve`).
#[derive(Debug, clap::Args)]
#[allow(clippy::struct_field_names)] // clap makes the flags from the field names
pub(crate) struct VlmArgs {
    /// An OpenAI-compatible endpoint with a vision model: it picks each task's relevant
    /// objects from Set-of-Mark images (default: the offline instruction rule).
    #[arg(long)]
    pub(crate) vlm_base_url: Option<String>,
    /// The VLM's model name.
    #[arg(long)]
    pub(crate) vlm_model: Option<String>,
    /// Cache directory for VLM answers.
    #[arg(long, default_value = ".codegraph-cache/vlm")]
    pub(crate) vlm_cache: std::path::PathBuf,
}

/// How ONNX models run (shared by `perceive` and `serve`).
#[derive(Debug, clap::Args)]
pub(crate) struct OnnxArgs {
    /// ONNX Runtime execution provider: cpu, cuda or tensorrt (the latter two need a GPU build
    /// of ONNX Runtime, e.g. `onnxruntime-gpu`). The library is `$ORT_DYLIB_PATH`.
    #[arg(long, default_value = "cpu")]
    pub(crate) ort_provider: codegraph_perception::ExecutionProvider,
    /// Crop-embedder preprocessing: clip (OpenAI CLIP's mean/std) or efficientnet-lite0
    /// ((p - 127) / 128, output `embedding`).
    #[arg(long, default_value = "clip", value_parser = ["clip", "efficientnet-lite0"])]
    pub(crate) embedder_preset: String,
    /// The embedder's output to read (default: the preset's, else the first).
    #[arg(long)]
    pub(crate) embedder_output: Option<String>,
    /// Detections under this confidence are dropped.
    #[arg(long, default_value_t = 0.25)]
    pub(crate) conf: f32,
    /// Model input WxH for models with dynamic input (multiples of 32; default: the image's
    /// own size, scaled down to a 640 px long side if larger, never up).
    #[arg(long)]
    pub(crate) input_size: Option<String>,
    /// ONNX Runtime threads per model run (1 to 256; default: the machine's cores).
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=256))]
    pub(crate) ort_threads: Option<u16>,
}

#[derive(Debug, clap::Args)]
pub(crate) struct PerceiveArgs {
    /// A view's image: VIEW=PATH (PNG or JPEG), repeated per view (`wrist` names the gripper camera).
    #[arg(long = "image", required = true, value_name = "VIEW=PATH")]
    pub(crate) images: Vec<String>,
    /// The task instruction.
    #[arg(long)]
    pub(crate) instruction: String,
    /// Output directory: graph.json (G_0), som_<view>.png, detections.json.
    #[arg(long)]
    pub(crate) out: std::path::PathBuf,
    /// The YOLO-seg model (.onnx: YOLOv5-seg, YOLOv8/YOLO11-seg or YOLOE exports).
    #[arg(long, env = crate::env::SEG_MODEL)]
    pub(crate) model: std::path::PathBuf,
    /// Class names when the model has no `names` metadata (JSON list, JSON object or one per
    /// line).
    #[arg(long)]
    pub(crate) labels: Option<std::path::PathBuf>,
    /// An ONNX image encoder for crop embeddings (CLIP image tower, EfficientNet...); default:
    /// the mean-colour embedding.
    #[arg(long)]
    pub(crate) embedder: Option<std::path::PathBuf>,
    #[command(flatten)]
    pub(crate) vlm: VlmArgs,
    #[command(flatten)]
    pub(crate) onnx: OnnxArgs,
    /// Print a JSON summary instead of text.
    #[arg(long)]
    pub(crate) json: bool,
}

#[derive(Debug, clap::Args)]
pub(crate) struct PlanArgs {
    /// The planner (Python defining `policy(graph)`).
    #[arg(long)]
    pub(crate) planner: std::path::PathBuf,
    /// The graph (`codegraph.graph/v1` JSON).
    #[arg(long)]
    pub(crate) graph: std::path::PathBuf,
    /// Task memory to use instead of the graph's (a JSON list).
    #[arg(long)]
    pub(crate) memory: Option<std::path::PathBuf>,
    /// Print one JSON document on stdout.
    #[arg(long)]
    pub(crate) json: bool,
    /// Run the planner in this process instead of the sandbox worker (no memory limit).
    #[arg(long)]
    pub(crate) in_process: bool,
    /// Time limit of the call, in milliseconds.
    #[arg(long, default_value_t = 50)]
    pub(crate) time_limit_ms: u64,
}

#[derive(Debug, clap::Args)]
pub(crate) struct DemoArgs {
    /// Where the report and pictures go.
    #[arg(long, default_value = "codegraph-out")]
    pub(crate) out: std::path::PathBuf,
    /// Episodes per task and method.
    #[arg(long, default_value_t = 20, value_parser = at_least_one)]
    pub(crate) episodes: usize,
    /// Clutter distractors per scene.
    #[arg(long, default_value_t = 4)]
    pub(crate) clutter: usize,
    /// Clutter levels of Table 3 (codegraph vs no-mask, the same seeds at every level; the
    /// main run's level is reused); empty skips it.
    #[arg(long, value_delimiter = ',', default_value = "0")]
    pub(crate) clutter_levels: Vec<usize>,
    /// Table 3's level for one kind of distractor at a time (colour, class; both at most 2);
    /// 0 skips it.
    #[arg(long, default_value_t = 8)]
    pub(crate) kinds_level: usize,
    #[command(flatten)]
    pub(crate) world: WorldArgs,
    /// Worker threads.
    #[arg(long, default_value_t = 2, value_parser = at_least_one)]
    pub(crate) threads: usize,
}

/// The simulated world of `demo` and `eval`: realistic unless `--ideal`.
#[derive(Debug, clap::Args)]
pub(crate) struct WorldArgs {
    /// The ideal world, for debugging: exact perception (the simulator's id buffer), no grasp
    /// failure, exact placement, releases snapped into place. By default perception is noisy
    /// (drops, false positives, label and colour confusions, merged neighbours, mask jitter)
    /// and grasps can fail and releases miss, at the rates `codegraph_sim` documents.
    #[arg(long)]
    pub(crate) ideal: bool,
    /// Which distractors clutter brings: colour (a task object's colour, another class),
    /// class (its class, another colour) or both; default every kind, interleaved.
    #[arg(long, value_enum)]
    pub(crate) distractors: Option<codegraph_sim::DistractorKind>,
    /// Grasp failure probability of the simulated gripper (default 0.05; 0 with --ideal).
    #[arg(long)]
    pub(crate) grasp_failure: Option<f32>,
}

#[derive(Debug, clap::Args)]
pub(crate) struct ReplayArgs {
    /// An episode log (JSON lines) written by `eval --out` or `demo`.
    pub(crate) log: std::path::PathBuf,
    /// Also write the re-run's key frames here (every subtask change and the end): the raw and
    /// the masked shoulder view and the raw wrist view as PNG and the graph as JSON per frame,
    /// and `contact_sheet.svg`.
    #[arg(long, value_name = "DIR")]
    pub(crate) key_frames: Option<std::path::PathBuf>,
}

#[derive(Debug, Subcommand)]
pub(crate) enum SimCommand {
    /// Render both views of a task's initial scene (RGB and colourized instance ids) as PNG.
    Render(SimRenderArgs),
    /// Serve the scripted executor as an openpi policy (a stand-in VLA, no GPU needed).
    Vla(SimVlaArgs),
    /// The relation benchmark: precision and recall of `on` and `in` on scenes built for the
    /// rules' failure classes, with masks only, with cameras, and with depth, clean and noisy.
    Relations(SimRelationsArgs),
    /// Record closed-loop demonstrations as a LeRobot dataset (v2.1 or v3.0): state, action,
    /// both views as AV1 video, the instruction as the task; successful episodes only.
    Record(SimRecordArgs),
}

#[derive(Debug, clap::Args)]
pub(crate) struct SimRecordArgs {
    /// The task (a group records its variants in turn).
    #[arg(long, value_enum)]
    pub(crate) task: TaskSelection,
    /// Successful episodes to record.
    #[arg(long, default_value_t = 10)]
    pub(crate) episodes: usize,
    /// Give up after this many attempts (default 3 x --episodes).
    #[arg(long)]
    pub(crate) max_attempts: Option<usize>,
    /// First layout seed (attempt k uses seed + k).
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// The dataset directory (a rerun resumes it).
    #[arg(long)]
    pub(crate) out: std::path::PathBuf,
    /// lerobot-v2.1 (what openpi fine-tunes from) or lerobot-v3.0 (current lerobot).
    #[arg(long, default_value = "lerobot-v2.1")]
    pub(crate) format: String,
    /// Also store each view's instance ids (`observation.ids.<view>`, PNG) and the objects'
    /// labels (`observation.ids.objects`), so `relabel --segmentation-key observation.ids`
    /// runs on ground truth.
    #[arg(long)]
    pub(crate) with_ids: bool,
    /// Clutter distractors per scene.
    #[arg(long, default_value_t = 0)]
    pub(crate) clutter: usize,
    /// The simulated world.
    #[command(flatten)]
    pub(crate) world: WorldArgs,
}

#[derive(Debug, clap::Args)]
pub(crate) struct SimRelationsArgs {
    /// Scenes (two groups of objects each; the group kinds cycle).
    #[arg(long, default_value_t = 220)]
    pub(crate) scenes: usize,
    /// Seed of layouts and noise.
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// Relation thresholds (a `RelationConfig` JSON, as `serve --relations` takes).
    #[arg(long)]
    pub(crate) relations: Option<std::path::PathBuf>,
    /// Print the report as one JSON document instead of the table.
    #[arg(long)]
    pub(crate) json: bool,
}

#[derive(Debug, clap::Args)]
pub(crate) struct RelationsArgs {
    /// A directory of scene directories (each with a scene.json), as
    /// tools/libero/render_scenes.py writes them.
    #[arg(long)]
    pub(crate) scenes: std::path::PathBuf,
    /// Relation thresholds (a `RelationConfig` JSON, as `serve --relations` takes).
    #[arg(long)]
    pub(crate) relations: Option<std::path::PathBuf>,
    /// Seed of the noisy conditions' mask and depth noise.
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// Write a picture of every wrong or missed edge here, with an index.md.
    #[arg(long)]
    pub(crate) pictures: Option<std::path::PathBuf>,
    /// Print the report as one JSON document instead of the table.
    #[arg(long)]
    pub(crate) json: bool,
}

#[derive(Debug, clap::Args)]
pub(crate) struct SimVlaArgs {
    /// Address to listen on.
    #[arg(long, default_value = "127.0.0.1:8001")]
    pub(crate) listen: String,
}

#[derive(Debug, clap::Args)]
pub(crate) struct SimRenderArgs {
    /// A task or a group (every variant is rendered).
    #[arg(long, value_enum)]
    pub(crate) task: TaskSelection,
    /// Layout seed.
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// Number of clutter distractors.
    #[arg(long, default_value_t = 0)]
    pub(crate) clutter: usize,
    /// Which distractors: colour, class or both (default every kind, interleaved).
    #[arg(long, value_enum)]
    pub(crate) distractors: Option<codegraph_sim::DistractorKind>,
    /// Image width.
    #[arg(long, default_value_t = 320)]
    pub(crate) width: u32,
    /// Image height.
    #[arg(long, default_value_t = 240)]
    pub(crate) height: u32,
    /// Output directory.
    #[arg(long)]
    pub(crate) out: std::path::PathBuf,
}

#[derive(Debug, clap::Args)]
pub(crate) struct VerifyArgs {
    /// The planner (Python defining `policy(graph)`).
    #[arg(long)]
    pub(crate) planner: std::path::PathBuf,
    /// The task whose goal is checked (a group checks its family's goal; `G_0` then comes from
    /// its first variant).
    #[arg(long, value_enum)]
    pub(crate) task: TaskSelection,
    /// `G_0` (`codegraph.graph/v1`); default: the task's first simulator frame (seed 0).
    #[arg(long)]
    pub(crate) graph: Option<std::path::PathBuf>,
    /// Runs with injected executor failures.
    #[arg(long, default_value_t = 12)]
    pub(crate) trials: usize,
    /// Step budget of a nominal run.
    #[arg(long, default_value_t = 30)]
    pub(crate) budget: usize,
    /// Print one JSON document on stdout.
    #[arg(long)]
    pub(crate) json: bool,
}

#[derive(Debug, clap::Args)]
pub(crate) struct SynthArgs {
    /// The long-horizon instruction.
    #[arg(long)]
    pub(crate) instruction: String,
    /// The task-relevant initial graph `G_0` (`codegraph.graph/v1`).
    #[arg(long)]
    pub(crate) graph: std::path::PathBuf,
    /// Where to write the planner (its verification report goes beside it as .verify.json).
    #[arg(long)]
    pub(crate) out: std::path::PathBuf,
    /// OpenAI-compatible base URL, e.g. http://localhost:8000/v1 (default: $OPENAI_BASE_URL).
    #[arg(long)]
    pub(crate) base_url: Option<String>,
    /// Model name.
    #[arg(long)]
    pub(crate) model: Option<String>,
    /// Verify against a known task's goal.
    #[arg(long, value_enum)]
    pub(crate) task: Option<TaskSelection>,
    /// Most rounds (first attempt plus repairs).
    #[arg(long, default_value_t = 4)]
    pub(crate) rounds: usize,
    /// Cache directory for synthesized planners.
    #[arg(long, default_value = ".codegraph-cache/planners")]
    pub(crate) cache: std::path::PathBuf,
}

/// A count that must be at least 1.
fn at_least_one(text: &str) -> Result<usize, String> {
    match text.parse::<usize>() {
        Ok(0) => Err("must be at least 1".into()),
        Ok(n) => Ok(n),
        Err(e) => Err(e.to_string()),
    }
}

#[derive(Debug, clap::Args)]
#[command(args_conflicts_with_subcommands = true)]
pub(crate) struct RelabelArgs {
    #[command(subcommand)]
    pub(crate) command: Option<RelabelCommand>,
    /// The input dataset (LeRobot v2.1 or v3.0; never modified).
    #[arg(long)]
    pub(crate) dataset: Option<std::path::PathBuf>,
    /// The output dataset (same version as the input; a rerun resumes it).
    #[arg(long)]
    pub(crate) out: Option<std::path::PathBuf>,
    /// The planner (Python defining `policy(graph)`) for every instruction; default: the
    /// built-in tasks' reference planners, else one synthesized per instruction by --base-url.
    #[arg(long)]
    pub(crate) planner: Option<std::path::PathBuf>,
    /// Synthesize planners (one per instruction) with this OpenAI-compatible endpoint.
    #[arg(long)]
    pub(crate) base_url: Option<String>,
    /// Model name for synthesis.
    #[arg(long)]
    pub(crate) model: Option<String>,
    /// Cache directory for synthesized planners.
    #[arg(long, default_value = ".codegraph-cache/planners")]
    pub(crate) cache: std::path::PathBuf,
    /// Ground-truth segmentation from the dataset: image features KEY.<camera> (instance ids)
    /// and the string column KEY.objects, as `sim record --with-ids` writes them. Default
    /// (without --seg-model): the one the dataset carries, if it carries exactly one.
    #[arg(long, conflicts_with = "seg_model")]
    pub(crate) segmentation_key: Option<String>,
    #[command(flatten)]
    pub(crate) seg: SegModelArgs,
    #[command(flatten)]
    pub(crate) onnx: OnnxArgs,
    /// Camera features to mask, the fixed over-shoulder one first (default: every video).
    #[arg(long, value_delimiter = ',')]
    pub(crate) cameras: Option<Vec<String>>,
    /// Replanning cadence in frames.
    #[arg(long, default_value_t = 10)]
    pub(crate) horizon: usize,
    /// This process's shard (0-based), of --num-shards contiguous episode ranges.
    #[arg(long, default_value_t = 0)]
    pub(crate) shard_index: usize,
    /// Number of shards.
    #[arg(long, default_value_t = 1)]
    pub(crate) num_shards: usize,
    /// `observation.state` index whose value >= 0.5 means the gripper is closed (default for
    /// datasets recorded by `sim record`: its grasp rule).
    #[arg(long)]
    pub(crate) gripper_index: Option<usize>,
    /// Run planners in this process instead of the sandbox worker.
    #[arg(long)]
    pub(crate) in_process: bool,
    /// Start over: delete the output dataset first (only one a relabel run wrote). Without
    /// it, a rerun resumes only a run with the same input and settings.
    #[arg(long)]
    pub(crate) force: bool,
}

#[derive(Debug, Subcommand)]
pub(crate) enum RelabelCommand {
    /// Merge shards (in order) into one dataset, identical to a single-process run.
    Merge(RelabelMergeArgs),
}

#[derive(Debug, clap::Args)]
pub(crate) struct RelabelMergeArgs {
    /// The merged dataset.
    pub(crate) out: std::path::PathBuf,
    /// The shard datasets, in shard order.
    #[arg(required = true)]
    pub(crate) shards: Vec<std::path::PathBuf>,
}
