"""ONNX Runtime session with inputs and outputs bound to preallocated numpy buffers.

One intra-op thread, sequential execution (ONNX Runtime's default thread pool has a much worse p99
when cores are shared; ``bat-deploy bench`` measures both). ``run()`` allocates nothing: ORT reads
the input buffers and writes the output buffers in place through IO binding.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import onnxruntime as ort

from bat_deploy.core.errors import ConfigError
from bat_deploy.core.snapshot import Stateful
from bat_deploy.core.spec import ControllerSpec


def make_session(path: str | Path) -> ort.InferenceSession:
    """A single-threaded CPU session for ``path``; a missing or unreadable file is a ConfigError."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(path, "", "ONNX file does not exist")
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    so.log_severity_level = 3
    try:
        return ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
    except Exception as exc:  # ORT raises several unrelated types for a corrupt file
        raise ConfigError(path, "", f"is not a loadable ONNX model: {exc}") from None


def _static_shape(shape: list) -> tuple[int, ...]:
    """A graph's declared shape with symbolic (batch) dimensions read as 1."""
    return tuple(d if isinstance(d, int) else 1 for d in shape)


class OnnxPolicy(Stateful):
    """A policy graph checked against its spec, with bound buffers.

    Attributes:
        inputs: Input buffers by name (float32, spec shapes); fill them, then call :meth:`run`.
        outputs: Output buffers by name (float32, graph shapes), written by :meth:`run`.
    """

    STATE_FIELDS = ("inputs", "outputs")

    def __init__(self, path: str | Path, spec: ControllerSpec, label: str | None = None) -> None:
        self.path = Path(path)
        self.spec = spec
        label = label or str(self.path)
        self.session = make_session(self.path)
        graph_in = {i.name: _static_shape(i.shape) for i in self.session.get_inputs()}
        graph_out = {o.name: _static_shape(o.shape) for o in self.session.get_outputs()}
        declared_in = {i.name: i.shape for i in spec.inputs}
        if set(graph_in) != set(declared_in):
            raise ConfigError(label, "inputs", f"graph inputs are {sorted(graph_in)} but the spec "
                                               f"'{spec.name}' declares {sorted(declared_in)}")
        for name, shape in declared_in.items():
            if math.prod(graph_in[name]) != math.prod(shape):
                raise ConfigError(label, f"inputs.{name}", f"graph input has shape {list(graph_in[name])}; the spec "
                                                           f"'{spec.name}' expects {list(shape)}")
        for name, shape in spec.outputs.items():
            if name not in graph_out:
                raise ConfigError(label, f"outputs.{name}", f"graph has no output {name!r}; it has "
                                                            f"{sorted(graph_out)}")
            if math.prod(graph_out[name]) != math.prod(shape):
                raise ConfigError(label, f"outputs.{name}", f"graph output has shape {list(graph_out[name])}; "
                                                            f"the spec expects {list(shape)}")
        self.inputs = {name: np.zeros(graph_in[name], dtype=np.float32) for name in graph_in}
        self.outputs = {name: np.zeros(shape, dtype=np.float32) for name, shape in graph_out.items()}
        self._binding = self.session.io_binding()
        for name, buf in self.inputs.items():
            self._binding.bind_input(name, "cpu", 0, np.float32, buf.shape, buf.ctypes.data)
        for name, buf in self.outputs.items():
            self._binding.bind_output(name, "cpu", 0, np.float32, buf.shape, buf.ctypes.data)

    @property
    def metadata(self) -> dict[str, str]:
        """The graph's ``metadata_props`` (e.g. holosoma's ``dof_names``, ``kp``, ``kd`` as JSON strings)."""
        return dict(self.session.get_modelmeta().custom_metadata_map)

    def reset_buffers(self) -> None:
        """Zero every bound input and output buffer (as freshly opened)."""
        for buf in (*self.inputs.values(), *self.outputs.values()):
            buf.fill(0.0)

    def run(self) -> None:
        """Run the graph on the bound input buffers, writing the bound output buffers."""
        self.session.run_with_iobinding(self._binding)
