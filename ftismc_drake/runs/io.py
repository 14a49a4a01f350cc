"""Output files written atomically: a reader sees the old file, the new file, or none."""

from __future__ import annotations

import io
import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np


def current_umask() -> int:
    """The process's umask, read without changing it where Linux allows (/proc), since setting
    it to read it would briefly loosen it for every other thread."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except OSError:
        pass
    mask = os.umask(0o077)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Writes `data` to a temporary file beside `path`, fsyncs it, then renames it over `path`.

    The file gets the mode `open` would give it (0666 less the umask); mkstemp's own 0600 would
    hide every result from the rest of a group.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            os.fchmod(f.fileno(), 0o666 & ~current_umask())
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


# Summary fields that measure the machine rather than the result (see `write_summary`).
VOLATILE_SUMMARY_KEYS = ("wall_s", "cpu_s")


def _plain(obj):
    """obj with NumPy values made Python ones and NaN/Inf made None, so the JSON is valid."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def json_text(obj) -> str:
    """Deterministic, standard JSON: sorted keys, fixed indent, trailing newline, NaN as null."""
    return json.dumps(_plain(obj), indent=2, sort_keys=True, allow_nan=False) + "\n"


def write_json(path: str | Path, obj) -> Path:
    """`json_text(obj)`, written atomically."""
    return atomic_write_text(path, json_text(obj))


def write_summary(path: str | Path, summary: dict, volatile: tuple[str, ...] = VOLATILE_SUMMARY_KEYS) -> Path:
    """`write_json`, except that a file already holding the same summary in every field but the
    `volatile` ones is left as it is.

    So a rerun of a deterministic run leaves summary.json byte-identical, and its wall_s stays
    the wall time of the run that first produced these results (docs/robustness.md).
    """
    path = Path(path)
    new = json.loads(json_text(summary))
    try:
        old = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        old = None
    if isinstance(old, dict) and set(old) == set(new):
        if all(old[k] == new[k] for k in new if k not in volatile):
            return path
    return write_json(path, summary)


def write_npz(path: str | Path, arrays: dict[str, np.ndarray]) -> Path:
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    return atomic_write_bytes(path, buffer.getvalue())


def save_figure(path: str | Path, figure) -> Path:
    """Saves a matplotlib figure as PNG atomically and closes it."""
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=120, bbox_inches="tight", metadata={"Software": None})
    plt.close(figure)
    return atomic_write_bytes(path, buffer.getvalue())
