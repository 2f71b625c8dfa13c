"""Compiled functions: Numba's `njit`, cached on disk, the cache keyed on every compiled file.

Numba checks a cached function against its own file only, but spikearm's compiled functions
inline each other across files (the closed loop inlines the chip kernel and the joint model). The
cache locators below stamp every cached function of the package with one digest of all the
package's files that compile anything, so editing any of them recompiles whatever depends on it.
"""

import functools
import hashlib
from pathlib import Path

from numba import njit
from numba.core import caching

PACKAGE = Path(__file__).resolve().parent
MARKER = "@jit"


def compiled_sources_digest(package: Path = PACKAGE) -> str:
    """SHA-256 of every file under `package` that defines a compiled function (hex)."""
    h = hashlib.sha256()
    for path in sorted(package.rglob("*.py")):
        text = path.read_bytes()
        if MARKER.encode() in text:
            h.update(str(path.relative_to(package)).encode())
            h.update(text)
    return h.hexdigest()


@functools.cache
def _package_digest() -> str:
    return compiled_sources_digest(PACKAGE)


class _PackageStamp:
    """Mixin for a Numba cache locator: the package digest as the source stamp, for package files only."""

    def get_source_stamp(self):
        return _package_digest()

    @classmethod
    def from_function(cls, py_func, py_file):
        if not Path(py_file).resolve().is_relative_to(PACKAGE):
            return None
        return super().from_function(py_func, py_file)


def _locator(base):
    return type(f"Package{base.__name__.lstrip('_')}", (_PackageStamp, base), {})


def _numba(name):
    """A class of numba.core.caching, by its public name or (older Numba) its private one."""
    return getattr(caching, name, None) or getattr(caching, "_" + name)


_numba("CacheImpl")._locator_classes[:0] = [
    _locator(_numba(name)) for name in ("UserProvidedCacheLocator", "InTreeCacheLocator", "UserWideCacheLocator")]

jit = njit(cache=True, nogil=True, _nrt=False)
"""The decorator of every compiled function in spikearm. They only index the arrays they are
given (one that makes arrays is `jit_arrays`), so they are compiled without reference counting:
otherwise each call increments and decrements the count of every array in every tuple it is
passed, atomically — a closed-loop step passes about 200 (chip, state, flow, wiring), which cost
the loop five times its own work."""

jit_inline = njit(cache=True, nogil=True, inline="always", _nrt=False)
"""As `jit`, inlined into its callers."""

jit_arrays = njit(cache=True, nogil=True)
"""As `jit`, with reference counting: for a compiled function that makes arrays."""
