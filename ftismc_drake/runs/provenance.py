"""What a saved result depends on: the scenario text and the code that ran it."""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parents[1]
_SOURCES = ("*.py", "*.sdf", "*.urdf", "*.yaml")


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """SHA-256 over the package's source, model and scenario files (path and bytes).

    A saved run is reused only when both its scenario and this fingerprint match, so results
    computed by older code are never mixed into a new table.
    """
    digest = hashlib.sha256()
    files = sorted({p for pattern in _SOURCES for p in PACKAGE_DIR.rglob(pattern)})
    for path in files:
        digest.update(str(path.relative_to(PACKAGE_DIR)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def run_digest(*parts: str) -> str:
    """SHA-256 of the given texts together with the code fingerprint."""
    digest = hashlib.sha256(code_fingerprint().encode())
    for part in parts:
        digest.update(b"\0" + part.encode("utf-8"))
    return digest.hexdigest()
