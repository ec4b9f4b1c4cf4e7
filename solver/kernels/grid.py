"""The grid's ghost cells and the reading of a depth at a point.

Switch-free pieces of the time stepper (:mod:`solver.kernels.stepper`) that
:mod:`solver.simulate` also calls directly.
"""

from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from solver.kernels.physics import JIT, minmod


@intrinsic
def assume(typingctx, cond):
    """Tell the compiler that ``cond`` holds (LLVM's ``llvm.assume``); no code of its own.

    The stepper's loops say ``grid.assume(i >= 2)`` of a cell index whose
    range guarantees it: numba makes every array access with a signed index
    wrap a negative one around (a compare and a select per access, about a
    quarter of the flume's instructions, measured), and with the assumption
    LLVM drops that.  An index the assumption would not hold for is a bug
    the kernel does not have (it never indexes from the end).
    """

    def codegen(context, builder, sig, args):
        fnty = ir.FunctionType(ir.VoidType(), [ir.IntType(1)])
        builder.call(builder.module.declare_intrinsic("llvm.assume", fnty=fnty), [args[0]])
        return context.get_dummy_value()

    return types.none(types.boolean), codegen


@njit(**JIT)
def fill_ghosts(h, q, lh, n):
    """Wall at the upslope end (mirror), open (copy) at the downslope end."""
    h[1] = h[2]
    h[0] = h[3]
    q[1] = -q[2]
    q[0] = -q[3]
    lh[1] = lh[2]
    lh[0] = lh[3]
    h[n + 2] = h[n + 1]
    h[n + 3] = h[n + 1]
    q[n + 2] = q[n + 1]
    q[n + 3] = q[n + 1]
    lh[n + 2] = lh[n + 1]
    lh[n + 3] = lh[n + 1]


@njit(**JIT)
def gauge_depth(h, j, w):
    """Depth (m) at offset ``w`` (cells, -0.5..0.5) from the centre of cell j.

    The minmod-limited linear reconstruction of the cell that holds the
    gauge: between the cell's neighbours' depths, never negative, zero in a
    dry cell, and continuous in the state.
    """
    return h[j] + w * minmod(h[j] - h[j - 1], h[j + 1] - h[j])
