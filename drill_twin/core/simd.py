"""Explicit SIMD vectors of float64 for the compiled step (a numba extension, no ROS, no C).

numba vectorises a loop only when LLVM can prove that the arrays it touches do not overlap;
the step's block arrays defeat that proof (numba has no ``noalias``), and numba never fuses a
multiply and an add. Here a value of type :data:`VEC` is one LLVM ``<LANES x double>`` held in
registers: :func:`vload` / :func:`vstore` move LANES consecutive doubles of a 1-D C-contiguous
array, the arithmetic operators act lane by lane, and :func:`fma` is one fused multiply-add
(``llvm.fma``, rounded once). Lanes never mix, so a realization's numbers do not depend on the
lane or the block it runs in: R = 1 and R = N give the same bits.

Only what the step needs is here: ``+ - * /`` (vector or float on either side), unary ``-``,
:func:`fma`, :func:`splat`, :func:`vabs`, :func:`vmin`, :func:`vmax`, :func:`vfloor`,
:func:`select_ge0` and :func:`exp2i` (2^n from integral doubles, for the tanh).
"""

from __future__ import annotations

import operator

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic, models, overload, register_model

__all__ = ["LANES", "VEC", "vload", "vstore", "splat", "fma", "vabs", "vmin", "vmax", "vfloor", "select_ge0",
           "exp2i", "lane", "select_gt",
           "UVEC", "usplat", "uload", "to_f64", "bits", "from_bits", "vsqrt", "vload2", "vstore2"]

LANES = 8  # doubles per vector: one AVX-512 register


class F64Vec(types.Type):
    """A numba type for ``<LANES x double>``."""

    def __init__(self, lanes: int) -> None:
        self.lanes = lanes
        super().__init__(name=f"f64x{lanes}")


VEC = F64Vec(LANES)
_D = ir.DoubleType()
_LL = ir.VectorType(_D, LANES)
_I64V = ir.VectorType(ir.IntType(64), LANES)
_I32 = ir.IntType(32)


@register_model(F64Vec)
class _VecModel(models.PrimitiveModel):
    def __init__(self, dmm, fe_type):  # noqa: ANN001
        super().__init__(dmm, fe_type, ir.VectorType(ir.DoubleType(), fe_type.lanes))


def _is_vec(t) -> bool:  # noqa: ANN001
    return isinstance(t, F64Vec)


def _is_num(t) -> bool:  # noqa: ANN001
    return isinstance(t, (types.Float, types.Integer))


def _splat_ir(context, builder, value, ty):  # noqa: ANN001
    """LLVM vector from a numba value of type ``ty`` (a vector passes through)."""
    if _is_vec(ty):
        return value
    d = context.cast(builder, value, ty, types.float64)
    v = builder.insert_element(ir.Constant(_LL, ir.Undefined), d, ir.Constant(_I32, 0))
    return builder.shuffle_vector(v, ir.Constant(_LL, ir.Undefined),
                                  ir.Constant(ir.VectorType(_I32, LANES), [0] * LANES))


# --------------------------------------------------------------------------- numba internals
# The extension's only uses of numba's and llvmlite's internal APIs (typed pointers,
# ``context.make_array``, ``cgutils.get_item_pointer``, ``cgutils.get_or_insert_function``) are
# the two helpers below; test/test_simd.py checks every intrinsic against numpy, so a numba
# upgrade that changes them fails there first. jit.py names the versions this is tested with.
def _lane_ptr(context, builder, arrty, arr, idx_vals, idx_tys, vecty):  # noqa: ANN001
    """A ``<vecty>*`` to ``arr[idx...]`` (1-D: one in-bounds GEP on the data; n-D: numba's item pointer)."""
    ary = context.make_array(arrty)(context, builder, arr)
    idx = [context.cast(builder, v, t, types.intp) for v, t in zip(idx_vals, idx_tys)]
    if arrty.ndim == 1:
        ptr = builder.gep(ary.data, idx, inbounds=True)
    else:
        ptr = cgutils.get_item_pointer(context, builder, arrty, ary, idx)
    return builder.bitcast(ptr, vecty.as_pointer())


def _intrinsic_call(builder, name: str, args):  # noqa: ANN001
    """A call of LLVM's ``llvm.<name>.v<LANES>f64`` on double vectors."""
    fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(_LL, [_LL] * len(args)),
                                        f"llvm.{name}.v{LANES}f64")
    return builder.call(fn, args)


