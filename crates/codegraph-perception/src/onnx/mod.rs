//! ONNX Runtime, loaded at run time (`ort`'s load-dynamic): the library comes from PyPI's
//! `onnxruntime` wheel or the system, found through [`ORT_DYLIB_PATH_ENV`]. Built without the
//! `onnx` feature, the same types exist and [`OnnxModel::load`] says so.

#[cfg(feature = "onnx")]
mod backend;
#[cfg(not(feature = "onnx"))]
#[path = "disabled.rs"]
mod backend;

pub use backend::OnnxModel;

use crate::error::{PerceptionError, Result};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::str::FromStr;

/// The environment variable naming the ONNX Runtime shared library (`ort`'s own name for it).
pub const ORT_DYLIB_PATH_ENV: &str = "ORT_DYLIB_PATH";

/// How to get the ONNX Runtime library, in one line, for error messages.
pub const ORT_INSTALL_HINT: &str = "pip install onnxruntime==1.32.0 and set ORT_DYLIB_PATH to \
     its onnxruntime/capi/libonnxruntime.so.1.32.0 (see the README, Perception)";

/// Where ONNX Runtime runs a model.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ExecutionProvider {
    /// The CPU (every ONNX Runtime build has it).
    #[default]
    Cpu,
    /// NVIDIA CUDA (needs `onnxruntime-gpu`).
    Cuda,
    /// NVIDIA TensorRT (needs `onnxruntime-gpu` built with TensorRT).
    TensorRt,
}

impl ExecutionProvider {
    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Cpu => "cpu",
            Self::Cuda => "cuda",
            Self::TensorRt => "tensorrt",
        }
    }
}

impl FromStr for ExecutionProvider {
    type Err = PerceptionError;
    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "cpu" => Ok(Self::Cpu),
            "cuda" => Ok(Self::Cuda),
            "tensorrt" | "trt" => Ok(Self::TensorRt),
            other => Err(PerceptionError::Config(format!(
                "unknown execution provider `{other}` (cpu, cuda or tensorrt)"
            ))),
        }
    }
}

/// How models are loaded.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct OnnxOptions {
    /// The ONNX Runtime library; `None` reads [`ORT_DYLIB_PATH_ENV`], then the system's
    /// `libonnxruntime.so`.
    pub dylib: Option<PathBuf>,
    /// Where to run.
    pub provider: ExecutionProvider,
    /// Threads per model run (default: the machine's available parallelism).
    pub intra_threads: usize,
}

impl Default for OnnxOptions {
    fn default() -> Self {
        Self {
            dylib: None,
            provider: ExecutionProvider::Cpu,
            intra_threads: std::thread::available_parallelism().map_or(2, std::num::NonZero::get),
        }
    }
}

impl OnnxOptions {
    /// The library path to load: the configured one, else the environment's, else the bare
    /// library name (the dynamic loader's search path).
    pub fn dylib_path(&self) -> PathBuf {
        self.dylib.clone().unwrap_or_else(|| {
            std::env::var_os(ORT_DYLIB_PATH_ENV)
                .filter(|v| !v.is_empty())
                .map_or_else(
                    || {
                        PathBuf::from(format!(
                            "{}onnxruntime{}",
                            std::env::consts::DLL_PREFIX,
                            std::env::consts::DLL_SUFFIX
                        ))
                    },
                    PathBuf::from,
                )
        })
    }
}

/// A model input or output: name and shape (`None` = a dynamic dimension).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TensorInfo {
    /// Its name in the graph.
    pub name: String,
    /// Dimensions; `None` where dynamic.
    pub shape: Vec<Option<usize>>,
}

/// One float output of a run, borrowed from the runtime.
#[derive(Clone, Copy, Debug)]
pub struct TensorView<'a> {
    /// Output name.
    pub name: &'a str,
    /// Its shape.
    pub shape: &'a [usize],
    /// Row-major values.
    pub data: &'a [f32],
}

/// The models' custom metadata (e.g. ultralytics' `names`, `imgsz`, `task`).
pub type ModelMetadata = BTreeMap<String, String>;

/// Finds an output by name.
pub(crate) fn output<'a>(outputs: &'a [TensorView<'a>], name: &str) -> Result<TensorView<'a>> {
    outputs
        .iter()
        .find(|o| o.name == name)
        .copied()
        .ok_or_else(|| PerceptionError::Onnx(format!("the model has no output `{name}`")))
}
