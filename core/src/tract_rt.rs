//! ONNX runners through tract (feature `tract`, std only).
//!
//! A model is loaded once: parsed with `value_info` ignored (exporters and quantisers leave
//! stale shapes there), its inputs pinned to the fixed facts of [`crate::config`] by name,
//! optimised, planned, and one [`TypedSimpleState`] spawned and kept. Each call copies the
//! core's f16 buffers into input tensors allocated at load time (handed to tract as shared
//! `Arc`s, so they come back to us after the run) and copies the output back.
//!
//! What tract itself allocates per call (intermediate tensors) is measured by
//! `tests/tests/alloc_accounting.rs` and reported in ARCHITECTURE.md.

use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use half::f16;
use tract_onnx::prelude::*;

use crate::config::{self, ACTION_DIM, ImageShape, TEXT_EMBED_DIM, TEXT_TOKENS, unet_io, vit_io};
use crate::error::ModelError;
use crate::model::{ActionHead, Denoiser};

/// How a runner executes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunnerOptions {
    /// Threads for tract's matrix products; > 1 needs the `tract-threads` feature.
    /// Results are the same for any thread count (tract splits output tiles, not sums).
    pub threads: usize,
}

impl Default for RunnerOptions {
    fn default() -> Self {
        RunnerOptions { threads: 1 }
    }
}

fn run_options(opts: &RunnerOptions) -> Result<RunOptions, String> {
    match opts.threads {
        0 => Err("threads must be at least 1".into()),
        1 => Ok(RunOptions::default()),
        #[cfg(feature = "tract-threads")]
        n => {
            Ok(RunOptions { executor: Some(tract_linalg::multithread::Executor::multithread(n)), ..Default::default() })
        }
        #[cfg(not(feature = "tract-threads"))]
        n => Err(format!("{n} threads need ltm-core's `tract-threads` feature")),
    }
}

/// Why a model file could not be turned into a runner.
#[derive(Debug)]
pub struct LoadError {
    /// The file.
    pub path: PathBuf,
    /// What went wrong, with tract's chain of causes.
    pub reason: String,
}

impl fmt::Display for LoadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "cannot load model {}: {}", self.path.display(), self.reason)
    }
}

impl std::error::Error for LoadError {}

/// A loaded, optimised graph with its state and input tensors, reused for every call.
struct Session {
    state: TypedSimpleState,
    /// Inputs in graph order, allocated once.
    inputs: Vec<Arc<Tensor>>,
    /// Input names in graph order (the exporter's choice).
    names: Vec<String>,
    /// Expected output shape.
    out_shape: Vec<usize>,
    last_error: Option<String>,
}

impl fmt::Debug for Session {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Session").field("out_shape", &self.out_shape).field("last_error", &self.last_error).finish()
    }
}

impl Session {
    /// Loads `path`, pinning the inputs named in `facts` (name, datum type, shape) and
    /// checking that the single output has `out_shape`.
    fn load(
        path: &Path,
        facts: &[(&str, DatumType, &[usize])],
        out_shape: &[usize],
        opts: &RunnerOptions,
    ) -> Result<Self, LoadError> {
        let err = |reason: String| LoadError { path: path.to_path_buf(), reason };
        let run_opts = run_options(opts).map_err(err)?;
        let mut model = tract_onnx::onnx()
            .with_ignore_value_info(true)
            .model_for_path(path)
            .map_err(|e| err(format!("not a readable ONNX model: {e:#}")))?;
        let names: Vec<String> = model
            .input_outlets()
            .map_err(|e| err(format!("{e:#}")))?
            .iter()
            .map(|o| model.node(o.node).name.clone())
            .collect();
        let distinct = names.iter().enumerate().all(|(i, n)| !names[..i].contains(n));
        if names.len() != facts.len() || !distinct {
            return Err(err(format!(
                "has inputs {names:?}, expected exactly {:?}",
                facts.iter().map(|f| f.0).collect::<Vec<_>>()
            )));
        }
        let mut inputs = Vec::with_capacity(facts.len());
        for (ix, name) in names.iter().enumerate() {
            let Some(&(_, dt, shape)) = facts.iter().find(|f| f.0 == name) else {
                return Err(err(format!(
                    "unexpected input {name:?}; expected {:?}",
                    facts.iter().map(|f| f.0).collect::<Vec<_>>()
                )));
            };
            model
                .set_input_fact(ix, InferenceFact::dt_shape(dt, shape))
                .map_err(|e| err(format!("input {name:?}: {e:#}")))?;
            let t = Tensor::zero_dt(dt, shape).map_err(|e| err(format!("{e:#}")))?;
            inputs.push(Arc::new(t));
        }
        let typed =
            model.into_optimized().map_err(|e| err(format!("does not fit the model I/O contract {facts:?}: {e:#}")))?;
        let outputs = typed.output_outlets().map_err(|e| err(format!("{e:#}")))?;
        if outputs.len() != 1 {
            return Err(err(format!("has {} outputs, expected 1", outputs.len())));
        }
        let got = typed.outlet_fact(outputs[0]).map_err(|e| err(format!("{e:#}")))?;
        let got_shape: Option<Vec<usize>> = got.shape.as_concrete().map(|s| s.to_vec());
        if got_shape.as_deref() != Some(out_shape) || got.datum_type != f32::datum_type() {
            return Err(err(format!("output is {got:?}, expected f32 {out_shape:?}")));
        }
        let plan = typed.into_runnable_with_options(&run_opts).map_err(|e| err(format!("{e:#}")))?;
        let state = plan.spawn().map_err(|e| err(format!("{e:#}")))?;
        Ok(Session { state, inputs, names, out_shape: out_shape.to_vec(), last_error: None })
    }

