//! Stand-in for builds without the `onnx` feature: the same API, every load an error.

use super::{ModelMetadata, OnnxOptions, TensorInfo, TensorView};
use crate::error::{PerceptionError, Result};
use std::path::Path;

/// A loaded ONNX model (this build has no ONNX Runtime: see the `onnx` feature).
#[derive(Debug)]
pub struct OnnxModel {
    inputs: Vec<TensorInfo>,
    outputs: Vec<TensorInfo>,
    metadata: ModelMetadata,
}

impl OnnxModel {
    /// Always an error: this build has no ONNX Runtime.
    pub fn load(path: &Path, _options: &OnnxOptions) -> Result<Self> {
        Err(PerceptionError::OnnxRuntime(format!(
            "cannot load {}: codegraph was built without the `onnx` feature",
            path.display()
        )))
    }

    /// The model's inputs.
    pub fn inputs(&self) -> &[TensorInfo] {
        &self.inputs
    }

    /// The model's outputs.
    pub fn outputs(&self) -> &[TensorInfo] {
        &self.outputs
    }

    /// The model's custom metadata.
    pub fn metadata(&self) -> &ModelMetadata {
        &self.metadata
    }

    /// Never reached (no model can be loaded).
    pub fn run<T>(
        &mut self,
        _input: &[f32],
        _shape: &[usize],
        _read: impl FnOnce(&[TensorView<'_>]) -> Result<T>,
    ) -> Result<T> {
        Err(PerceptionError::OnnxRuntime(
            "codegraph was built without the `onnx` feature".into(),
        ))
    }
}