def _c_array_1d(arr) -> bool:  # noqa: ANN001
    return isinstance(arr, types.Array) and arr.ndim == 1 and arr.layout == "C" and arr.dtype == types.float64


@intrinsic
def vload(typingctx, arr, i):  # noqa: ANN001
    """LANES doubles arr[i : i + LANES] (arr 1-D, C-contiguous float64; no bounds check)."""
    if not (_c_array_1d(arr) and isinstance(i, types.Integer)):
        return None

    def codegen(context, builder, sig, args):  # noqa: ANN001
        ptr = _lane_ptr(context, builder, sig.args[0], args[0], args[1:2], sig.args[1:2], _LL)
        return builder.load(ptr, align=8)

    return VEC(arr, i), codegen


@intrinsic
def vstore(typingctx, arr, i, v):  # noqa: ANN001
    """arr[i : i + LANES] = v."""
    if not (_c_array_1d(arr) and isinstance(i, types.Integer) and _is_vec(v)):
        return None

    def codegen(context, builder, sig, args):  # noqa: ANN001
        ptr = _lane_ptr(context, builder, sig.args[0], args[0], args[1:2], sig.args[1:2], _LL)
        builder.store(args[2], ptr, align=8)
        return context.get_dummy_value()

    return types.none(arr, i, v), codegen


@intrinsic
def splat(typingctx, x):  # noqa: ANN001
    """A vector with every lane x."""
    if not _is_num(x):
        return None

    def codegen(context, builder, sig, args):  # noqa: ANN001
        return _splat_ir(context, builder, args[0], sig.args[0])

    return VEC(x), codegen


@intrinsic
def lane(typingctx, v, k):  # noqa: ANN001
    """Lane k of v (a float)."""
    if not (_is_vec(v) and isinstance(k, types.Integer)):
        return None

    def codegen(context, builder, sig, args):  # noqa: ANN001
        return builder.extract_element(args[0], context.cast(builder, args[1], sig.args[1], types.int32))

    return types.float64(v, k), codegen


def _binop(name: str):
    @intrinsic
    def op(typingctx, a, b):  # noqa: ANN001
        if not ((_is_vec(a) or _is_num(a)) and (_is_vec(b) or _is_num(b)) and (_is_vec(a) or _is_vec(b))):
            return None

        def codegen(context, builder, sig, args):  # noqa: ANN001
            x = _splat_ir(context, builder, args[0], sig.args[0])
            y = _splat_ir(context, builder, args[1], sig.args[1])
            return getattr(builder, name)(x, y)

        return VEC(a, b), codegen

    return op


_vadd, _vsub, _vmul, _vdiv = (_binop(k) for k in ("fadd", "fsub", "fmul", "fdiv"))


def _register(pyop, impl) -> None:  # noqa: ANN001
    @overload(pyop, inline="always")
    def _ov(a, b):  # noqa: ANN001
        if (_is_vec(a) and (_is_vec(b) or _is_num(b))) or (_is_num(a) and _is_vec(b)):
            return lambda a, b: impl(a, b)
        return None


for _pyop, _impl in ((operator.add, _vadd), (operator.sub, _vsub), (operator.mul, _vmul),
                     (operator.truediv, _vdiv)):
    _register(_pyop, _impl)


@intrinsic
def _vneg(typingctx, a):  # noqa: ANN001
    if not _is_vec(a):
        return None

    def codegen(context, builder, sig, args):  # noqa: ANN001
        return builder.fneg(args[0])

    return VEC(a), codegen


@overload(operator.neg, inline="always")
def _ov_neg(a):  # noqa: ANN001
    if _is_vec(a):
        return lambda a: _vneg(a)
    return None


@intrinsic
def fma(typingctx, a, b, c):  # noqa: ANN001
    """a * b + c rounded once, lane by lane (floats are splatted)."""
    if not all(_is_vec(t) or _is_num(t) for t in (a, b, c)):
        return None

    def codegen(context, builder, sig, args):  # noqa: ANN001
        v = [_splat_ir(context, builder, x, t) for x, t in zip(args, sig.args)]
        return _intrinsic_call(builder, "fma", v)

    return VEC(a, b, c), codegen


def _unary(llname: str):
    @intrinsic
    def op(typingctx, a):  # noqa: ANN001
        if not _is_vec(a):
            return None

        def codegen(context, builder, sig, args):  # noqa: ANN001
            return _intrinsic_call(builder, llname, [args[0]])

        return VEC(a), codegen

    return op


