"""Save and restore the WHOLE state of a running simulation: physics, runtime and controllers.

The sliding-horizon oracle branches the closed loop: it saves the state at tick t, runs each controller
for H ticks, and puts everything back exactly. "Everything" is more than ``qpos``/``qvel``: the motor
drivers' held command, the push in progress, the observation histories of both controllers, their last
actions, gait phases and heading offsets, the ONNX graphs' bound input/output buffers, the stability gate's
filters, the switcher's dwell counter, the task runner's segment clock, the state machine and the event
lists. Rather than enumerate those (and silently miss the next one somebody adds), :class:`Snapshot`
walks the object graph of the runtime and copies every piece of mutable state it finds:

* ``mujoco.MjData`` of the simulated robot: ``mj_copyData`` into a spare MjData (bit-exact, including
  contacts, warm start and sensor data), restored into the SAME buffers so every numpy view stays valid;
* numpy arrays: copied, restored in place (``np.copyto``: IO-bound ONNX buffers and views keep working);
* plain attributes (numbers, strings, None, tuples, frozen dataclasses): the reference is saved and set
  back; lists: their items are saved and restored by slice assignment (identity kept);
* ``numpy.random.Generator``: its bit-generator state;
* objects defined in this project (modules ``bat_deploy.*``, ``sim2sim.*``, ``robot_configs.*``) and
  dicts: walked recursively (once each, cycles are fine).

Not walked: models, ONNX sessions and bindings, functions, frozen dataclasses (immutable by contract) and
any object passed in ``exclude`` (e.g. the oracle itself, which must keep what it learned in a rollout).
Restoring is verified by the tests: a branch that is restored replays bit-identically.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable

import mujoco
import numpy as np

_PROJECT_MODULES = ("bat_deploy", "sim2sim", "robot_configs")
_IMMUTABLE = (int, float, bool, str, bytes, complex, type(None), np.generic)


def _is_project_object(obj: object) -> bool:
    mod = type(obj).__module__ or ""
    return mod.split(".")[0] in _PROJECT_MODULES and hasattr(obj, "__dict__")


def _is_frozen_dataclass(obj: object) -> bool:
    return dataclasses.is_dataclass(obj) and not isinstance(obj, type) and obj.__dataclass_params__.frozen


class Snapshot:
    """Captures the mutable state reachable from ``roots``; :meth:`restore` puts it back.

    Args:
        roots: Objects to capture (typically the Runtime; add perturbation schedulers and wrappers that
            the runtime does not reference).
        exclude: Objects never captured nor restored (their own state survives a restore).
    """

    def __init__(self, roots: Iterable[object], exclude: Iterable[object] = ()) -> None:
        self._exclude = {id(o) for o in exclude}
        self._arrays: list[tuple[np.ndarray, np.ndarray]] = []
        self._attrs: list[tuple[object, str, object]] = []
        self._items: list[tuple[object, object, object]] = []
        self._lists: list[tuple[list, list]] = []
        self._rngs: list[tuple[np.random.Generator, dict]] = []
        self._datas: list[tuple[mujoco.MjModel, mujoco.MjData, mujoco.MjData]] = []
        self._seen: set[int] = set()
        for r in roots:
            self._visit(r, None)
        self._seen.clear()

    # ------------------------------------------------------------------ capture
    def _visit(self, obj: object, model: mujoco.MjModel | None) -> None:
        """Capture the internals of a mutable container/object (its own reference is the parent's)."""
        oid = id(obj)
        if oid in self._seen or oid in self._exclude:
            return
        self._seen.add(oid)
        if isinstance(obj, np.ndarray):
            if obj.flags.writeable:  # read-only arrays (broadcast constants) cannot change
                self._arrays.append((obj, obj.copy()))
        elif isinstance(obj, mujoco.MjData):
            if model is not None:  # the simulated robot's data (scratch MjData of the gate is recomputed)
                spare = mujoco.MjData(model)
                mujoco.mj_copyData(spare, model, obj)
                self._datas.append((model, obj, spare))
        elif isinstance(obj, np.random.Generator):
            self._rngs.append((obj, obj.bit_generator.state))
        elif isinstance(obj, list):
            self._lists.append((obj, list(obj)))
            for v in obj:
                self._child(v, model)
        elif isinstance(obj, tuple):
            for v in obj:
                self._child(v, model)
        elif isinstance(obj, dict):
            for k, v in obj.items():
                self._items.append((obj, k, v))
                self._child(v, model)
        elif _is_project_object(obj) and not _is_frozen_dataclass(obj):
            attrs = vars(obj)
            mdl = attrs.get("model") if isinstance(attrs.get("model"), mujoco.MjModel) else None
            physics = mdl is not None and "step" in dir(type(obj)) and hasattr(obj, "apply_command")
            for k, v in attrs.items():
                self._attrs.append((obj, k, v))
                self._child(v, mdl if physics else None)

    def _child(self, v: object, model: mujoco.MjModel | None) -> None:
        if isinstance(v, _IMMUTABLE) or (callable(v) and not _is_project_object(v)):
            return
        if isinstance(v, np.ndarray | mujoco.MjData | np.random.Generator | list | tuple | dict):
            self._visit(v, model)
        elif _is_project_object(v):
            self._visit(v, None)

    # ------------------------------------------------------------------ restore
    def restore(self) -> None:
        """Put every captured piece of state back (the snapshot stays valid for further restores)."""
        for model, data, spare in self._datas:
            mujoco.mj_copyData(data, model, spare)
        for obj, k, v in self._attrs:
            setattr(obj, k, v)
        for d, k, v in self._items:
            d[k] = v
        for lst, saved in self._lists:
            lst[:] = saved
        for arr, saved in self._arrays:
            np.copyto(arr, saved)
        for rng, state in self._rngs:
            rng.bit_generator.state = state

    @property
    def size(self) -> dict[str, int]:
        """How much was captured (for tests and diagnostics)."""
        return {"arrays": len(self._arrays), "attrs": len(self._attrs), "lists": len(self._lists),
                "mjdata": len(self._datas), "rngs": len(self._rngs)}


__all__ = ["Snapshot"]


