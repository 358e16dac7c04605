"""One source of math: the plant's and the laws' pure functions, compiled by numba.

:func:`jit` compiles a function that works on floats, ints and numpy arrays (the subset
of Python numba compiles) and caches the machine code on disk, so the Python callers
(:class:`arm_sim.plant.ArmPlant`, the laws' wrappers) and the batch engine's parallel
loop run the very same code (robosuite's ``utils/numba.py`` does the same). Without
``fastmath`` LLVM neither reorders nor fuses floating-point operations, and
``math.sin``/``cos``/``exp`` and ``**`` call the same libm as CPython, so a compiled
function gives the numbers its Python source gives, bit for bit; ``NUMBA_DISABLE_JIT=1``
runs the source itself, at Python speed.

The cache (:func:`cache_dir`) is ``$NUMBA_CACHE_DIR`` when set, else
``$XDG_CACHE_HOME/arm_controller/numba`` or ``~/.cache/arm_controller/numba``: each
function compiles once per machine, never once per run. numba checks only the source
file of the function it loads, not those of the functions it calls (compiled into it),
so the code goes to a subdirectory named by a digest of the compiled sources
(:func:`source_digest`): an edit of any of them compiles everything afresh.

Speed in a compiled loop (docs/benchmarks.md, issue 17): numba keeps a reference count
on every array, and each array variable, view or tuple element costs a pair of atomic
operations. The batch loop borrows its arrays (:func:`borrowed`: views that own no
reference, so the counts are no-ops) and :func:`jit` functions are inlined into their
callers (LLVM's ``alwaysinline``), so the law's step and its blocks compile into the loop
as one function; :func:`jit_boundary` keeps a large function (the plant's step) a call of
its own, compiled once rather than once per caller.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar, cast

import numba
from numba.core import cgutils, types
from numba.core.dispatcher import Dispatcher
from numba.extending import intrinsic

from arm_sim import compile_cache

F = TypeVar("F", bound=Callable[..., Any])


def cache_dir() -> Path:
    """Where the compiled functions are kept: ``$NUMBA_CACHE_DIR``, else the user's cache directory."""
    given = os.environ.get("NUMBA_CACHE_DIR")
    if given:
        return Path(given)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    path = Path(base) / "arm_controller" / "numba"
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:  # no writable home (a locked-down CI user): the temporary directory
        path = Path(tempfile.gettempdir()) / "arm_controller-numba"
    return path


# The packages whose functions are compiled into one another.
_PACKAGES = ("arm_sim", "arm_controller.controllers")


def source_digest() -> str:
    """A digest of every source file of :data:`_PACKAGES` (16 hex digits)."""
    h = hashlib.sha256()
    for package in _PACKAGES:
        spec = importlib.util.find_spec(package.split(".")[0])
        if spec is None or not spec.submodule_search_locations:
            continue
        root = Path(next(iter(spec.submodule_search_locations))).joinpath(*package.split(".")[1:])
        for path in sorted(root.rglob("*.py")):
            h.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes())
    return h.hexdigest()[:16]


# Read when a function is decorated: every function compiles into this directory; a cache
# file that cannot be loaded is discarded and compiled again (arm_sim.compile_cache).
compile_cache.configure(cache_dir() / source_digest())


def jit(fn: F) -> F:
    """``numba.njit`` with the on-disk cache, no fastmath (IEEE order kept), inlined where it is called."""
    return cast(F, numba.njit(cache=True, nogil=True, forceinline=True)(fn))


def jit_boundary(fn: F) -> F:
    """:func:`jit`, but a call of its own where it is called (compiled once, not into every caller).

    ``forceinline=False`` is said, not left out: numba's callees inherit an unset flag from
    the caller that compiles them (``Flags.inherit_if_not_set``)."""
    return cast(F, numba.njit(cache=True, nogil=True, forceinline=False)(fn))


def preload(fn: Callable[..., Any], *args: Any) -> None:
    """Load ``fn``'s machine code for the types of ``args`` (from the cache, else compiled) without running it.

    A compiled function loads on its first call (about 0.3 s for a law's step): a node
    preloads at configuration so that its first sample is answered in time. A function
    that is not compiled (plain Python, or ``NUMBA_DISABLE_JIT=1``) is left alone.
    """
    if isinstance(fn, Dispatcher):
        fn.compile(tuple(numba.typeof(a) for a in args))  # type: ignore[no-untyped-call]


def _borrow(context: Any, builder: Any, ty: Any, value: Any) -> Any:
    """``value`` of numba type ``ty`` with every array in it made a view with no meminfo (no owner)."""
    if isinstance(ty, types.Array):
        source = context.make_array(ty)(context, builder, value=value)
        view = context.make_array(ty)(context, builder)
        for field in ("nitems", "itemsize", "data", "shape", "strides"):
            setattr(view, field, getattr(source, field))
        view.meminfo = cgutils.get_null_value(view.meminfo.type)  # type: ignore[no-untyped-call]
        view.parent = cgutils.get_null_value(view.parent.type)  # type: ignore[no-untyped-call]
        return view._getvalue()
    if isinstance(ty, types.BaseTuple):
        items = [_borrow(context, builder, t, builder.extract_value(value, i))
                 for i, t in enumerate(ty.types)]  # type: ignore[attr-defined]
        return context.make_tuple(builder, ty, items)
    context.nrt.incref(builder, ty, value)  # anything else is returned as it is: a new reference
    return value


@intrinsic  # type: ignore[misc]
def _borrowed(typingctx: Any, value: Any) -> Any:
    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return _borrow(context, builder, value, args[0])

    return value(value), codegen


T = TypeVar("T")


def _identity(value: T) -> T:
    return value


# ``borrowed(value)``: in compiled code, ``value`` (an array, or a tuple of arrays and other
# values, nested) with each array a view that owns no reference: its reference counting
# becomes a test for null, not an atomic operation. Safe only while the owner of the arrays
# outlives the view and the view never leaves compiled code (is neither returned nor
# stored): the batch loop borrows the arguments its caller holds, for the call. In Python
# (``NUMBA_DISABLE_JIT=1``) it is the identity.
borrowed = cast(Callable[[T], T], _identity if numba.config.DISABLE_JIT else _borrowed)  # type: ignore[attr-defined]


@jit
def held(value: object) -> None:
    """Nothing, in compiled code and in Python: a use of ``value`` that numba's variable lifetimes
    see. numba frees an array after the last line that names it, so a function that borrows
    views of an array it allocated calls ``held(owner)`` after the views' last use."""
