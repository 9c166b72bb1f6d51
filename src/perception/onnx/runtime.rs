//! ONNX Runtime itself: the shared library (loaded once per process with `ort::init_from`,
//! never `ort::init()`, which panics when the file is missing), the execution provider, and
//! sessions whose signature is checked against the models file before the first frame.

use super::models_file::{DType, ModelEntry, TensorSpec};
use crate::config::{OnnxConfig, OnnxProvider};
use crate::perception::PerceptionError;
use ort::ep::ExecutionProvider;
use ort::session::{Session, SessionInputValue, SessionOutputs};
use ort::value::{TensorElementType, ValueType};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The library version the `api-31` feature and the CI fetch agree on.
pub const LIBRARY_FILE: &str = "libonnxruntime.so.1.32.0";

/// Which library file the config means: `perception.onnx.library`, else `ORT_DYLIB_PATH`, else
/// `models/onnxruntime/` in the crate (where `models/fetch_onnxruntime.sh` puts it).
pub fn library_path(config: &OnnxConfig) -> PathBuf {
    let crate_root = Path::new(env!("CARGO_MANIFEST_DIR"));
    if !config.library.as_os_str().is_empty() {
        if config.library.is_absolute() {
            return config.library.clone();
        }
        return crate_root.join(&config.library);
    }
    if let Some(p) = std::env::var_os("ORT_DYLIB_PATH").filter(|p| !p.is_empty()) {
        return PathBuf::from(p);
    }
    crate_root.join("models/onnxruntime").join(LIBRARY_FILE)
}

/// The process's one environment and the library it came from. ONNX Runtime allows a single
/// environment per process, so a second library path is an error rather than silently ignored.
static RUNTIME: Mutex<Option<(PathBuf, ort::environment::Environment)>> = Mutex::new(None);

/// Loads the library (once) and creates the environment; returns it for session builders.
pub fn ensure_runtime(
    config: &OnnxConfig,
) -> Result<ort::environment::Environment, PerceptionError> {
    let path = library_path(config);
    let fail = |message: String| PerceptionError::OnnxLibrary {
        path: path.clone(),
        message,
    };
    let mut held = RUNTIME
        .lock()
        .map_err(|_| fail("the runtime lock was poisoned by a panic".into()))?;
    if let Some((loaded, env)) = held.as_ref() {
        if *loaded == path {
            return Ok(env.clone());
        }
        return Err(fail(format!(
            "this process already loaded ONNX Runtime from {}",
            loaded.display()
        )));
    }
    if !path.is_file() {
        return Err(fail("no such file".into()));
    }
    let builder = ort::init_from(&path).map_err(|e| fail(e.to_string()))?;
    let env = builder
        .with_name("dovsg")
        .build()
        .map_err(|e| fail(e.to_string()))?;
    *held = Some((path, env.clone()));
    Ok(env)
}

/// One network: its session and the tensor names of the roles the code feeds and reads.
pub struct OnnxModel {
    pub path: PathBuf,
    session: Session,
}

impl OnnxModel {
    /// Builds the session and checks the model's inputs and outputs against the entry: every
    /// role the code uses must be named in the entry and exist in the model with the entry's
    /// dtype and rank (fixed dimensions must agree); an input the model needs that the code
    /// does not feed is an error too. `section` is the entry's key in the models file.
    pub fn open(
        section: &str,
        entry: &ModelEntry,
        file: &Path,
        inputs: &[&str],
        outputs: &[&str],
        config: &OnnxConfig,
    ) -> Result<Self, PerceptionError> {
        let env = ensure_runtime(config)?;
        if !file.is_file() {
            return Err(PerceptionError::ModelFileMissing {
                path: file.to_path_buf(),
            });
        }
        let model_err = |message: String| PerceptionError::OnnxModel {
            path: file.to_path_buf(),
            message,
        };
        let mut builder = Session::builder(&env).map_err(|e| model_err(e.to_string()))?;
        builder = builder
            .with_intra_threads(config.intra_threads)
            .map_err(|e| model_err(e.to_string()))?;
        builder = with_provider(builder, config.provider, file)?;
        let session = builder.commit_from_file(file).map_err(|e| {
            model_err(format!(
                "not a model ONNX Runtime can load ({e}); export it as models/README.md says"
            ))
        })?;
        let model = Self {
            path: file.to_path_buf(),
            session,
        };
        model.check(section, entry, inputs, outputs)?;
        Ok(model)
    }

