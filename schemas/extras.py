"""The optional extras of ``pyproject.toml``, defined once, and the one error a missing one gives.

A command that needs an extra calls :func:`require_extra` before it imports the extra's modules, so that a user
without it reads one line saying what to install, not an exporter's traceback::

    error: gonogo-train export --format onnx: needs the deploy extra (No module named 'onnxscript'); install it
    with pip install -e '.[deploy]' in the gonogo-data clone
"""

from __future__ import annotations

import importlib

from schemas.errors import GoNoGoError

#: Extra -> the modules it installs that the package imports (``tests/test_dependencies.py`` keeps this and
#: ``pyproject.toml`` in step). ``torch.onnx.export(dynamo=True)`` imports ``onnx`` and ``onnxscript`` itself.
EXTRAS: dict[str, tuple[str, ...]] = {
    "deploy": ("onnx", "onnxscript", "onnxruntime"),
    "cluster": ("dask", "distributed"),
}


class MissingExtraError(GoNoGoError):
    """A command needs an optional extra that is not installed."""


def install_hint(extra: str) -> str:
    """What to type to install ``extra``."""
    return f"install it with pip install -e '.[{extra}]' in the gonogo-data clone"


def require_extra(extra: str, purpose: str, modules: tuple[str, ...] | None = None) -> None:
    """Import ``extra``'s modules (or the given subset of them); raise one actionable error if one is missing.

    Args:
        extra: a key of :data:`EXTRAS`.
        purpose: what needs it, as the user typed it (``gonogo-train export --format onnx``).
        modules: the modules this purpose needs (default: all of the extra's).

    Raises:
        MissingExtraError: a module cannot be imported.
    """
    for name in modules or EXTRAS[extra]:
        try:
            importlib.import_module(name)
        except ImportError as err:
            raise MissingExtraError(purpose, f"needs the {extra} extra ({err})", install_hint(extra)) from err
