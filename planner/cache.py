"""Where the package caches what it generates: compiled kernels, mounted robots, fits."""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
import time
from pathlib import Path

STALE_AFTER = 7 * 24 * 3600.0  # [s] kernel caches unused this long are removed


def cache_dir() -> Path:
    """``$SPACE_TELEOP_CACHE``, else ``$XDG_CACHE_HOME/space-teleop``, else
    ``~/.cache/space-teleop``."""
    if os.environ.get("SPACE_TELEOP_CACHE"):
        return Path(os.environ["SPACE_TELEOP_CACHE"]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base).expanduser() / "space-teleop"


def kernel_cache_dir(numba_version: str) -> Path:
    """numba's cache folder for this exact planner source: ``kernels-<hash>``.

    numba checks a cached function against its own file's time stamp only, not against
    the files of the functions it calls or the types it uses: after an edit or an
    upgrade, a stale caller compiled against an older struct or tuple layout can crash.
    Keying the folder on a hash of every planner source file (and the numba and Python
    versions) makes any change start a fresh cache; folders unused for a week go.
    """
    root = Path(__file__).parent
    digest = hashlib.sha1(f"{numba_version} {sys.version}".encode())
    for path in sorted(root.rglob("*.py")):
        digest.update(str(path.relative_to(root)).encode())
        digest.update(path.read_bytes())
    name = f"kernels-{digest.hexdigest()[:16]}"
    parent = cache_dir()
    if parent.is_dir():
        now = time.time()
        for old in parent.glob("kernels-*"):
            if old.name != name and now - old.stat().st_mtime > STALE_AFTER:
                shutil.rmtree(old, ignore_errors=True)
    return parent / name
