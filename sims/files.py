"""Writing result files: one atomic writer for every job.

Every file a job writes goes through :func:`write_bytes_atomic`: the bytes go to a new
temporary file beside the target (created exclusively, so a planted file or link there is
never opened), are flushed to disk, and the temporary file is renamed over the target. A
rename replaces a symbolic link at the target instead of writing through it, so nothing
outside the output folder is touched; a reader sees the old file or the new one, never half
of one; a failure removes the temporary file.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import secrets
from pathlib import Path

__all__ = [
    "json_safe",
    "parquet_bytes",
    "write_bytes_atomic",
    "write_json_atomic",
    "write_parquet_atomic",
    "write_png_atomic",
    "write_text_atomic",
]


def write_bytes_atomic(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see the module docstring); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{secrets.token_hex(4)}")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o644)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return path


def write_text_atomic(path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return write_bytes_atomic(path, text.encode())


def json_safe(value):
    """``value`` with every non-finite float replaced by None: JSON has no NaN or Infinity."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    return value


def write_json_atomic(path, record, indent: int = 2) -> Path:
    """Write ``record`` as indented, strict JSON (non-finite numbers as null), atomically."""
    text = json.dumps(json_safe(record), indent=indent, allow_nan=False)
    return write_text_atomic(path, text + "\n")


def write_png_atomic(path, fig, dpi: int = 120) -> Path:
    """Save a matplotlib figure as PNG to ``path`` atomically (rendered in memory first)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return write_bytes_atomic(path, buf.getvalue())


def parquet_bytes(table) -> bytes:
    """A pyarrow table serialised as Parquet, in memory."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    return sink.getvalue().to_pybytes()


def write_parquet_atomic(path, table) -> Path:
    """Write a pyarrow table as Parquet to ``path`` atomically (serialised in memory first)."""
    return write_bytes_atomic(path, parquet_bytes(table))
