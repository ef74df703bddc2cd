//! Learned policies: an ONNX file from observation to action (written by `python -m
//! tripod_gym export`), run with tract (pure Rust, no shared library).
//!
//! The file's interface: input `observation` `[batch, obs_dim]` and output `action`
//! `[batch, 9]`, float32; the graph holds the observation normalisation, the deterministic
//! actor and the action clipping, so nothing outside it transforms either. Its metadata
//! holds the [`PolicyContract`] and the env config it was trained with. The model is planned
//! once per batch size at load; a step copies the observations into the plan's input tensor
//! and the actions out of its output, and reuses the planned state.

use std::collections::HashMap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

use tract_onnx::prelude::*;
use tripod_env::{EnvConfig, NUM_JOINTS};

use crate::contract::PolicyContract;
use crate::error::{Error, Result};

/// Name of the graph's input.
pub const INPUT_NAME: &str = "observation";
/// Name of the graph's output.
pub const OUTPUT_NAME: &str = "action";

/// A policy file, read and checked, not yet planned for a batch size.
#[derive(Clone, Debug)]
pub struct OnnxModel {
    path: PathBuf,
    proto: tract_onnx::pb::ModelProto,
    contract: PolicyContract,
    env_config: EnvConfig,
    metadata: HashMap<String, String>,
}

impl OnnxModel {
    /// Reads `path`: a corrupt or truncated file, a graph without the format's input and
    /// output, or metadata without a valid contract is an [`Error::BadFile`].
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        let bad = |reason: String| Error::BadFile {
            path: path.clone(),
            reason,
        };
        let bytes = std::fs::read(&path).map_err(|e| bad(e.to_string()))?;
        // tract's decoder returns errors for malformed protobuf; the guard keeps any panic
        // on hostile input a typed error too.
        let proto = catch_unwind(AssertUnwindSafe(|| {
            tract_onnx::onnx().proto_model_for_read(&mut bytes.as_slice())
        }))
        .map_err(|_| bad("the ONNX decoder panicked on it".into()))?
        .map_err(|e| bad(format!("not a valid ONNX file ({e})")))?;
        let graph = proto
            .graph
            .as_ref()
            .ok_or_else(|| bad("the ONNX model has no graph".into()))?;
        let inputs: Vec<&str> = graph.input.iter().map(|i| i.name.as_str()).collect();
        let outputs: Vec<&str> = graph.output.iter().map(|o| o.name.as_str()).collect();
        if inputs != [INPUT_NAME] || outputs != [OUTPUT_NAME] {
            return Err(bad(format!(
                "the graph's inputs {inputs:?} and outputs {outputs:?} are not [{INPUT_NAME:?}] and [{OUTPUT_NAME:?}]"
            )));
        }
        let metadata: HashMap<String, String> = proto
            .metadata_props
            .iter()
            .map(|p| (p.key.clone(), p.value.clone()))
            .collect();
        let (contract, env_config) = PolicyContract::from_metadata(&metadata).map_err(bad)?;
        let model = Self {
            path,
            proto,
            contract,
            env_config,
            metadata,
        };
        // Plan and run it once, so a graph that does not compute [1, 9] fails here.
        let mut probe = model.plan(1)?;
        let obs = vec![0.0; model.contract.observation_dim()];
        let mut action = [0.0; NUM_JOINTS];
        probe
            .act(&obs, &mut action)
            .map_err(|e| model.bad(e.to_string()))?;
        Ok(model)
    }

    fn bad(&self, reason: String) -> Error {
        Error::BadFile {
            path: self.path.clone(),
            reason,
        }
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The contract the policy was trained under.
    pub fn contract(&self) -> &PolicyContract {
        &self.contract
    }

    /// The full env config it was trained with.
    pub fn env_config(&self) -> &EnvConfig {
        &self.env_config
    }

    /// Every metadata entry of the file.
    pub fn metadata(&self) -> &HashMap<String, String> {
        &self.metadata
    }

    /// The model planned for batches of `batch` observations.
    pub fn plan(&self, batch: usize) -> Result<OnnxPolicy> {
        let obs_dim = self.contract.observation_dim();
        let plan = (|| -> TractResult<_> {
            let model = tract_onnx::onnx()
                .model_for_proto_model(&self.proto)?
                .with_input_fact(0, f32::fact([batch, obs_dim]).into())?;
            let plan = model.into_optimized()?.into_runnable()?;
            let state = TypedSimpleState::new(&plan)?;
            Ok((plan, state))
        })();
        let (plan, state) = plan.map_err(|e| self.bad(format!("cannot plan the graph: {e}")))?;
        Ok(OnnxPolicy {
            _plan: plan,
            state,
            batch,
            obs_dim,
        })
    }
}

/// A learned policy planned for a fixed batch size; stateless between steps.
#[derive(Debug)]
pub struct OnnxPolicy {
    _plan: Arc<TypedRunnableModel>,
    state: TypedSimpleState,
    batch: usize,
    obs_dim: usize,
}

impl OnnxPolicy {
    /// Batch size it was planned for.
    pub fn batch(&self) -> usize {
        self.batch
    }

    /// Actions (`batch * 9`) for observations (`batch * obs_dim`, row-major).
    pub fn act(&mut self, obs: &[f32], actions: &mut [f32]) -> Result<()> {
        let expected = self.batch * self.obs_dim;
        if obs.len() != expected {
            return Err(Error::BufferSize {
                name: "observations",
                expected,
                actual: obs.len(),
            });
        }
        if actions.len() != self.batch * NUM_JOINTS {
            return Err(Error::BufferSize {
                name: "actions",
                expected: self.batch * NUM_JOINTS,
                actual: actions.len(),
            });
        }
        let mut run = || -> TractResult<()> {
            let input = Tensor::from_shape(&[self.batch, self.obs_dim], obs)?;
            let out = self.state.run(tvec!(input.into_tvalue()))?;
            let out = out
                .first()
                .ok_or_else(|| TractError::msg("the graph has no output"))?;
            let view = out.try_as_plain_ram()?;
            let values = view.as_slice::<f32>()?;
            if values.len() != actions.len() {
                return Err(TractError::msg(format!(
                    "the graph computes {} values for {} observations, expected {}",
                    values.len(),
                    self.batch,
                    actions.len()
                )));
            }
            actions.copy_from_slice(values);
            Ok(())
        };
        run().map_err(|e| Error::Inference(e.to_string()))
    }
}
