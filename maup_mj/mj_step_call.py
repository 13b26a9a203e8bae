"""MuJoCo's C ``mj_step`` called from compiled code, through its address.

mj_step is called through its address (a runtime argument) with an LLVM indirect call
instead of a ctypes function object: numba refuses to cache functions that hold ctypes
pointers (they are "dynamic globals"), and the address changes from process to process.

:func:`profiling_timer_off` switches off the stage timer the Python bindings install, for the
slot loop.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import glob
import os
import threading
from collections.abc import Iterator

from llvmlite import ir as llvm_ir
from numba import cfunc, njit, types
from numba.extending import intrinsic


@intrinsic
def call_mj_step_intrinsic(typingctx, function_address, model_address, data_address):
    """``mj_step(model, data)`` through the C function at ``function_address`` (all uintp)."""
    signature = types.void(types.uintp, types.uintp, types.uintp)

    def codegen(context, builder, sig, args):
        function, model, data = args
        pointer = llvm_ir.IntType(8).as_pointer()
        prototype = llvm_ir.FunctionType(llvm_ir.VoidType(), [pointer, pointer])
        callee = builder.inttoptr(function, prototype.as_pointer())
        builder.call(callee, [builder.inttoptr(model, pointer), builder.inttoptr(data, pointer)])
        return context.get_dummy_value()

    return signature, codegen


@functools.cache
def mj_step_address() -> int:
    """Address of MuJoCo's C ``mj_step`` in the library the ``mujoco`` bindings use.

    Raises:
        RuntimeError: If no MuJoCo shared library is found next to the ``mujoco`` package.
    """
    library = _mujoco_library()
    address = ctypes.cast(library.mj_step, ctypes.c_void_p).value
    if not address:
        raise RuntimeError(f"mj_step not found in {library._name}")
    return int(address)


@functools.cache
def _mujoco_library() -> ctypes.CDLL:
    """MuJoCo's shared library, looked up among the already loaded ones (``RTLD_NOLOAD``
    where the platform has it), so that it is the very instance the Python bindings use."""
    import mujoco

    directory = os.path.dirname(mujoco.__file__)
    paths = sorted(
        path
        for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco*.dll")
        for path in glob.glob(os.path.join(directory, pattern))
    )
    if not paths:
        raise RuntimeError(f"no MuJoCo shared library (libmujoco.so*) found in {directory}")
    mode = getattr(os, "RTLD_NOLOAD", 0) or ctypes.DEFAULT_MODE
    try:
        return ctypes.CDLL(paths[0], mode=mode)
    except OSError:
        return ctypes.CDLL(paths[0])


@functools.cache
def timer_callback_variable() -> ctypes.c_void_p:
    """MuJoCo's global ``mjcb_time``: its ``value`` is the callback's address (None: unset)."""
    return ctypes.c_void_p.in_dll(_mujoco_library(), "mjcb_time")


class _TimerSwitch:
    """The process-wide ``mjcb_time`` switch behind :func:`profiling_timer_off`."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._users = 0
        self._saved: int | None = None

    def enter(self) -> None:
        with self._lock:
            if self._users == 0:
                variable = timer_callback_variable()
                self._saved = variable.value
                variable.value = None
            self._users += 1

    def leave(self) -> None:
        with self._lock:
            self._users -= 1
            if self._users == 0:
                timer_callback_variable().value = self._saved


_TIMER_SWITCH = _TimerSwitch()


@contextlib.contextmanager
def profiling_timer_off() -> Iterator[None]:
    """MuJoCo's stage timer off while the block runs; the callback before it is restored.

    Importing the ``mujoco`` Python bindings installs a clock callback in MuJoCo's global
    ``mjcb_time`` (``mujoco.get_mjcb_time()`` still answers None); ``mj_step`` then reads the
    clock at the start and end of every pipeline stage to fill ``MjData.timer``. On this
    machine that cost about 0.9 us per ``mj_step`` call (one drone, the MJCF as written:
    2.06 -> 1.18 us), as much as the rest of the step. Nothing in the physics reads it: the
    trajectories are bit-identical either way (tests/test_fused_slot.py). Inside the block
    ``MjData.timer`` durations stay 0. Blocks may nest and run in several threads at once:
    the first to enter saves the callback, the last to leave puts it back.
    """
    _TIMER_SWITCH.enter()
    try:
        yield
    finally:
        _TIMER_SWITCH.leave()


@njit(cache=True, nogil=True)
def call_mj_step(function_address: int, model_address: int, data_address: int) -> None:
    """One ``mj_step`` through its C address (for tests of :func:`mj_step_address`)."""
    call_mj_step_intrinsic(function_address, model_address, data_address)


def no_op_step_address() -> int:
    """Address of a C function with ``mj_step``'s signature that does nothing.

    Benchmarks pass it instead of :func:`mj_step_address` to time the slot loop without
    MuJoCo (the state then stays where it is); nothing else may, since no physics happens.
    """
    return int(_no_op_step().address)


@functools.cache
def _no_op_step() -> object:
    """The compiled no-op (cached: the object owns the machine code its address points to)."""

    @cfunc(types.void(types.voidptr, types.voidptr), nogil=True)
    def no_op(model: object, data: object) -> None:
        pass

    return no_op
