"""Pickling and deep-copying of :class:`~maup_mj.mujoco_backend.MujocoBackend`.

A backend pickles and deep-copies (SuperSuit's concat_vec_envs_v1, process-based
vectorisers): MjSpec cannot be pickled, so the state is the constructor arguments (an arena as
MJCF text and assets), the MuJoCo integration state of every physics chunk (mj_getState /
mj_setState) and, by attribute name, every writable NumPy array and plain scalar of the
backend and of the project objects it holds (controller, reference, rotor power, chunk
plans). Restoring rebuilds the backend with the same arguments and copies the values into the
new arrays in place, so the compiled slot loop's views stay valid; process-specific scalars
(C addresses) are not copied.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

from maup_mj.mujoco_chunks import PhysicsChunk

STATE_DEPTH = 4
"""How deep :func:`collect_values` follows project objects, lists and tuples."""

_NOT_STATE = ("_constructor_arguments", "_thread_pool")
"""Attributes that are not part of a backend's state (arguments are pickled separately)."""


class PicklableArena:
    """An arena (dm_control ``mjcf.RootElement`` or :class:`mujoco.MjSpec`) as MJCF text."""

    def __init__(self, xml: str, assets: dict[str, bytes]) -> None:
        self.xml = xml
        self.assets = assets

    @classmethod
    def of(cls, arena: object) -> PicklableArena:
        if isinstance(arena, PicklableArena):
            return arena
        if isinstance(arena, mujoco.MjSpec):
            return cls(arena.copy().to_xml(), dict(arena.assets))
        if hasattr(arena, "to_xml_string") and hasattr(arena, "get_assets"):
            return cls(arena.to_xml_string(), dict(arena.get_assets()))
        raise ValueError(f"cannot pickle an arena of type {type(arena).__name__}")

    def spec(self) -> mujoco.MjSpec:
        return mujoco.MjSpec.from_string(self.xml, assets=self.assets)


def picklable_arguments(
    arguments: tuple[tuple, dict[str, Any]],
) -> tuple[tuple, dict[str, Any]]:
    """Constructor arguments with the arena (if any) as a :class:`PicklableArena`."""
    args, kwargs = arguments
    kwargs = dict(kwargs)
    if kwargs.get("arena") is not None:
        kwargs["arena"] = PicklableArena.of(kwargs["arena"])
    return args, kwargs


def unpickled_arguments(
    arguments: tuple[tuple, dict[str, Any]],
) -> tuple[tuple, dict[str, Any]]:
    """Constructor arguments with a pickled arena turned back into an MjSpec."""
    args, kwargs = arguments
    kwargs = dict(kwargs)
    if isinstance(kwargs.get("arena"), PicklableArena):
        kwargs["arena"] = kwargs["arena"].spec()
    return args, kwargs


def physics_states(chunks: Sequence[PhysicsChunk]) -> list[tuple[np.ndarray, list]]:
    """Integration state and warning counters (number, lastinfo) of every chunk."""
    signature = mujoco.mjtState.mjSTATE_INTEGRATION
    physics = []
    for chunk in chunks:
        state = np.empty(mujoco.mj_stateSize(chunk.model, signature))
        mujoco.mj_getState(chunk.model, chunk.data, state, signature)
        warnings_seen = [(int(w.number), int(w.lastinfo)) for w in chunk.data.warning]
        physics.append((state, warnings_seen))
    return physics


def restore_physics_states(
    chunks: Sequence[PhysicsChunk], physics: Sequence[tuple[np.ndarray, list]]
) -> None:
    """Write :func:`physics_states` back into freshly built chunks of the same layout."""
    signature = mujoco.mjtState.mjSTATE_INTEGRATION
    if len(physics) != len(chunks):
        raise ValueError("pickled backend has a different number of physics chunks")
    for chunk, (saved, warnings_seen) in zip(chunks, physics, strict=True):
        mujoco.mj_setState(chunk.model, chunk.data, saved, signature)
        mujoco.mj_forward(chunk.model, chunk.data)
        for warning, (number, lastinfo) in zip(chunk.data.warning, warnings_seen, strict=True):
            warning.number, warning.lastinfo = number, lastinfo


class PicklableBackend:
    """Pickling and copying for a backend with physics chunks (``self._chunks``).

    It records the constructor arguments at creation; unpickling calls ``__init__`` with them
    and then writes the saved values into the new backend (see the module docstring).
    """

    _chunks: list[PhysicsChunk]

    def __new__(cls, *args: object, **kwargs: object) -> PicklableBackend:
        instance = super().__new__(cls)
        instance._constructor_arguments = (args, dict(kwargs))
        return instance

    def __getstate__(self) -> dict[str, object]:
        values: dict[str, object] = {}
        collect_values(self, "", values, set(), 0)
        return {
            "arguments": picklable_arguments(self._constructor_arguments),
            "physics": physics_states(self._chunks),
            "values": values,
        }

    def __setstate__(self, state: dict[str, object]) -> None:
        args, kwargs = unpickled_arguments(state["arguments"])
        self.__init__(*args, **kwargs)
        self._constructor_arguments = (args, kwargs)
        restore_physics_states(self._chunks, state["physics"])
        restore_values(self, "", state["values"], set(), 0)


def _is_project_object(value: object) -> bool:
    return type(value).__module__.startswith("maup_mj") and hasattr(value, "__dict__")


def _is_plain_scalar(name: str, value: object) -> bool:
    # C addresses (of mj_step, MjModel, MjData) belong to the process, not the state.
    return isinstance(value, bool | int | float | np.generic) and "address" not in name


def _followed(value: object, depth: int) -> bool:
    """Whether the state walk descends into ``value`` at ``depth``."""
    return depth < STATE_DEPTH and (_is_project_object(value) or isinstance(value, list | tuple))


def _state_items(owner: object) -> list[tuple[str, object]]:
    if isinstance(owner, list | tuple):
        return [(f"[{index}]", item) for index, item in enumerate(owner)]
    return [(f".{name}", value) for name, value in vars(owner).items() if name not in _NOT_STATE]


def collect_values(
    owner: object, path: str, out: dict[str, object], seen: set[int], depth: int
) -> None:
    """Copies of the writable arrays and plain scalars reachable from ``owner``, by path."""
    if id(owner) in seen:
        return
    seen.add(id(owner))
    frozen = dataclasses.is_dataclass(owner) and owner.__dataclass_params__.frozen
    for name, value in _state_items(owner):
        key = path + name
        if isinstance(value, np.ndarray):
            if value.flags.writeable:
                out[key] = value.copy()
        elif _is_plain_scalar(name, value) and not frozen and not isinstance(owner, tuple):
            out[key] = value
        elif _followed(value, depth):
            collect_values(value, key, out, seen, depth + 1)


def restore_values(
    owner: object, path: str, values: dict[str, object], seen: set[int], depth: int
) -> None:
    """Write :func:`collect_values`' copies back: arrays in place, scalars by attribute."""
    if id(owner) in seen:
        return
    seen.add(id(owner))
    for name, value in _state_items(owner):
        key = path + name
        if key in values:
            saved = values[key]
            if isinstance(value, np.ndarray) and value.shape == np.shape(saved):
                value[...] = saved
            elif isinstance(owner, list):
                owner[int(name[1:-1])] = saved
            elif not isinstance(owner, tuple):
                object.__setattr__(owner, name[1:], saved)
        elif _followed(value, depth):
            restore_values(value, key, values, seen, depth + 1)
