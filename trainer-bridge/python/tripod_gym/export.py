"""``python -m tripod_gym export RUN [--out policy.onnx]``: a trained run as one ONNX file
from observation to action, the policy file every consumer runs (the ``tripod`` binary,
:func:`tripod_gym.policies.load`, rollouts, evaluation, the robot).

The graph holds, in order: VecNormalize's observation normalisation and clip
(``clip((obs - mean) / sqrt(var + eps), -clip_obs, clip_obs)``), the deterministic actor
(PPO: the policy MLP and ``action_net``; SAC: ``latent_pi``, ``mu`` and the tanh squash,
rescaled to the action bounds), and the action clipping that SB3's ``predict`` applies. A
mirror-symmetric PPO policy (:class:`tripod_gym.symmetry.MirrorPolicy`) runs its MLP on the
normalised observation and on its mirror, and averages the first with the mirrored second; a
critic's privileged blocks (:mod:`tripod_gym.critic`), which its actor never reads, are
dropped with their normalisation statistics. Input
``observation`` ``[batch, obs_dim]``, output ``action`` ``[batch, 9]``, float32.

The exporter builds the graph with ``onnx.helper`` from the trained weights, at opset 17, in
one self-contained file. Why not ``torch.onnx.export``: since torch 2.9 its default (dynamo)
exporter needs ``onnxscript`` and may write the weights to a separate ``.onnx.data`` file, and
the TorchScript exporter is deprecated; neither holds the normalisation or the clipping,
which live outside the torch module. The graph here is a handful of Gemm and activation
nodes, the same bytes for the same weights, and the parity test checks it against SB3's own
``predict`` on recorded observations.

The file's metadata (``tripod_gym.*``) states the policy's contract: format version, task,
observation layout (block names, sizes, units), action map (nominal pose, scale, mode,
limits), joint order, control period, and the full env config as TOML; loading checks it
against the env or robot the policy is asked to drive.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from . import _native
from .errors import ExportError

__all__ = ["ActorSpec", "OPSET", "build_onnx", "export", "reference_forward"]

#: The ONNX operator set of exported files (tract is tested on 9-18; onnxruntime runs all).
OPSET = 17
#: The ONNX IR version written (the one that goes with opset 17).
IR_VERSION = 8

_ACTIVATIONS = {"Tanh": "Tanh", "ReLU": "Relu", "ELU": "Elu", "Sigmoid": "Sigmoid"}


@dataclass
class ActorSpec:
    """A deterministic MLP actor and what surrounds it, as plain arrays."""

    #: ``(weight (out, in), bias (out,))`` per layer, float32; the last is the output layer.
    layers: list[tuple[NDArray[np.float32], NDArray[np.float32]]]
    #: Hidden activation: ``Tanh``, ``ReLU``, ``ELU`` or ``Sigmoid`` (torch's class names).
    activation: str
    #: SAC: tanh on the output, then rescaled from [-1, 1] to the bounds.
    squash: bool
    action_low: NDArray[np.float32]
    action_high: NDArray[np.float32]
    #: VecNormalize's statistics (None: no observation normalisation).
    obs_mean: NDArray[np.float64] | None = None
    obs_var: NDArray[np.float64] | None = None
    obs_epsilon: float = 1e-8
    obs_clip: float = 10.0
    #: Mirror symmetrisation: ``(M_s, M_a)``, the signed permutation matrices of the
    #: observation and action (None: a plain MLP).
    mirror: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
    #: Extra metadata entries (algo, run).
    info: dict[str, str] = field(default_factory=dict)


def reference_forward(spec: ActorSpec, obs: NDArray[Any]) -> NDArray[np.float32]:
    """The actor in numpy (float64), the reference the golden file's actions come from."""
    x = np.asarray(obs, np.float64)
    if spec.obs_mean is not None and spec.obs_var is not None:
        x = np.clip((x - spec.obs_mean) / np.sqrt(spec.obs_var + spec.obs_epsilon),
                    -spec.obs_clip, spec.obs_clip)
    acts: dict[str, Callable[[NDArray[np.float64]], NDArray[np.float64]]] = {
        "Tanh": np.tanh, "ReLU": lambda v: np.maximum(v, 0.0),
        "ELU": lambda v: np.where(v > 0, v, np.expm1(np.minimum(v, 0.0))),
        "Sigmoid": lambda v: 1.0 / (1.0 + np.exp(-v))}
    act = acts[spec.activation]

    def mlp(x: NDArray[np.float64]) -> NDArray[np.float64]:
        for k, (w, b) in enumerate(spec.layers):
            x = x @ np.asarray(w, np.float64).T + b
            if k < len(spec.layers) - 1:
                x = act(x)
        return x

    if spec.mirror is None:
        x = mlp(x)
    else:
        m_obs, m_act = spec.mirror
        x = 0.5 * (mlp(x) + mlp(x @ m_obs.T) @ m_act.T)
    low, high = spec.action_low.astype(np.float64), spec.action_high.astype(np.float64)
    if spec.squash:
        x = low + 0.5 * (np.tanh(x) + 1.0) * (high - low)
    return np.clip(x, low, high).astype(np.float32)


