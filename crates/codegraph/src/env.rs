//! Every environment variable the binary reads, in one place.

/// Overrides the planner worker executable (default: this binary with `planner-worker`).
pub(crate) const PLANNER_WORKER: &str = "CODEGRAPH_PLANNER_WORKER";

/// Log filter for the libraries' `tracing` output on stderr (default `info`), e.g. `debug` or
/// `codegraph_serve=debug`.
pub(crate) const LOG: &str = "RUST_LOG";

/// `codegraph serve --api-key`: the key robot clients must send.
pub(crate) const API_KEY: &str = "CODEGRAPH_API_KEY";

/// `codegraph serve --upstream-api-key`: the key the upstream VLA server requires.
pub(crate) const UPSTREAM_API_KEY: &str = "CODEGRAPH_UPSTREAM_API_KEY";

/// `codegraph perceive --model` / `codegraph serve --seg-model`: the YOLO-seg ONNX model.
pub(crate) const SEG_MODEL: &str = "CODEGRAPH_SEG_MODEL";

/// The ONNX Runtime shared library to load (`ort`'s variable; read by the perception crate),
/// e.g. `.../site-packages/onnxruntime/capi/libonnxruntime.so.1.32.0`.
#[allow(dead_code)]
pub(crate) const ORT_DYLIB_PATH: &str = codegraph_perception::ORT_DYLIB_PATH_ENV;

/// `sim record` / `relabel`: the ffmpeg binary (read by the lerobot crate; default `ffmpeg`).
#[allow(dead_code)]
pub(crate) const FFMPEG: &str = codegraph_lerobot::FFMPEG_ENV;
