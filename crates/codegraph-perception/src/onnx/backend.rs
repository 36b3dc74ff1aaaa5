//! The ONNX Runtime backend (`ort`, load-dynamic).

use super::{
    ExecutionProvider, ModelMetadata, OnnxOptions, TensorInfo, TensorView, ORT_INSTALL_HINT,
};
use crate::error::{PerceptionError, Result};
use ort::ep::ExecutionProviderDispatch;
use ort::session::Session;
use ort::value::{TensorRef, ValueType};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The process's ONNX Runtime environment: the library is loaded once; the first path wins.
static ENVIRONMENT: OnceLock<
    std::result::Result<(PathBuf, ort::environment::Environment), String>,
> = OnceLock::new();

fn environment(options: &OnnxOptions) -> Result<&'static ort::environment::Environment> {
    let wanted = options.dylib_path();
    let loaded = ENVIRONMENT.get_or_init(|| {
        // `ort` panics on a missing library unless it is loaded explicitly first.
        let builder = ort::init_from(&wanted).map_err(|e| {
            format!(
                "cannot load ONNX Runtime from `{}` ({e}): {ORT_INSTALL_HINT}",
                wanted.display()
            )
        })?;
        let env = builder
            .with_name("codegraph")
            .build()
            .map_err(|e| format!("cannot start ONNX Runtime: {e}"))?;
        Ok((wanted.clone(), env))
    });
    match loaded {
        Ok((path, env)) => {
            if *path != wanted {
                tracing::warn!(
                    loaded = %path.display(),
                    wanted = %wanted.display(),
                    "ONNX Runtime is already loaded from another library; using it"
                );
            }
            Ok(env)
        }
        Err(message) => Err(PerceptionError::OnnxRuntime(message.clone())),
    }
}

fn provider(p: ExecutionProvider) -> Option<ExecutionProviderDispatch> {
    match p {
        ExecutionProvider::Cpu => None,
        ExecutionProvider::Cuda => Some(ort::ep::CUDA::default().build().error_on_failure()),
        ExecutionProvider::TensorRt => {
            Some(ort::ep::TensorRT::default().build().error_on_failure())
        }
    }
}

fn tensor_info(name: &str, ty: &ValueType) -> TensorInfo {
    let shape = match ty {
        ValueType::Tensor { shape, .. } => shape
            .iter()
            .map(|&d| usize::try_from(d).ok().filter(|_| d >= 0))
            .collect(),
        _ => Vec::new(),
    };
    TensorInfo {
        name: name.to_owned(),
        shape,
    }
}

/// A loaded ONNX model with one float input.
#[derive(Debug)]
pub struct OnnxModel {
    session: Session,
    inputs: Vec<TensorInfo>,
    outputs: Vec<TensorInfo>,
    metadata: ModelMetadata,
}

impl OnnxModel {
    /// Loads a model file on the configured execution provider.
    pub fn load(path: &Path, options: &OnnxOptions) -> Result<Self> {
        let env = environment(options)?;
        if !path.is_file() {
            return Err(PerceptionError::Model {
                path: path.to_owned(),
                reason: "no such file".into(),
            });
        }
        let model_error = |e: &dyn std::fmt::Display| PerceptionError::Model {
            path: path.to_owned(),
            reason: e.to_string(),
        };
        let mut builder = Session::builder(env).map_err(|e| model_error(&e))?;
        builder = builder
            .with_intra_threads(options.intra_threads.max(1))
            .map_err(|e| model_error(&e))?;
        if let Some(ep) = provider(options.provider) {
            builder = builder.with_execution_providers([ep]).map_err(|e| {
                PerceptionError::OnnxRuntime(format!(
                    "execution provider `{}` is not available in the loaded ONNX Runtime ({e}); \
                     the PyPI `onnxruntime` wheel has only `cpu`, use `onnxruntime-gpu` for cuda",
                    options.provider.name()
                ))
            })?;
        }
        let session = builder
            .commit_from_file(path)
            .map_err(|e| model_error(&e))?;
        let inputs = session
            .inputs()
            .iter()
            .map(|o| tensor_info(o.name(), o.dtype()))
            .collect();
        let outputs = session
            .outputs()
            .iter()
            .map(|o| tensor_info(o.name(), o.dtype()))
            .collect();
        let mut metadata = ModelMetadata::new();
        if let Ok(m) = session.metadata() {
            for key in m.custom_keys().unwrap_or_default() {
                if let Some(value) = m.custom(&key) {
                    metadata.insert(key, value);
                }
            }
        }
        tracing::debug!(path = %path.display(), ?inputs, ?outputs, "loaded ONNX model");
        Ok(Self {
            session,
            inputs,
            outputs,
            metadata,
        })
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

    /// Runs the model on one float tensor (fed to the first input) and lets `read` look at the
    /// float outputs in place (no copy of large outputs).
    pub fn run<T>(
        &mut self,
        input: &[f32],
        shape: &[usize],
        read: impl FnOnce(&[TensorView<'_>]) -> Result<T>,
    ) -> Result<T> {
        let onnx = |e: ort::Error| PerceptionError::Onnx(e.to_string());
        let tensor = TensorRef::from_array_view((shape.to_vec(), input)).map_err(onnx)?;
        let outputs = self.session.run(ort::inputs![tensor]).map_err(onnx)?;
        let names: Vec<String> = outputs.keys().map(str::to_owned).collect();
        let mut shapes = Vec::with_capacity(names.len());
        for name in &names {
            let (shape, data) = outputs[name.as_str()]
                .try_extract_tensor::<f32>()
                .map_err(onnx)?;
            let dims: Vec<usize> = shape.iter().map(|&d| d.max(0) as usize).collect();
            shapes.push((name.as_str(), dims, data));
        }
        let views: Vec<TensorView<'_>> = shapes
            .iter()
            .map(|(name, dims, data)| TensorView {
                name,
                shape: dims,
                data,
            })
            .collect();
        read(&views)
    }
}
