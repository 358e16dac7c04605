"""numba's on-disk cache of compiled functions, configured once, with a cache that cannot
be loaded discarded instead of crashing every run.

numba keeps a compiled function as an index (``.nbi``) and data files (``.nbc``) of
pickles. A file cut short (a full disk, ``truncate -s0``, a killed writer) or otherwise
unreadable makes numba raise (``EOFError``, ``UnpicklingError``) from the first call of
the function, in every process, until someone finds and deletes the file.
:func:`configure` sets the cache directory and wraps numba's ``Cache.load_overload`` (the
one place every cached dispatcher loads from, whatever functions are compiled) so that
such a failure empties that function's index (``Cache.flush``; the next save rewrites
it) and reports a cache miss: numba compiles the function from its source again, the same
machine code, the same numbers. One line on stderr says so, once per process.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numba
from numba.core import caching

__all__ = ["configure", "discarded"]

_load_overload: Any = caching.Cache.load_overload  # numba's own
_discarded: list[str] = []  # what was discarded in this process (the index files)


def discarded() -> list[str]:
    """The index files of the caches this process found unreadable and discarded."""
    return list(_discarded)


def _discard(cache: Any, exc: BaseException) -> None:
    index = str(getattr(getattr(cache, "_cache_file", None), "_index_path", cache.cache_path))
    try:
        cache.flush()  # an empty index: the function is compiled again and saved over it
    except OSError:
        cache.disable()  # cannot be rewritten: compiled in memory, this process only
    if not _discarded:
        reason = " ".join(str(exc).split()) or "no detail"
        print(f"arm_controller: compiled-kernel cache unreadable ({index}: {type(exc).__name__}: {reason}); "
              "discarded and rebuilt (compiling again)", file=sys.stderr, flush=True)
    _discarded.append(index)


def _load_or_discard(self: Any, sig: Any, target_context: Any) -> Any:
    try:
        return _load_overload(self, sig, target_context)
    except Exception as exc:  # unpickling or rebuilding a damaged file: any kind of error
        _discard(self, exc)
        return None  # a cache miss: numba compiles


def configure(directory: Path) -> None:
    """Compile into ``directory`` (read when a function is decorated) and guard the loads."""
    numba.config.CACHE_DIR = str(directory)  # type: ignore[attr-defined]
    caching.Cache.load_overload = _load_or_discard  # type: ignore[method-assign]
