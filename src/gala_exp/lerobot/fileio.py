"""Small file helpers of the LeRobot reader and writer: atomic writes (a temporary name, then a rename, so a reader
never sees half a file) and reads that name the file they fail on."""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from gala_exp.lerobot.format import LeRobotFormatError

__all__ = [
    "atomic_write_bytes",
    "atomic_write_json",
    "atomic_write_jsonl",
    "atomic_write_parquet",
    "read_jsonl",
    "read_parquet",
    "read_parquet_schema",
    "table_to_numpy",
    "tmp_path",
    "to_numpy",
]


def tmp_path(path: Path) -> Path:
    """The temporary sibling `path` is written to before it is renamed into place (hidden, per process)."""
    return path.with_name(f".{path.name}.tmp-{os.getpid()}")


def atomic_write_bytes(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = tmp_path(path)
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def atomic_write_json(path: Path, obj: Any) -> None:
    atomic_write_bytes(path, (json.dumps(obj, indent=4, ensure_ascii=False) + "\n").encode())


def atomic_write_jsonl(path: Path, rows: Iterable[dict]) -> None:
    atomic_write_bytes(path, "".join(json.dumps(r, ensure_ascii=False) + "\n" for r in rows).encode())


def atomic_write_parquet(path: Path, table: pa.Table) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = tmp_path(path)
    pq.write_table(table, tmp)
    os.replace(tmp, path)


def read_jsonl(path: Path) -> list[dict]:
    rows = []
    with open(path) as f:
        for n, line in enumerate(f, 1):
            if line.strip():
                try:
                    rows.append(json.loads(line))
                except json.JSONDecodeError as e:
                    raise LeRobotFormatError(f"corrupt JSON on line {n} of {path}: {e}") from e
    return rows


def read_parquet(path: Path, columns: Sequence[str] | None = None) -> pa.Table:
    if not path.is_file():
        raise FileNotFoundError(f"parquet file missing: {path}")
    try:
        return pq.read_table(path, columns=columns)
    except (pa.ArrowException, OSError) as e:
        raise LeRobotFormatError(f"corrupt or unreadable parquet file {path}: {e}") from e


def read_parquet_schema(path: Path) -> pa.Schema:
    if not path.is_file():
        raise FileNotFoundError(f"parquet file missing: {path}")
    try:
        return pq.read_schema(path)
    except (pa.ArrowException, OSError) as e:
        raise LeRobotFormatError(f"corrupt or unreadable parquet file {path}: {e}") from e


def to_numpy(arr: pa.Array, name: str, path: Path) -> np.ndarray:
    """One arrow column -> numpy: (N,) scalars, (N, D, ...) for (fixed-size) lists of equal length."""
    if arr.null_count:
        raise LeRobotFormatError(f"{path}: column {name!r} has {arr.null_count} null values")
    t = arr.type
    if pa.types.is_fixed_size_list(t):
        inner = to_numpy(arr.flatten(), name, path)
        return inner.reshape(len(arr), t.list_size, *inner.shape[1:])
    if pa.types.is_list(t) or pa.types.is_large_list(t):
        lengths = np.unique(arr.value_lengths().to_numpy(zero_copy_only=False))
        if len(arr) and len(lengths) != 1:
            raise LeRobotFormatError(f"{path}: column {name!r} has rows of different lengths {lengths.tolist()}")
        inner = to_numpy(arr.flatten(), name, path)
        return inner.reshape(len(arr), int(lengths[0]) if len(arr) else 0, *inner.shape[1:])
    if pa.types.is_string(t) or pa.types.is_large_string(t) or pa.types.is_struct(t):
        return np.array(arr.to_pylist(), dtype=object)
    return arr.to_numpy(zero_copy_only=False)


def table_to_numpy(table: pa.Table, path: Path) -> dict[str, np.ndarray]:
    """Every column of a parquet table -> {name: array} (see `to_numpy`)."""
    return {n: to_numpy(table.column(n).combine_chunks(), n, path) for n in table.column_names}