vabs = _unary("fabs")
vfloor = _unary("floor")


def _minmax(llname: str):
    @intrinsic
    def op(typingctx, a, b):  # noqa: ANN001
        if not ((_is_vec(a) or _is_num(a)) and (_is_vec(b) or _is_num(b))):
            return None

        def codegen(context, builder, sig, args):  # noqa: ANN001
            x = _splat_ir(context, builder, args[0], sig.args[0])
            y = _splat_ir(context, builder, args[1], sig.args[1])
            return _intrinsic_call(builder, llname, [x, y])

        return VEC(a, b), codegen

    return op


vmin = _minmax("minnum")  # the non-NaN operand when one is NaN (like numpy's fmin)
vmax = _minmax("maxnum")


@intrinsic
def select_ge0(typingctx, y, a, b):  # noqa: ANN001
    """Lane by lane: a where y >= 0 else b (NaN y gives b)."""
    if not all(_is_vec(t) or _is_num(t) for t in (y, a, b)):
        return None

    def codegen(context, builder, sig, args):  # noqa: ANN001
        yv, av, bv = (_splat_ir(context, builder, x, t) for x, t in zip(args, sig.args))
        mask = builder.fcmp_ordered(">=", yv, ir.Constant(_LL, [0.0] * LANES))
        return builder.select(mask, av, bv)

    return VEC(y, a, b), codegen


@intrinsic
def exp2i(typingctx, n):  # noqa: ANN001
    """2^n for lanes n that are integral doubles in [-1022, 1023] (built from the exponent bits)."""
    if not _is_vec(n):
        return None

    def codegen(context, builder, sig, args):  # noqa: ANN001
        k = builder.fptosi(args[0], _I64V)
        k = builder.add(k, ir.Constant(_I64V, [1023] * LANES))
        k = builder.shl(k, ir.Constant(_I64V, [52] * LANES))
        return builder.bitcast(k, _LL)

    return VEC(n), codegen


@intrinsic
def select_gt(typingctx, a, b, x, y):  # noqa: ANN001
    """Lane by lane: x where a > b else y (ordered: a NaN gives y)."""
    if not all(_is_vec(t) or _is_num(t) for t in (a, b, x, y)):
        return None

    def codegen(context, builder, sig, args):  # noqa: ANN001
        av, bv, xv, yv = (_splat_ir(context, builder, v, t) for v, t in zip(args, sig.args))
        return builder.select(builder.fcmp_ordered(">", av, bv), xv, yv)

    return VEC(a, b, x, y), codegen


# --------------------------------------------------------------------------- unsigned 64-bit lanes
class U64Vec(types.Type):
    """A numba type for ``<LANES x i64>`` read as unsigned (the counter-based generator's words)."""

    def __init__(self, lanes: int) -> None:
        self.lanes = lanes
        super().__init__(name=f"u64x{lanes}")


UVEC = U64Vec(LANES)


@register_model(U64Vec)
class _UVecModel(models.PrimitiveModel):
    def __init__(self, dmm, fe_type):  # noqa: ANN001
        super().__init__(dmm, fe_type, ir.VectorType(ir.IntType(64), fe_type.lanes))


def _is_uvec(t) -> bool:  # noqa: ANN001
    return isinstance(t, U64Vec)


def _usplat_ir(context, builder, value, ty):  # noqa: ANN001
    if _is_uvec(ty):
        return value
    d = context.cast(builder, value, ty, types.uint64)
    v = builder.insert_element(ir.Constant(_I64V, ir.Undefined), d, ir.Constant(_I32, 0))
    return builder.shuffle_vector(v, ir.Constant(_I64V, ir.Undefined),
                                  ir.Constant(ir.VectorType(_I32, LANES), [0] * LANES))


@intrinsic
def usplat(typingctx, x):  # noqa: ANN001
    """An unsigned 64-bit vector with every lane x."""
    if not isinstance(x, types.Integer):
        return None

    def codegen(context, builder, sig, args):  # noqa: ANN001
        return _usplat_ir(context, builder, args[0], sig.args[0])

    return UVEC(x), codegen


