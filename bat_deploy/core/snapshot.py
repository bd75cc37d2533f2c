"""Explicit save/restore of a run's state, for branching the closed loop (the sliding-horizon oracle,
rollouts from a state, tests that replay).

Each stateful part of a run says what it saves: a class lists its mutable attributes in ``STATE_FIELDS``
and inherits :class:`Stateful`; an attribute whose value is itself :class:`Stateful` is saved through it.
Restoring writes back INTO the same objects and buffers (``np.copyto``; lists by slice assignment), so
every numpy view, IO-bound ONNX buffer and reference held elsewhere stays valid (dicts: per key). Like MuJoCo's rollout
taking state in and giving state out, nothing is discovered by walking the object graph: what a class
does not list is, by contract, immutable after construction or recomputed before it is read.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np


class Stateful:
    """Mixin: :meth:`save_state` / :meth:`load_state` over the attributes named in ``STATE_FIELDS``."""

    STATE_FIELDS: ClassVar[tuple[str, ...]] = ()

    def save_state(self) -> dict[str, Any]:
        """A copy of this object's mutable state (pass it to :meth:`load_state`, any number of times)."""
        return {name: _save(getattr(self, name)) for name in self.STATE_FIELDS}

    def load_state(self, saved: dict[str, Any]) -> None:
        """Put back what :meth:`save_state` returned, in place."""
        for name, value in saved.items():
            _load(self, name, value)


class _Saved:
    """A Stateful attribute: which object it was (the attribute may be rebound later) and its state."""

    __slots__ = ("obj", "state")

    def __init__(self, obj: Stateful) -> None:
        self.obj = obj
        self.state = obj.save_state()


def _save(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.copy()
    if isinstance(value, Stateful):
        return _Saved(value)
    if isinstance(value, list):
        return [_save(v) for v in value]
    if isinstance(value, dict):
        return {k: _save(v) for k, v in value.items()}
    if isinstance(value, tuple) and any(isinstance(v, np.ndarray | Stateful) for v in value):
        return tuple(_save(v) for v in value)
    return value


def _restore_value(current: Any, saved: Any) -> Any:
    """The value to bind: ``current`` updated in place where it can be, else the saved value."""
    if isinstance(saved, np.ndarray):
        if isinstance(current, np.ndarray) and current.shape == saved.shape and current.flags.writeable:
            np.copyto(current, saved)
            return current
        return saved.copy()
    if isinstance(saved, _Saved):
        saved.obj.load_state(saved.state)
        return saved.obj
    if isinstance(saved, list):
        items = [_restore_value(current[i] if isinstance(current, list) and i < len(current) else None, v)
                 for i, v in enumerate(saved)]
        if isinstance(current, list):
            current[:] = items
            return current
        return items
    if isinstance(saved, dict):
        if isinstance(current, dict):
            for k, v in saved.items():
                current[k] = _restore_value(current.get(k), v)
            return current
        return {k: _restore_value(None, v) for k, v in saved.items()}
    if isinstance(saved, tuple):
        cur = current if isinstance(current, tuple) and len(current) == len(saved) else (None,) * len(saved)
        return tuple(_restore_value(c, v) for c, v in zip(cur, saved, strict=True))
    return saved


def _load(obj: object, name: str, saved: Any) -> None:
    current = getattr(obj, name, None)
    value = _restore_value(current, saved)
    if value is not current:
        setattr(obj, name, value)


__all__ = ["Stateful"]
