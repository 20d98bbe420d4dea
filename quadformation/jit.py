"""One source for the compiled and the readable control path.

Every per-update function of the closed loop (paper state, state checks, memberships, the
control laws, follower references, mixer, motors, forces) is written once, per drone, as a
plain Python function decorated with :func:`kernel`. numba compiles it for the loop; the same
function runs un-compiled as the readable reference:

* :func:`uncompiled` returns a pure-Python version of a kernel whose calls to other kernels
  are pure Python too (built from the functions' own code objects, no second source);
* ``NUMBA_DISABLE_JIT=1`` turns every kernel of a whole process into Python.

Constants travel as ``typing.NamedTuple`` instances, which numba compiles as typed tuples:
their field names say what each value is.
"""

from __future__ import annotations

import contextlib
import types

import numba
from numba.core.registry import CPUDispatcher

#: Compile options of every kernel: cached on disk, IEEE arithmetic (no fastmath, so the
#: compiled and the un-compiled code give the same numbers; a division by zero gives inf or
#: NaN, as NumPy's float64 does in the un-compiled code, instead of raising mid-flight; the
#: state checks then stop the run), no GIL held; and no reference counting (numba's
#: ``_nrt`` off): a kernel allocates nothing, it only reads and writes arrays its caller
#: owns, so counting references to them and to every view of them would be pure cost (an
#: atomic increment and decrement per view: measured, half of a 4-drone control update);
#: and inlined into its callers (numba's ``forceinline``, LLVM's ``alwaysinline``): a call
#: to a kernel passes its records (the log's eleven arrays, the loop's constants) word by
#: word on the stack, so the control update, built of a dozen kernels, spent 40 % of its
#: time passing arguments (measured: a 4-drone update 2.56 us as calls, 1.46 us inlined;
#: the same bits, since inlining changes no floating-point operation).
JIT_OPTIONS = dict(cache=True, fastmath=False, nogil=True, error_model="numpy", _nrt=False,
                   forceinline=True)


@contextlib.contextmanager
def _slp_vectorized():
    """LLVM's SLP vectorizer on while a kernel compiles (numba's ``SLP_VECTORIZE``, off by
    default, is read each time numba builds its optimization passes).

    The vectorizer packs independent scalar operations of the same kind into one vector
    operation, lane by lane: the control law's four command sums (each in the order of the
    state) become one 4-wide multiply and add per state. Without fastmath it may not
    reorder or fuse an operation, so every lane rounds as the scalar code did: the same
    bits (``scripts/fingerprint.py``), faster (docs/performance.md). Kernels only: numba's
    own setting, for every other jitted function of the process, is left as it was.
    """
    before = numba.config.SLP_VECTORIZE
    numba.config.SLP_VECTORIZE = True
    try:
        yield
    finally:
        numba.config.SLP_VECTORIZE = before


def _vectorizing(dispatcher):
    """``dispatcher`` with every compilation of it run under :func:`_slp_vectorized` (a
    kernel called from Python compiles on its first call with new argument types; one called
    from a kernel is optimized as part of its caller's code)."""
    compile_ = dispatcher.compile

    def compile(sig):
        with _slp_vectorized():
            return compile_(sig)

    dispatcher.compile = compile
    return dispatcher


def kernel(func=None, *, cache: bool = True, nrt: bool = False):
    """Compile ``func`` with numba (:data:`JIT_OPTIONS`); ``kernel(f).py_func`` is ``f``.

    ``@kernel(nrt=True)`` for the few kernels that must own memory (a typed list, an
    allocated array): numba's reference counting is on for them alone. A kernel without it
    must not return a view of an array, since nothing would keep the array alive.

    ``@kernel(cache=False)`` for a kernel that takes another kernel as an argument (the
    control law) or calls MuJoCo's C library: numba cannot reuse such code across
    processes (its cache key holds the function's address), so caching would only write a
    new cache file on every run. Such kernels compile once per process.
    """
    if func is None:
        return lambda f: kernel(f, cache=cache, nrt=nrt)
    return _vectorizing(numba.njit(**{**JIT_OPTIONS, "cache": cache, "_nrt": nrt})(func))


def is_kernel(obj) -> bool:
    return isinstance(obj, CPUDispatcher)


def uncompiled(func):
    """The pure-Python version of kernel ``func``, calling pure-Python versions of every
    kernel it reaches (through its globals), so the whole call tree runs un-compiled.

    A plain Python function is returned unchanged (e.g. under ``NUMBA_DISABLE_JIT=1``).
    """
    if not is_kernel(func):
        return func
    made: dict[int, types.FunctionType] = {}

    def twin(dispatcher):
        key = id(dispatcher)
        if key in made:
            return made[key]
        py = dispatcher.py_func
        namespace = dict(py.__globals__)
        fn = types.FunctionType(py.__code__, namespace, py.__name__, py.__defaults__,
                                py.__closure__)
        fn.__doc__ = py.__doc__
        made[key] = fn
        for name in py.__code__.co_names:
            value = namespace.get(name)
            if is_kernel(value):
                namespace[name] = twin(value)
        return fn

    return twin(func)