@intrinsic
def uload(typingctx, arr, i):  # noqa: ANN001
    """LANES 64-bit integers arr[i : i + LANES] (arr 1-D, C-contiguous int64 or uint64)."""
    if not (isinstance(arr, types.Array) and arr.ndim == 1 and arr.layout == "C"
            and arr.dtype in (types.int64, types.uint64) and isinstance(i, types.Integer)):
        return None

    def codegen(context, builder, sig, args):  # noqa: ANN001
        ptr = _lane_ptr(context, builder, sig.args[0], args[0], args[1:2], sig.args[1:2], _I64V)
        return builder.load(ptr, align=8)

    return UVEC(arr, i), codegen


def _ubinop(name: str):
    @intrinsic
    def op(typingctx, a, b):  # noqa: ANN001
        if not ((_is_uvec(a) or isinstance(a, types.Integer)) and (_is_uvec(b) or isinstance(b, types.Integer))
                and (_is_uvec(a) or _is_uvec(b))):
            return None

        def codegen(context, builder, sig, args):  # noqa: ANN001
            x = _usplat_ir(context, builder, args[0], sig.args[0])
            y = _usplat_ir(context, builder, args[1], sig.args[1])
            return getattr(builder, name)(x, y)

        return UVEC(a, b), codegen

    return op


def _uregister(pyop, impl) -> None:  # noqa: ANN001
    @overload(pyop, inline="always")
    def _ov(a, b):  # noqa: ANN001
        if (_is_uvec(a) and (_is_uvec(b) or isinstance(b, types.Integer))) or (
                isinstance(a, types.Integer) and _is_uvec(b)):
            return lambda a, b: impl(a, b)
        return None


for _pyop, _name in ((operator.add, "add"), (operator.xor, "xor"), (operator.and_, "and_"),
                     (operator.or_, "or_"), (operator.mul, "mul"), (operator.rshift, "lshr"),
                     (operator.lshift, "shl")):
    _uregister(_pyop, _ubinop(_name))


@intrinsic
def to_f64(typingctx, u):  # noqa: ANN001
    """The unsigned lanes as doubles (exact below 2^53)."""
    if not _is_uvec(u):
        return None

    def codegen(context, builder, sig, args):  # noqa: ANN001
        return builder.uitofp(args[0], _LL)

    return VEC(u), codegen


@intrinsic
def bits(typingctx, v):  # noqa: ANN001
    """The IEEE-754 bits of each double lane."""
    if not _is_vec(v):
        return None

    def codegen(context, builder, sig, args):  # noqa: ANN001
        return builder.bitcast(args[0], _I64V)

    return UVEC(v), codegen


@intrinsic
def from_bits(typingctx, u):  # noqa: ANN001
    """Doubles with the given IEEE-754 bits."""
    if not _is_uvec(u):
        return None

    def codegen(context, builder, sig, args):  # noqa: ANN001
        return builder.bitcast(args[0], _LL)

    return VEC(u), codegen


@intrinsic
def vsqrt(typingctx, a):  # noqa: ANN001
    """Correctly rounded square root, lane by lane."""
    if not _is_vec(a):
        return None

    def codegen(context, builder, sig, args):  # noqa: ANN001
        return _intrinsic_call(builder, "sqrt", [args[0]])

    return VEC(a), codegen


def _c_array_2d(arr) -> bool:  # noqa: ANN001
    return isinstance(arr, types.Array) and arr.ndim == 2 and arr.layout == "C" and arr.dtype == types.float64


@intrinsic
def vload2(typingctx, arr, i, j):  # noqa: ANN001
    """LANES doubles arr[i, j : j + LANES] of a 2-D C-contiguous float64 array (no bounds check)."""
    if not (_c_array_2d(arr) and isinstance(i, types.Integer) and isinstance(j, types.Integer)):
        return None

    def codegen(context, builder, sig, args):  # noqa: ANN001
        ptr = _lane_ptr(context, builder, sig.args[0], args[0], args[1:3], sig.args[1:3], _LL)
        return builder.load(ptr, align=8)

    return VEC(arr, i, j), codegen


@intrinsic
def vstore2(typingctx, arr, i, j, v):  # noqa: ANN001
    """arr[i, j : j + LANES] = v (arr 2-D, C-contiguous float64; no bounds check)."""
    if not (_c_array_2d(arr) and isinstance(i, types.Integer) and isinstance(j, types.Integer) and _is_vec(v)):
        return None

    def codegen(context, builder, sig, args):  # noqa: ANN001
        ptr = _lane_ptr(context, builder, sig.args[0], args[0], args[1:3], sig.args[1:3], _LL)
        builder.store(args[3], ptr, align=8)
        return context.get_dummy_value()

    return types.none(arr, i, j, v), codegen
