"""Policy export: TorchScript and ONNX actors with normalisation and scaling baked in.

Both files map raw observations ``(B, D)`` float32 (the env's order, see :mod:`sim.sensing`) to
physical actions ``(B, 2)`` = (v m/s, omega rad/s): a deployed robot or the scene needs nothing
else of navstudy to run a policy.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import nn

from sim.files import atomic_write
from trainer.learner import Learner
from trainer.rundir import RunFile
from trainer.td3bc import Actor, Normalizer

TORCHSCRIPT, ONNX = RunFile.TORCHSCRIPT, RunFile.ONNX


class ExportedPolicy(nn.Module):
    """normalise -> actor -> scale to the action bounds."""

    def __init__(self, normalizer: Normalizer, actor: Actor, low: torch.Tensor,
                 high: torch.Tensor) -> None:
        super().__init__()
        self.normalizer = normalizer
        self.actor = actor
        self.register_buffer("low", low.float())
        self.register_buffer("high", high.float())

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        u = self.actor(self.normalizer(obs))
        return self.low + (u + 1.0) * 0.5 * (self.high - self.low)


def exported_module(learner: Learner, run: int = 0) -> ExportedPolicy:
    """A CPU copy of run ``run``'s deterministic policy, in eval mode (either learner: both
    write the same ``state_dict``)."""
    state = learner.state_dict(run)
    norm = Normalizer(learner.obs_dim)
    norm.load_state_dict({k: v.cpu() for k, v in state["normalizer"].items()})
    actor = Actor(learner.obs_dim, learner.config.hidden)
    actor.load_state_dict({k: v.cpu() for k, v in state["actor"].items()})
    return ExportedPolicy(norm.cpu(), actor.cpu(), torch.as_tensor(learner.low),
                          torch.as_tensor(learner.high)).eval()


def export_policy(learner: Learner, out_dir: str | Path, run: int = 0) -> dict[str, Path]:
    """Write run ``run``'s ``policy.ts`` (TorchScript) and ``policy.onnx``; returns their
    paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    module = exported_module(learner, run)
    ts_path = out_dir / TORCHSCRIPT
    torch.jit.save(torch.jit.script(module), ts_path)
    onnx_path = out_dir / ONNX
    with atomic_write(onnx_path) as f:
        f.write(onnx_model(module).SerializeToString())
    return {"torchscript": ts_path, "onnx": onnx_path}


def onnx_model(module: ExportedPolicy):
    """The policy as an ONNX graph, built node by node: the same operations in the same order
    as :meth:`ExportedPolicy.forward` (normalise, MatMul + Add and Relu per layer, Tanh, scale).

    (decision) Built directly rather than traced by ``torch.onnx.export``: the exporter's first
    call in a process imports and runs its tracing stack, ~12 s of a fast training's wall time
    (``navstudy bench train --end-to-end``: 39 % of a 2-epoch run), for a graph of a dozen nodes.
    Opset 17 (every onnxruntime since 1.11 reads it); the batch dimension is dynamic.
    """
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    inits, nodes = [], []

    def const(name: str, value: torch.Tensor) -> str:
        inits.append(numpy_helper.from_array(value.detach().cpu().numpy().astype(np.float32),
                                             name))
        return name

    def node(op: str, *inputs: str) -> str:
        out = f"{op.lower()}_{len(nodes)}"
        nodes.append(helper.make_node(op, list(inputs), [out]))
        return out

    x = node("Sub", "obs", const("mean", module.normalizer.mean))
    x = node("Div", x, const("std", module.normalizer.std))
    linears = [m for m in module.actor.net if isinstance(m, nn.Linear)]
    for i, lin in enumerate(linears):
        x = node("MatMul", x, const(f"w{i}", lin.weight.t()))
        x = node("Add", x, const(f"b{i}", lin.bias))
        if i < len(linears) - 1:
            x = node("Relu", x)
    x = node("Tanh", x)
    # low + (u + 1) * 0.5 * (high - low), evaluated left to right as forward() does
    x = node("Add", x, const("one", torch.tensor(1.0)))
    x = node("Mul", x, const("half", torch.tensor(0.5)))
    x = node("Mul", x, const("range", module.high - module.low))
    nodes.append(helper.make_node("Add", [const("low", module.low), x], ["action"]))
    graph = helper.make_graph(
        nodes, "navstudy_policy",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", len(
            module.normalizer.mean)])],
        [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["batch", 2])], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)],
                              producer_name="navstudy", ir_version=8)
    onnx.checker.check_model(model)
    return model


def load_torchscript_policy(path: str | Path):
    """A ``(N, D) -> (N, 2)`` numpy policy from an exported TorchScript file."""
    module = torch.jit.load(str(path), map_location="cpu").eval()

    @torch.no_grad()
    def policy(obs: np.ndarray) -> np.ndarray:
        return module(torch.as_tensor(obs, dtype=torch.float32)).numpy()

    return policy
