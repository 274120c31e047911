"""The command-line kit every GoNoGo command line shares: ``gonogo-data``, ``gonogo-train`` and ``gonogo-map``.

Commands stay thin: parse options, call one library function, print. Library errors
(:class:`~schemas.errors.GoNoGoError`) become one line ``error: ...`` on stderr and exit code 1
(:func:`handle_errors`); ``--debug`` and ``--version`` come from :func:`add_global_options`.

The kit is a top-level package of its own, beside the stages, because every stage's command line uses it while
``gonogo-data`` also mounts the simulator's command: in any one stage it would make the stages import each other.
It depends on ``typer``, ``rich`` and :mod:`schemas` only, never on a stage (``tests/clikit`` checks that).
"""

from clikit.conventions import apply_conventions, choices
from clikit.errors import debug_enabled, error_line, handle_errors
from clikit.options import add_global_options, debug_callback, split_list
from clikit.progress import console, make_progress

__all__ = [
    "add_global_options",
    "apply_conventions",
    "choices",
    "console",
    "debug_callback",
    "debug_enabled",
    "error_line",
    "handle_errors",
    "make_progress",
    "split_list",
]
