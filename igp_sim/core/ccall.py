"""Calls of C functions by address from compiled code (numba intrinsics), and the addresses.

A compiled function that calls C (``clock_nanosleep``, rcl's publish, scipy's ``ndtri``) takes
the function's address as an int64 argument, never as a constant, so it is cached like the
rest of the compiled code and runs, and is tested, with any C function of the same signature.
Without numba the intrinsics do not exist; their callers then have a Python path of their own.
"""

from __future__ import annotations

import ctypes

from igp_sim.core import jit as _jit
from igp_sim.core.jit import ENABLED

__all__ = ['capsule_address', 'ndtri_address']

_jit.register(__name__)

if ENABLED:
    from llvmlite import ir
    from numba import types
    from numba.core.extending import intrinsic

    def _llvm_type(t: types.Type) -> ir.Type:
        if isinstance(t, types.Integer):
            return ir.IntType(t.bitwidth)
        if t == types.float64:
            return ir.DoubleType()
        raise TypeError(f'C calls take integers (addresses as int64) and float64, not {t}')

    def _c_call(result: types.Type, address: types.Type, *args: types.Type) -> tuple:
        sig = result(address, *args)

        def codegen(context: object, builder: ir.IRBuilder, signature: object,
                    values: list) -> ir.Value:
            fnty = ir.FunctionType(_llvm_type(result), [_llvm_type(a) for a in args])
            return builder.call(builder.inttoptr(values[0], fnty.as_pointer()), values[1:])
        return sig, codegen

    @intrinsic
    def c_call2(typingctx, address, a, b):  # noqa: ANN001, ANN201 - numba typing
        """``int f(a, b)`` at ``address``."""
        return _c_call(types.int32, address, a, b)

    @intrinsic
    def c_call3(typingctx, address, a, b, c):  # noqa: ANN001, ANN201
        """``int f(a, b, c)`` at ``address``."""
        return _c_call(types.int32, address, a, b, c)

    @intrinsic
    def c_call4(typingctx, address, a, b, c, d):  # noqa: ANN001, ANN201
        """``int f(a, b, c, d)`` at ``address``."""
        return _c_call(types.int32, address, a, b, c, d)

    @intrinsic
    def c_call_double(typingctx, address, x, flag):  # noqa: ANN001, ANN201
        """``double f(double x, int flag)`` at ``address`` (a Cython ``cpdef`` function's C
        entry, whose second argument is its skip-dispatch flag).
        """
        return _c_call(types.float64, address, x, flag)


def capsule_address(capsule: object) -> int:
    """The pointer a ``PyCapsule`` holds (as Cython's ``__pyx_capi__`` exports functions)."""
    get_name = ctypes.pythonapi.PyCapsule_GetName
    get_name.restype, get_name.argtypes = ctypes.c_char_p, [ctypes.py_object]
    get_pointer = ctypes.pythonapi.PyCapsule_GetPointer
    get_pointer.restype, get_pointer.argtypes = ctypes.c_void_p, [ctypes.py_object,
                                                                  ctypes.c_char_p]
    return int(get_pointer(capsule, get_name(capsule)))


def ndtri_address() -> int:
    """Address of scipy's ``ndtri`` (the inverse normal CDF, ``double (double, int)``), the
    function behind ``scipy.special.ndtri``: the same bits as the ufunc.
    """
    from scipy.special import cython_special

    return capsule_address(cython_special.__pyx_capi__['ndtri'])
