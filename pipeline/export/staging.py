"""Putting a finished export at ``--out`` so that a kill at any moment leaves the old one or the new one there.

Replacing an earlier folder export is one atomic exchange of the staged folder and ``--out``
(``renameat2(RENAME_EXCHANGE)`` on Linux): before it the old export is at ``--out``, after it the new one, and the
old one, now under the staged name, is deleted. Where the system cannot exchange (another OS, a file system
without it) the old export is first renamed aside under a hidden name that says so (``.OUT~old.<owner>.tmp``) and
the new one renamed in; a kill between the two leaves ``--out`` missing for that moment only, and the next export
to ``--out`` puts the old one back before anything else.

Temporary files and folders an export leaves when it is killed (``.OUT.<host>.<pid>-<start>.<token>.tmp``) name
their owner; the next export to ``--out`` removes those of dead processes of this host, as the dataset's own
writers sweep theirs (:func:`schemas.io.sweep_dead_temps`). Only names beside ``--out`` that start with its own
name are looked at: nothing else in the parent folder is touched.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import os
import re
import shutil
import sys
from pathlib import Path

from pipeline.errors import ExportError
from schemas.io import owner_alive, temp_owner, temp_path

OLD_MARK = "~old"  # in the hidden name of an earlier export moved aside (the fallback without an exchange)
_TEMP_TAIL = re.compile(r"[^./]+\.\d+-\d+\.[0-9a-f]{8}\.tmp")  # what temp_path adds after the name
_AT_FDCWD = -100
_RENAME_EXCHANGE = 2


def _libc_exchange(a: Path, b: Path) -> bool:
    """Atomically swap the paths ``a`` and ``b``; False where the system cannot (then nothing happened)."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


#: the exchange used by :func:`replace_folder` (tests set it to a function returning False to run the fallback)
exchange = _libc_exchange


def replace_folder(tmp: Path, out: Path) -> None:
    """Put the staged folder ``tmp`` at ``out`` (see the module docstring): ``out``, if present, is replaced."""
    if not out.exists():
        os.replace(tmp, out)
        return
    if exchange(tmp, out):
        shutil.rmtree(tmp, ignore_errors=True)  # the old export, under the staged name
        return
    old = temp_path(out.with_name(out.name + OLD_MARK))
    os.replace(out, old)
    os.replace(tmp, out)
    shutil.rmtree(old, ignore_errors=True)


def prepare_out(out: Path) -> list[Path]:
    """Make ``out``'s parent folder, put back an earlier export a killed replace left aside, and remove the
    temporaries of killed exports to ``out``; returns what was removed.

    Raises:
        ExportError: the parent cannot be a folder (a file is in the way, no permission).
    """
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ExportError(out, f"its folder {out.parent} cannot be made ({err.strerror or err})",
                          "choose an --out inside a folder (no file in its path)") from err
    if not out.parent.is_dir():
        raise ExportError(out, f"{out.parent} is not a folder", "choose an --out inside a folder")
    dead: list[Path] = []
    for entry in out.parent.iterdir():
        name = entry.name
        ours = [p for p in (f".{out.name}.", f".{out.name}{OLD_MARK}.") if name.startswith(p)]
        if not any(_TEMP_TAIL.fullmatch(name[len(p):]) for p in ours):
            continue
        owner = temp_owner(name)
        if owner is not None and owner_alive(owner) is False:
            dead.append(entry)
    aside = sorted(p for p in dead if p.name.startswith(f".{out.name}{OLD_MARK}."))
    if aside and not (out.exists() or out.is_symlink()):
        os.replace(aside[0], out)  # the earlier export a killed replace had moved aside
        dead.remove(aside[0])
    for p in dead:
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p, ignore_errors=True)
        else:
            with contextlib.suppress(FileNotFoundError):
                p.unlink()
    return dead