def build_onnx(spec: ActorSpec, config_toml: str) -> bytes:
    """The policy file's bytes for `spec`, driving envs of `config_toml` (its contract and
    config go into the metadata)."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    if spec.activation not in _ACTIVATIONS:
        raise ExportError(f"activation {spec.activation!r}: the exporter knows {sorted(_ACTIVATIONS)}")
    obs_dim = int(spec.layers[0][0].shape[1])
    act_dim = int(spec.layers[-1][0].shape[0])
    inits: list[Any] = []
    nodes: list[Any] = []

    def const(name: str, value: NDArray[Any]) -> str:
        if name not in {i.name for i in inits}:
            inits.append(numpy_helper.from_array(np.asarray(value, np.float32), name))
        return name

    def mlp(x: str, branch: str) -> str:
        """The MLP's nodes on `x` (the weights are shared between branches)."""
        for k, (w, b) in enumerate(spec.layers):
            y = f"{branch}layer{k}"
            nodes.append(helper.make_node("Gemm", [x, const(f"layer{k}.weight", w),
                                                   const(f"layer{k}.bias", b)], [y], transB=1))
            x = y
            if k < len(spec.layers) - 1:
                nodes.append(helper.make_node(_ACTIVATIONS[spec.activation], [x], [f"{y}.act"]))
                x = f"{y}.act"
        return x

    x = "observation"
    if spec.obs_mean is not None and spec.obs_var is not None:
        std = np.sqrt(np.asarray(spec.obs_var, np.float64) + spec.obs_epsilon)
        nodes.append(helper.make_node("Sub", [x, const("obs_mean", spec.obs_mean)], ["obs_centred"]))
        nodes.append(helper.make_node("Div", ["obs_centred", const("obs_std", std)], ["obs_scaled"]))
        nodes.append(helper.make_node("Clip", ["obs_scaled", const("obs_clip_low", np.array(-spec.obs_clip)),
                                               const("obs_clip_high", np.array(spec.obs_clip))],
                                      ["obs_normalised"]))
        x = "obs_normalised"
    if spec.mirror is None:
        x = mlp(x, "")
    else:
        m_obs, m_act = spec.mirror
        nodes.append(helper.make_node("MatMul", [x, const("mirror_obs", m_obs.T)], ["obs_mirrored"]))
        own = mlp(x, "")
        mirrored = mlp("obs_mirrored", "mirrored.")
        nodes.append(helper.make_node("MatMul", [mirrored, const("mirror_action", m_act.T)],
                                      ["mirrored.action"]))
        nodes.append(helper.make_node("Add", [own, "mirrored.action"], ["branch_sum"]))
        nodes.append(helper.make_node("Mul", ["branch_sum", const("half", np.array(0.5))], ["symmetric"]))
        x = "symmetric"
    low, high = np.asarray(spec.action_low, np.float32), np.asarray(spec.action_high, np.float32)
    if spec.squash:
        nodes.append(helper.make_node("Tanh", [x], ["squashed"]))
        half = 0.5 * (high.astype(np.float64) - low.astype(np.float64))
        nodes.append(helper.make_node("Add", ["squashed", const("one", np.array(1.0))], ["squashed_plus_one"]))
        nodes.append(helper.make_node("Mul", ["squashed_plus_one", const("action_half_range", half)], ["scaled"]))
        nodes.append(helper.make_node("Add", ["scaled", const("action_low", low)], ["unscaled"]))
        x = "unscaled"
    nodes.append(helper.make_node("Max", [x, const("action_low_bound", low)], ["above_low"]))
    nodes.append(helper.make_node("Min", ["above_low", const("action_high_bound", high)], ["action"]))
    graph = helper.make_graph(
        nodes, "tripod_gym_policy",
        [helper.make_tensor_value_info("observation", TensorProto.FLOAT, ["batch", obs_dim])],
        [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["batch", act_dim])],
        initializer=inits,
    )
    model = helper.make_model(graph, producer_name="tripod_gym.export",
                              producer_version=_native.__version__,
                              opset_imports=[helper.make_opsetid("", OPSET)])
    model.ir_version = IR_VERSION
    model.doc_string = ("tripod-gym policy: observation -> normalisation -> deterministic actor -> "
                        "action clipping; contract in the tripod_gym.* metadata")
    entries = dict(_native.policy_metadata(config_toml))
    entries.update({f"tripod_gym.{k}": v for k, v in spec.info.items()})
    helper.set_model_props(model, entries)
    onnx.checker.check_model(model, full_check=True)
    return bytes(model.SerializeToString())


