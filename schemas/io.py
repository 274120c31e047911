"""Atomic, validated writes and checked reads.

A file is written to a hidden temporary file in the same folder, flushed and fsynced, then
renamed into place, so a reader (or a process killed mid-write) never sees half a file.

Every temporary file names its owner: ``.<name>.<host>.<pid>-<start>.<token>.tmp``, where ``start`` is the
owner's process start time (clock ticks since boot, from ``/proc``; 0 where that is unknown), so a reused pid is
not mistaken for the owner. :func:`sweep_dead_temps` removes the temporary files whose owner is a dead process
on this host, and never those of a live process or of another host (which this host cannot check).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import secrets
import socket
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

from schemas.errors import SchemaError
from schemas.table import TableSchema


def _umask(status: Path = Path("/proc/self/status")) -> int:
    """The process's umask, read without changing it (``Umask:`` of ``/proc/self/status``, Linux 4.7+).

    Without ``/proc`` it is what a new folder actually gets: a probe folder made with 0o777 in the temporary
    folder. Setting the umask to read it back (``os.umask(0)``) would give a thread creating a file at that moment
    mode 0666.
    """
    try:
        for line in status.read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        probe = Path(d) / "umask-probe"
        probe.mkdir(0o777)  # a folder: the umask's execute bits show too
        return 0o777 & ~probe.stat().st_mode


_FILE_MODE = 0o666 & ~_umask()  # what open() would give; mkstemp alone makes 0600 files other users cannot read


#: Temporary files without an owner (written by versions before owners were named) are swept once this old.
OWNERLESS_MAX_AGE_S = 600.0
_OWNED = re.compile(r"^\.(?P<name>.+)\.(?P<host>[^./]+)\.(?P<pid>\d+)-(?P<start>\d+)\.(?P<token>[0-9a-f]{8})\.tmp$")
_OWNERLESS = re.compile(r"^\..+\.tmp(\.png)?$")


def _host() -> str:
    return re.sub(r"[^A-Za-z0-9_-]", "_", socket.gethostname()) or "host"


def _start_time(pid: int) -> int:
    """The process's start time in clock ticks since boot (0 where ``/proc`` does not say)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        return int(stat[stat.rindex(")") + 2:].split()[19])
    except (OSError, ValueError, IndexError):
        return 0


_ME: tuple[int, int] | None = None


def _owner_id() -> str:
    global _ME
    pid = os.getpid()
    if _ME is None or _ME[0] != pid:  # recomputed after a fork
        _ME = (pid, _start_time(pid))
    return f"{_host()}.{pid}-{_ME[1]}"


def temp_path(path: Path) -> Path:
    """A new hidden temporary path beside ``path``, naming this process (host, pid, start time) as its owner."""
    return path.with_name(f".{path.name}.{_owner_id()}.{secrets.token_hex(4)}.tmp")


@dataclass(frozen=True)
class TempOwner:
    """The owner a temporary file's name gives."""

    host: str
    pid: int
    start: int


def temp_owner(name: str) -> TempOwner | None:
    """The owner of a temporary file name from :func:`temp_path`, or None for any other name."""
    m = _OWNED.match(name)
    return TempOwner(m["host"], int(m["pid"]), int(m["start"])) if m else None


def owner_alive(owner: TempOwner) -> bool | None:
    """True/False for a process of this host; None (unknown) for another host."""
    if owner.host != _host():
        return None
    try:
        os.kill(owner.pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # exists, owned by another user
    if owner.start:
        now = _start_time(owner.pid)
        if now and now != owner.start:
            return False  # the pid was reused by a later process
    return True


@dataclass(frozen=True)
class Sweep:
    """What :func:`sweep_dead_temps` did."""

    removed: tuple[Path, ...]
    kept_live: int
    kept_foreign: int


def sweep_dead_temps(root: Path) -> Sweep:
    """Remove every temporary file under ``root`` whose owner is a dead process of this host.

    Call it while holding the lock that guards ``root`` for writing. Temporary files of live processes and of
    other hosts are kept (and counted); ownerless ones from older versions go once
    :data:`OWNERLESS_MAX_AGE_S` old.
    """
    removed: list[Path] = []
    live = foreign = 0
    if not root.exists():
        return Sweep((), 0, 0)
    now = time.time()
    for folder, _dirs, files in os.walk(root):
        for name in files:
            if not name.startswith(".") or ".tmp" not in name:
                continue
            path = Path(folder) / name
            owner = temp_owner(name)
            if owner is not None:
                alive = owner_alive(owner)
                if alive is None:
                    foreign += 1
                    continue
                if alive:
                    live += 1
                    continue
            elif _OWNERLESS.match(name):
                try:
                    if now - path.stat().st_mtime < OWNERLESS_MAX_AGE_S:
                        live += 1
                        continue
                except FileNotFoundError:
                    continue
            else:
                continue
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
                removed.append(path)
    return Sweep(tuple(removed), live, foreign)


def _open_temp(path: Path) -> tuple[int, Path]:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_path(path)
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, _FILE_MODE)
    return fd, tmp


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temp file + fsync + rename)."""
    fd, tmp = _open_temp(path)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: Path, obj: Any) -> None:
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=True) + "\n")


def write_parquet(schema: TableSchema, table: pa.Table, path: Path) -> None:
    """Validate ``table`` against ``schema`` and write it atomically as Parquet (zstd)."""
    table = schema.conform(table, path)
    fd, tmp = _open_temp(path)
    os.close(fd)
    try:
        pq.write_table(table, tmp, compression="zstd")
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def read_parquet(schema: TableSchema, path: Path, columns: list[str] | None = None) -> pa.Table:
    """Read a table written by :func:`write_parquet`, checking its name and version.

    The file is opened once and read through that one handle: a writer may rename a new version over the path at
    any moment (atomically), and a reader that opened the path twice (once for the footer, once for the pages)
    could mix the old file's footer with the new file's pages.
    """
    try:
        fh = open(path, "rb")  # noqa: SIM115  (closed below; the one handle every read goes through)
    except FileNotFoundError as err:
        raise SchemaError(path, f"{schema.name} table not found", "run the step that writes it first") from err
    except OSError as err:
        raise SchemaError(path, f"unreadable Parquet file ({err})", "check the file's permissions") from err
    with fh:
        try:
            pf = pq.ParquetFile(fh)
            file_schema = pf.schema_arrow
        except (OSError, pa.ArrowInvalid) as err:
            raise SchemaError(path, f"unreadable Parquet file ({err})", "delete it and re-run the step") from err
        meta = file_schema.metadata or {}
        version = int(meta.get(b"schema_version", b"0"))
        if version > schema.version:
            raise SchemaError(
                path,
                f"{schema.name} schema version {version} is newer than this tool's {schema.version}",
                "upgrade gonogo-data",
            )
        try:
            table = pf.read(columns=columns)
        except (OSError, pa.ArrowInvalid) as err:
            raise SchemaError(path, f"unreadable Parquet file ({err})", "delete it and re-run the step") from err
    if columns is None:
        return schema.conform(table, path)
    return table


def write_csv(schema: TableSchema, table: pa.Table, path: Path) -> None:
    """Validate and write a table as CSV atomically."""
    table = schema.conform(table, path)
    sink = pa.BufferOutputStream()
    pacsv.write_csv(table, sink)
    atomic_write_bytes(path, sink.getvalue().to_pybytes())
