"""Keep numba's on-disk cache of the kernel consistent with its sources.

numba keys a cached function on its own source file only, while a compiled function inlines
the numba functions it calls from other files: ``simulate._batch`` carries the integrator and
the model, ``integrator.integrate`` the model. After an edit of integrator.py or model.py the
cached machine code of the callers would be stale and silently run the old kernel. So the
kernel modules' sources are hashed at import, and when the hash differs from the one stored
beside the cache every cache file of the package directory is dropped (numba recompiles).
"""
from __future__ import annotations

import hashlib
from pathlib import Path

__all__ = ["drop_stale_cache"]

_HERE = Path(__file__).resolve().parent
_SOURCES = ("model.py", "integrator.py", "integrator_dop853.py", "simulate.py")
_STAMP = "kernel_sources.sha256"


def drop_stale_cache(folder: Path = _HERE) -> bool:
    """Remove ``folder/__pycache__/*.nbi|nbc`` when the kernel sources changed; True if it did.

    Best effort: an unwritable cache (numba then caches elsewhere or not at all) is left alone.
    """
    digest = hashlib.sha256()
    for name in _SOURCES:
        try:
            digest.update((folder / name).read_bytes())
        except OSError:
            return False
    want = digest.hexdigest()
    cache = folder / "__pycache__"
    stamp = cache / _STAMP
    try:
        if stamp.read_text() == want:
            return False
    except OSError:
        pass
    try:
        for f in list(cache.glob("*.nbi")) + list(cache.glob("*.nbc")):
            f.unlink(missing_ok=True)
        cache.mkdir(exist_ok=True)
        stamp.write_text(want)
    except OSError:
        return False
    return True