    fn check(
        &self,
        section: &str,
        entry: &ModelEntry,
        inputs: &[&str],
        outputs: &[&str],
    ) -> Result<(), PerceptionError> {
        let sig = |tensor: &str, fault: String| PerceptionError::OnnxSignature {
            path: self.path.clone(),
            tensor: tensor.to_string(),
            fault,
        };
        let have_in: Vec<(&str, &ValueType)> = self
            .session
            .inputs()
            .iter()
            .map(|o| (o.name(), o.dtype()))
            .collect();
        let have_out: Vec<(&str, &ValueType)> = self
            .session
            .outputs()
            .iter()
            .map(|o| (o.name(), o.dtype()))
            .collect();
        for (kind, roles, specs, have) in [
            ("inputs", inputs, &entry.inputs, &have_in),
            ("outputs", outputs, &entry.outputs, &have_out),
        ] {
            for role in roles {
                let spec = specs
                    .get(*role)
                    .ok_or_else(|| PerceptionError::ModelsFile {
                        path: entry.models_file.clone(),
                        message: format!("`{section}.{kind}.{role}` is missing"),
                    })?;
                let Some((_, ty)) = have.iter().find(|(n, _)| *n == spec.name) else {
                    let names: Vec<&str> = have.iter().map(|(n, _)| *n).collect();
                    return Err(sig(
                        &spec.name,
                        format!(
                            "not among the model's {kind} ({}); `{section}.{kind}.{role}.name` \
                             must name it",
                            names.join(", ")
                        ),
                    ));
                };
                compare(spec, ty).map_err(|fault| sig(&spec.name, fault))?;
            }
        }
        for (name, _) in &have_in {
            let fed = inputs
                .iter()
                .filter_map(|r| entry.inputs.get(*r))
                .any(|s| s.name == *name);
            if !fed {
                return Err(sig(
                    name,
                    format!("the model needs this input, which {section} does not feed"),
                ));
            }
        }
        Ok(())
    }

    /// Runs the model on `(tensor name, value)` pairs.
    pub fn run<'s>(
        &'s mut self,
        inputs: Vec<(String, SessionInputValue<'_>)>,
    ) -> Result<SessionOutputs<'s>, PerceptionError> {
        let path = self.path.clone();
        self.session
            .run(inputs)
            .map_err(|e| PerceptionError::OnnxRun {
                path,
                message: e.to_string(),
            })
    }
}

/// One run of an embedding tower shared behind a lock (CLIP's image and text towers): `data` of
/// `shape` fed to `input`, the `[n, dim]` output `output` read back as `n` unit vectors.
/// `name` is the embedder's, for the one error that cannot read the model's path.
pub fn embed_rows<T>(
    name: &str,
    model: &Mutex<OnnxModel>,
    input: &str,
    shape: Vec<i64>,
    data: Vec<T>,
    output: &str,
    dim: usize,
) -> Result<Vec<Vec<f32>>, PerceptionError>
where
    T: ort::value::PrimitiveTensorElementType + std::fmt::Debug + Clone + 'static,
{
    let n = shape.first().map_or(0, |&d| d.max(0) as usize);
    let mut model = model.lock().map_err(|_| PerceptionError::OnnxRun {
        path: PathBuf::from(name),
        message: "the session lock was poisoned by a panic".into(),
    })?;
    let value = super::tagger::tensor(&model, shape, data)?;
    let path = model.path.clone();
    let out = model.run(vec![(input.to_string(), value.into())])?;
    let (_, rows) = take_f32(&out, &path, output, &[Some(n), Some(dim)])?;
    Ok(rows
        .chunks_exact(dim)
        .map(|f| {
            let mut f = f.to_vec();
            crate::perception::l2_normalize(&mut f);
            f
        })
        .collect())
}