def actor_spec(model: Any, vecnorm: Any | None) -> ActorSpec:
    """The deterministic actor of an SB3 PPO or SAC model, with its VecNormalize."""
    import torch
    from stable_baselines3.common.torch_layers import FlattenExtractor

    policy = model.policy
    mirror = None
    keep: int | None = None  # the actor's inputs: the critic's blocks after them are dropped

    def linears(seq: torch.nn.Module) -> list[torch.nn.Linear]:
        mods = list(seq.children()) if isinstance(seq, torch.nn.Sequential) else [seq]
        return [m for m in mods if isinstance(m, torch.nn.Linear)]

    def arrays(layers: list[torch.nn.Linear]) -> list[tuple[NDArray[np.float32], NDArray[np.float32]]]:
        return [(m.weight.detach().cpu().numpy().astype(np.float32),
                 m.bias.detach().cpu().numpy().astype(np.float32)) for m in layers]

    if hasattr(policy, "mlp_extractor"):  # PPO / A2C
        # gSDE changes the exploration noise only: the deterministic action is still
        # action_net of the actor's latent. A squashed output is not handled.
        if getattr(policy, "squash_output", False):
            raise ExportError("PPO with a squashed output: the exporter handles the unsquashed Gaussian MLP policy")
        if not isinstance(policy.pi_features_extractor, FlattenExtractor):
            raise ExportError(f"features extractor {type(policy.pi_features_extractor).__name__}: only Flatten")
        from .symmetry import MirrorPolicy

        head: Any = policy.action_net
        if isinstance(policy, MirrorPolicy):
            head = policy.action_net.linear
            keep = policy.actor_obs_dim
            mirror = (policy.maps.obs_matrix()[:keep, :keep], policy.maps.act_matrix())
        layers = linears(policy.mlp_extractor.policy_net) + [head]
        activation, squash = type(policy.activation_fn()).__name__, False
    elif hasattr(policy, "actor"):  # SAC / TD3-style actor
        actor = policy.actor
        if getattr(actor, "use_sde", False):
            raise ExportError("SAC with gSDE: the exporter handles the squashed Gaussian actor")
        if not isinstance(actor.features_extractor, FlattenExtractor):
            raise ExportError(f"features extractor {type(actor.features_extractor).__name__}: only Flatten")
        layers = linears(actor.latent_pi) + [actor.mu]
        acts = [type(m).__name__ for m in actor.latent_pi.children() if not isinstance(m, torch.nn.Linear)]
        activation, squash = (acts[0] if acts else "ReLU"), True
    else:
        raise ExportError(f"policy {type(policy).__name__}: the exporter handles PPO and SAC")
    weights = arrays(layers)
    if keep is not None:
        weights[0] = (np.ascontiguousarray(weights[0][0][:, :keep]), weights[0][1])
    space = model.action_space
    spec = ActorSpec(layers=weights, activation=activation, squash=squash,
                     action_low=np.asarray(space.low, np.float32),
                     action_high=np.asarray(space.high, np.float32), mirror=mirror)
    if vecnorm is not None and getattr(vecnorm, "norm_obs", True):
        spec.obs_mean = np.asarray(vecnorm.obs_rms.mean, np.float64)[:keep]
        spec.obs_var = np.asarray(vecnorm.obs_rms.var, np.float64)[:keep]
        spec.obs_epsilon = float(vecnorm.epsilon)
        spec.obs_clip = float(vecnorm.clip_obs)
    return spec


def export(run: Path, out: Path | None = None) -> Path:
    """Writes RUN's policy file (default ``RUN/policy.onnx``) and returns its path."""
    import pickle

    import yaml

    from .train import ALGOS, algo_class

    run = Path(run)
    if not (run / "model.zip").is_file() or not (run / "config.toml").is_file():
        raise ExportError(f"{run}: not a run folder (no model.zip and config.toml)")
    hp = yaml.safe_load((run / "hyperparams.yml").read_text()) if (run / "hyperparams.yml").exists() else {}
    algo = str(hp.get("algo", "ppo"))
    if algo not in ALGOS:
        raise ExportError(f"algo {algo!r}: the exporter handles {' and '.join(ALGOS)}")
    model = algo_class(algo).load(run / "model.zip", device="cpu")
    vecnorm = None
    if (run / "vecnormalize.pkl").exists():
        with open(run / "vecnormalize.pkl", "rb") as f:
            vecnorm = pickle.load(f)
    spec = actor_spec(model, vecnorm)
    spec.info = {"algo": algo, "run": run.resolve().name}
    data = build_onnx(spec, (run / "config.toml").read_text())
    out = run / "policy.onnx" if out is None else Path(out)
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_bytes(data)
    tmp.replace(out)
    return out


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m tripod_gym export", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", type=Path, help="run folder written by `python -m tripod_gym train`")
    p.add_argument("--out", type=Path, default=None, help="output file (default: RUN/policy.onnx)")
    a = p.parse_args(argv)
    try:
        path = export(a.run, a.out)
    except ExportError as e:
        print(f"tripod_gym export: error: {e}", file=sys.stderr)
        sys.exit(1)
    from .policies import load

    policy = load(path)
    c = policy.contract
    print(f"wrote {path} ({path.stat().st_size / 1e3:.1f} kB): task {c['task']}, observation "
          f"{policy.observation_dim}, control period {c['control_dt_secs']} s, checked by loading it in Rust")


if __name__ == "__main__":
    main()