    /// A second session on the same plan: the optimised graph and its weights are shared
    /// (an `Arc`), the state and input tensors are new, so the two run independently and give
    /// the same results.
    fn fork(&self) -> Result<Self, String> {
        let state = self.state.plan().spawn().map_err(|e| format!("{e:#}"))?;
        let inputs = self
            .inputs
            .iter()
            .map(|t| Tensor::zero_dt(t.datum_type(), t.shape()).map(Arc::new).map_err(|e| format!("{e:#}")))
            .collect::<Result<Vec<_>, String>>()?;
        Ok(Session { state, inputs, names: self.names.clone(), out_shape: self.out_shape.clone(), last_error: None })
    }

    /// Graph position of each input in `want`.
    fn positions<const N: usize>(&self, want: [&str; N]) -> Option<[usize; N]> {
        let mut out = [0usize; N];
        for (o, w) in out.iter_mut().zip(want) {
            *o = self.names.iter().position(|n| n == w)?;
        }
        Some(out)
    }

    /// Runs the graph after `fill` wrote each input, then hands the output to `read`.
    fn run(
        &mut self,
        fill: impl FnOnce(&mut [Arc<Tensor>]) -> Result<(), ModelError>,
        read: impl FnOnce(&[f32]) -> Result<(), ModelError>,
    ) -> Result<(), ModelError> {
        fill(&mut self.inputs)?;
        let values: TVec<TValue> = self.inputs.iter().map(|t| TValue::from_const(t.clone())).collect();
        let out = match self.state.run(values) {
            Ok(o) => o,
            Err(e) => {
                self.last_error = Some(format!("{e:#}"));
                return Err(ModelError::Backend);
            }
        };
        let Some(first) = out.first() else {
            self.last_error = Some("model returned no output".into());
            return Err(ModelError::Backend);
        };
        match first.try_as_plain_ram().and_then(|v| v.as_slice::<f32>()) {
            Ok(s) => read(s),
            Err(e) => {
                self.last_error = Some(format!("{e:#}"));
                Err(ModelError::Backend)
            }
        }
    }
}

/// The exclusive, writable f32 data of an input tensor. tract drops its references when a
/// run ends, so we own it again; if not, a fresh tensor replaces it rather than fail.
fn writable(t: &mut Arc<Tensor>) -> Result<&mut Tensor, ModelError> {
    if Arc::get_mut(t).is_none() {
        let shape = t.shape().to_vec();
        *t = Arc::new(Tensor::zero::<f32>(&shape).map_err(|_| ModelError::Backend)?);
    }
    Arc::get_mut(t).ok_or(ModelError::Backend)
}

/// Writes `src` into the f32 tensor behind `t`; lengths must match.
fn fill_f32(t: &mut Arc<Tensor>, src: impl ExactSizeIterator<Item = f32>) -> Result<(), ModelError> {
    let mut view = writable(t)?.try_as_plain_ram_mut().map_err(|_| ModelError::Backend)?;
    let dst = view.as_slice_mut::<f32>().map_err(|_| ModelError::Backend)?;
    if dst.len() != src.len() {
        return Err(ModelError::Shape { expected: dst.len(), got: src.len() });
    }
    for (d, s) in dst.iter_mut().zip(src) {
        *d = s;
    }
    Ok(())
}

fn widen(src: &[f16]) -> impl ExactSizeIterator<Item = f32> + '_ {
    src.iter().map(|v| v.to_f32())
}

/// The System-2 U-Net through tract.
#[derive(Debug)]
pub struct TractUnet {
    shape: ImageShape,
    session: Session,
    /// Graph positions of (sample, timestep, text).
    order: [usize; 3],
}

