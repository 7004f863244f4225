"""`c_view`: a C-ordered view of a contiguous array with another shape, at the cost of a slice.

The warm solve (`battery_adv_env.control.qp.warm`) unpacks its flat arrays into
some forty shaped views per call. numba lowers ``a.reshape(shape)`` to a call of
a C helper that re-derives the strides (about 70 ns each here, more with cold
caches), while the views the solver needs are all of C-contiguous arrays, whose
strides follow from the shape alone. `c_view` builds them directly: it shares
the data and the owner of ``a``, so it is a view exactly as ``reshape`` would
return, and it checks that the sizes agree.

`c_fill` and `c_copy` are ``a[...] = v`` and ``dst[...] = src`` as single flat
loops over such views, for the solver's per-iteration passes (zeroing the
barrier weights, copying residuals into right-hand sides).
"""

from __future__ import annotations

from numba import njit, types
from numba.core import cgutils
from numba.core.errors import TypingError
from numba.core.imputils import impl_ret_borrowed
from numba.extending import intrinsic
from numba.np.arrayobj import make_array, populate_array

__all__ = ["c_copy", "c_fill", "c_flat", "c_view"]


@intrinsic
def _view(typingctx, ary, shape):
    """The view of C-contiguous ``ary`` with ``shape`` (sizes not checked)."""
    if not isinstance(ary, types.Array) or ary.layout != "C":
        raise TypingError(f"c_view needs a C-contiguous array, got {ary}")
    if not isinstance(shape, types.UniTuple) or not isinstance(shape.dtype, types.Integer):
        raise TypingError(f"c_view needs a tuple of integers, got {shape}")
    ndim = shape.count
    retty = types.Array(ary.dtype, ndim, "C", readonly=not ary.mutable)

    def codegen(context, builder, sig, args):
        src = make_array(sig.args[0])(context, builder, args[0])
        dims = [
            context.cast(builder, d, sig.args[1].dtype, types.intp)
            for d in cgutils.unpack_tuple(builder, args[1], ndim)
        ]
        strides = [src.itemsize] * ndim
        for k in range(ndim - 2, -1, -1):
            strides[k] = builder.mul(strides[k + 1], dims[k + 1])
        out = make_array(retty)(context, builder)
        populate_array(
            out, data=src.data, shape=dims, strides=strides, itemsize=src.itemsize,
            meminfo=src.meminfo, parent=src.parent,
        )  # fmt: skip
        return impl_ret_borrowed(context, builder, retty, out._getvalue())

    return retty(ary, shape), codegen


@njit(cache=True, error_model="numpy", inline="always")
def c_view(a, shape):
    """``a.reshape(shape)`` for a C-contiguous ``a`` (any dimension), without numba's stride search.

    Raises:
        ValueError: if ``shape`` does not hold ``a.size`` entries.

    Example:
        >>> import numpy as np
        >>> from numba import njit
        >>> @njit
        ... def corner(buf):
        ...     return c_view(buf[2:8], (2, 3))[1, 2]
        >>> float(corner(np.arange(10.0)))
        7.0
    """
    size = 1
    for d in shape:
        size *= d
    if size != a.size:
        raise ValueError("c_view: the shape does not match the array's size")
    # numba types an intrinsic's call with its typing context as the first argument
    return _view(a, shape)  # type: ignore[call-arg]


@njit(cache=True, error_model="numpy", inline="always")
def c_flat(a):
    """``a.reshape(-1)`` for a C-contiguous ``a``: the flat view of `c_view`."""
    return _view(a, (a.size,))  # type: ignore[call-arg]  # numba: see c_view


@njit(cache=True, error_model="numpy", inline="always")
def c_fill(a, v):
    """``a[...] = v`` for a C-contiguous ``a``, as one flat loop.

    Example:
        >>> import numpy as np
        >>> from numba import njit
        >>> @njit
        ... def zeroed(a):
        ...     c_fill(a, 0.0)
        ...     return a
        >>> zeroed(np.ones((2, 2))).tolist()
        [[0.0, 0.0], [0.0, 0.0]]
    """
    f = c_flat(a)
    for k in range(f.shape[0]):
        f[k] = v


@njit(cache=True, error_model="numpy", inline="always")
def c_copy(dst, src):
    """``dst[...] = src`` for C-contiguous arrays of the same size, as one flat loop.

    Raises:
        ValueError: if the sizes differ.
    """
    d = c_flat(dst)
    s = c_flat(src)
    if d.shape[0] != s.shape[0]:
        raise ValueError("c_copy: the arrays' sizes differ")
    for k in range(d.shape[0]):
        d[k] = s[k]
