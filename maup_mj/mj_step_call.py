"""MuJoCo's C ``mj_step`` called from compiled code, through its address.

mj_step is called through its address (a runtime argument) with an LLVM indirect call
instead of a ctypes function object: numba refuses to cache functions that hold ctypes
pointers (they are "dynamic globals"), and the address changes from process to process.
"""

from __future__ import annotations

import ctypes
import functools
import glob
import os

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

    The library is looked up among the already loaded ones (``RTLD_NOLOAD`` where the platform
    has it), so the kernels step with the very instance the Python bindings use.

    Raises:
        RuntimeError: If no MuJoCo shared library is found next to the ``mujoco`` package.
    """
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
        library = ctypes.CDLL(paths[0], mode=mode)
    except OSError:
        library = ctypes.CDLL(paths[0])
    address = ctypes.cast(library.mj_step, ctypes.c_void_p).value
    if not address:
        raise RuntimeError(f"mj_step not found in {paths[0]}")
    return int(address)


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