impl TractUnet {
    /// Loads a U-Net that follows the contract in [`crate::config`] at `shape`, single-threaded.
    pub fn load(path: impl AsRef<Path>, shape: ImageShape) -> Result<Self, LoadError> {
        Self::load_with(path, shape, &RunnerOptions::default())
    }

    /// [`TractUnet::load`] with explicit options.
    pub fn load_with(path: impl AsRef<Path>, shape: ImageShape, opts: &RunnerOptions) -> Result<Self, LoadError> {
        let path = path.as_ref();
        let (h, w) = (shape.height, shape.width);
        let sample = [1, config::UNET_IN_CHANNELS, h, w];
        let text = [1, TEXT_TOKENS, TEXT_EMBED_DIM];
        let facts: [(&str, DatumType, &[usize]); 3] = [
            (unet_io::SAMPLE, f32::datum_type(), &sample),
            (unet_io::TIMESTEP, f32::datum_type(), &[1]),
            (unet_io::TEXT, f32::datum_type(), &text),
        ];
        let session = Session::load(path, &facts, &[1, config::UNET_OUT_CHANNELS, h, w], opts)?;
        let order =
            session.positions([unet_io::SAMPLE, unet_io::TIMESTEP, unet_io::TEXT]).ok_or_else(|| LoadError {
                path: path.to_path_buf(),
                reason: format!("inputs {:?} do not name {:?}", session.names, facts.map(|f| f.0)),
            })?;
        Ok(TractUnet { shape, session, order })
    }

    /// tract's message for the last [`ModelError::Backend`].
    pub fn last_error(&self) -> Option<&str> {
        self.session.last_error.as_deref()
    }

    /// Another runner on the same loaded model (weights and plan shared, state its own):
    /// what a server gives each session instead of loading the file again.
    pub fn fork(&self) -> Result<Self, ModelError> {
        let session = self.session.fork().map_err(|_| ModelError::Backend)?;
        Ok(TractUnet { shape: self.shape, session, order: self.order })
    }
}

impl Denoiser for TractUnet {
    fn shape(&self) -> ImageShape {
        self.shape
    }

    fn denoise(&mut self, input: &[f16], timestep: u32, text: &[f16], out: &mut [f16]) -> Result<(), ModelError> {
        let [is, it, ix] = self.order;
        let expected = config::flow_len(self.shape);
        if out.len() != expected {
            return Err(ModelError::Shape { expected, got: out.len() });
        }
        self.session.run(
            |inputs| {
                fill_f32(&mut inputs[is], widen(input))?;
                fill_f32(&mut inputs[it], core::iter::once(timestep as f32))?;
                fill_f32(&mut inputs[ix], widen(text))
            },
            |y| {
                if y.len() != out.len() {
                    return Err(ModelError::Shape { expected: out.len(), got: y.len() });
                }
                for (o, v) in out.iter_mut().zip(y) {
                    *o = f16::from_f32(*v);
                }
                Ok(())
            },
        )
    }
}

/// The System-1 ViT-T through tract.
#[derive(Debug)]
pub struct TractVit {
    shape: ImageShape,
    session: Session,
}

impl TractVit {
    /// Loads a ViT-T that follows the contract in [`crate::config`] at `shape`, single-threaded.
    pub fn load(path: impl AsRef<Path>, shape: ImageShape) -> Result<Self, LoadError> {
        Self::load_with(path, shape, &RunnerOptions::default())
    }

    /// [`TractVit::load`] with explicit options.
    pub fn load_with(path: impl AsRef<Path>, shape: ImageShape, opts: &RunnerOptions) -> Result<Self, LoadError> {
        let path = path.as_ref();
        let obs = [1, config::VIT_IN_CHANNELS, shape.height, shape.width];
        let session = Session::load(path, &[(vit_io::INPUT, f32::datum_type(), &obs)], &[1, ACTION_DIM], opts)?;
        Ok(TractVit { shape, session })
    }

    /// tract's message for the last [`ModelError::Backend`].
    pub fn last_error(&self) -> Option<&str> {
        self.session.last_error.as_deref()
    }

    /// Another runner on the same loaded model (see [`TractUnet::fork`]).
    pub fn fork(&self) -> Result<Self, ModelError> {
        Ok(TractVit { shape: self.shape, session: self.session.fork().map_err(|_| ModelError::Backend)? })
    }
}

impl ActionHead for TractVit {
    fn shape(&self) -> ImageShape {
        self.shape
    }

    fn act(&mut self, input: &[f16], out: &mut [f32; ACTION_DIM]) -> Result<(), ModelError> {
        self.session.run(
            |inputs| fill_f32(&mut inputs[0], widen(input)),
            |y| {
                if y.len() != ACTION_DIM {
                    return Err(ModelError::Shape { expected: ACTION_DIM, got: y.len() });
                }
                out.copy_from_slice(y);
                Ok(())
            },
        )
    }
}