/// The f32 tensor `name` of a run's outputs, with its shape checked against `rank` (and `dims`
/// where not `None`), copied out so the session can run again.
pub fn take_f32(
    outputs: &SessionOutputs<'_>,
    path: &Path,
    name: &str,
    dims: &[Option<usize>],
) -> Result<(Vec<usize>, Vec<f32>), PerceptionError> {
    let sig = |fault: String| PerceptionError::OnnxSignature {
        path: path.to_path_buf(),
        tensor: name.to_string(),
        fault,
    };
    let value = outputs
        .get(name)
        .ok_or_else(|| sig("missing from the run's outputs".into()))?;
    let (shape, data) = value
        .try_extract_tensor::<f32>()
        .map_err(|e| sig(format!("not a float32 tensor: {e}")))?;
    let shape: Vec<usize> = shape.iter().map(|&d| d.max(0) as usize).collect();
    let fits = shape.len() == dims.len()
        && shape
            .iter()
            .zip(dims)
            .all(|(&d, want)| want.is_none_or(|w| w == d));
    if !fits {
        let want: Vec<String> = dims
            .iter()
            .map(|d| d.map_or("?".to_string(), |v| v.to_string()))
            .collect();
        return Err(sig(format!(
            "shape {shape:?}, expected [{}]",
            want.join(", ")
        )));
    }
    if data.iter().any(|v| v.is_nan()) {
        return Err(sig("holds NaN".into()));
    }
    Ok((shape, data.to_vec()))
}

fn compare(spec: &TensorSpec, ty: &ValueType) -> Result<(), String> {
    let ValueType::Tensor { ty, shape, .. } = ty else {
        return Err(format!("is {ty}, not a tensor"));
    };
    let want = match spec.dtype {
        DType::Float32 => TensorElementType::Float32,
        DType::Int64 => TensorElementType::Int64,
        DType::Bool => TensorElementType::Bool,
    };
    if *ty != want {
        return Err(format!("dtype {ty}, expected {want}"));
    }
    if shape.len() != spec.shape.len() {
        return Err(format!(
            "rank {} (shape {:?}), expected rank {} ({:?})",
            shape.len(),
            &shape[..],
            spec.shape.len(),
            spec.shape
        ));
    }
    for (k, (&have, &want)) in shape.iter().zip(&spec.shape).enumerate() {
        if have >= 0 && want >= 0 && have != want {
            return Err(format!(
                "dimension {k} is {have}, expected {want} (shape {:?})",
                &shape[..]
            ));
        }
    }
    Ok(())
}

fn with_provider(
    builder: ort::session::builder::SessionBuilder,
    provider: OnnxProvider,
    file: &Path,
) -> Result<ort::session::builder::SessionBuilder, PerceptionError> {
    let unavailable = |name: &str| PerceptionError::OnnxModel {
        path: file.to_path_buf(),
        message: format!(
            "perception.onnx.provider = \"{name}\", but this ONNX Runtime library has no {name} \
             support (use the GPU build of the library, or provider = \"cpu\")"
        ),
    };
    let other = |e: ort::Error| PerceptionError::OnnxModel {
        path: file.to_path_buf(),
        message: e.to_string(),
    };
    match provider {
        OnnxProvider::Cpu => Ok(builder),
        OnnxProvider::Cuda => {
            if !ort::ep::CUDA::is_available().unwrap_or(false) {
                return Err(unavailable("cuda"));
            }
            builder
                .with_execution_providers([ort::ep::CUDA::default().build().error_on_failure()])
                .map_err(|e| other(e.into()))
        }
        OnnxProvider::Tensorrt => {
            if !ort::ep::TensorRT::is_available().unwrap_or(false) {
                return Err(unavailable("tensorrt"));
            }
            builder
                .with_execution_providers([ort::ep::TensorRT::default().build().error_on_failure()])
                .map_err(|e| other(e.into()))
        }
    }
}
