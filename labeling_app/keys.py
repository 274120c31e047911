"""The app's keyboard: default keys per view, ``--keys action=key,...`` remapping and the collision check.

Plain Python (no Streamlit needed). A key is one letter or digit, or a named key (``Left``, ``Enter``, ``F2``...),
optionally with modifiers (``Ctrl+``, ``Alt+``, ``Shift+``, ``Cmd+``), normalised the way Streamlit's button
shortcuts are (``ctrl+k``), so that two spellings of one key are recognised as one. ``c`` and ``r`` are Streamlit's
own keys (clear cache, rerun) and cannot be used.

The one-by-one view uses ``go``, ``no_go``, ``unsure``, ``undo``, ``previous`` and ``next``; the grid view uses
``commit`` (the page, unmarked frames as GO), ``undo`` (the last page) and one key per cell (``1`` ... ``9``,
``0``). A remap that gives two actions of one view the same key is refused, naming both.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

ACTIONS = ("go", "no_go", "unsure", "undo", "previous", "next", "commit")
SINGLE_VIEW = ("go", "no_go", "unsure", "undo", "previous", "next")
GRID_VIEW = ("commit", "undo")
DEFAULT_KEYS: Mapping[str, str] = MappingProxyType({
    "go": "g", "no_go": "n", "unsure": "u", "undo": "z", "previous": "left", "next": "right", "commit": "g"})
CELL_KEYS = ("1", "2", "3", "4", "5", "6", "7", "8", "9", "0")
RESERVED = ("c", "r")  # Streamlit's clear-cache and rerun keys
_MODIFIERS = {"ctrl": "ctrl", "control": "ctrl", "cmd": "cmd", "command": "cmd", "meta": "cmd", "alt": "alt",
              "option": "alt", "shift": "shift", "mod": "ctrl"}
_MODIFIER_ORDER = ("ctrl", "cmd", "alt", "shift")
_NAMED = {"enter": "enter", "return": "enter", "space": "space", "spacebar": "space", "tab": "tab",
          "escape": "escape", "esc": "escape", "backspace": "backspace", "delete": "delete", "del": "delete",
          "home": "home", "end": "end", "pageup": "pageup", "pagedown": "pagedown", "left": "left",
          "arrowleft": "left", "right": "right", "arrowright": "right", "up": "up", "arrowup": "up", "down": "down",
          "arrowdown": "down"}
_SHOWN = {"left": "←", "right": "→", "up": "↑", "down": "↓"}


class KeysError(ValueError):
    """A ``--keys`` value is wrong; the message says which part and what to type."""


def _plain_key(tok: str) -> bool:
    """One ASCII letter or digit, or a function key F1-F24."""
    single = len(tok) == 1 and tok.isascii() and tok.isalnum()
    return single or (tok.startswith("f") and tok[1:].isdigit() and 1 <= int(tok[1:]) <= 24)


def normalise_key(spec: str) -> str:
    """``spec`` (``g``, ``Left``, ``Ctrl+K``) in Streamlit's shortcut form (``g``, ``left``, ``ctrl+k``).

    Raises:
        KeysError: empty, several keys, only modifiers, an unknown named key, or a reserved key (c, r).
    """
    tokens = [t.strip().lower() for t in spec.split("+") if t.strip()]
    if not tokens:
        raise KeysError(f"empty key {spec!r}")
    mods: set[str] = set()
    key: str | None = None
    for tok in tokens:
        if tok in _MODIFIERS:
            mods.add(_MODIFIERS[tok])
            continue
        if key is not None:
            raise KeysError(f"{spec!r} names more than one key")
        if tok in _NAMED:
            key = _NAMED[tok]
        elif _plain_key(tok):
            key = tok
        else:
            raise KeysError(f"{spec!r} is not a key (a letter or digit, Left, Right, Up, Down, Enter, Space, Tab, "
                            "Escape, Backspace, Delete, Home, End, PageUp, PageDown or F1-F24)")
    if key is None:
        raise KeysError(f"{spec!r} has modifiers but no key")
    if key in RESERVED:
        raise KeysError(f"{spec!r}: c and r are Streamlit's own keys (clear cache, rerun); pick another")
    return "+".join([m for m in _MODIFIER_ORDER if m in mods] + [key])


def shown(key: str) -> str:
    """How a normalised key is written on a button: ``g``, ``←``, ``Ctrl+K``."""
    parts = key.split("+")
    return "+".join([p.capitalize() for p in parts[:-1]] + [_SHOWN.get(parts[-1], parts[-1].capitalize()
                                                                     if len(parts[-1]) > 1 else parts[-1])])


@dataclass(frozen=True)
class KeyMap:
    """The key of every action (normalised), and the grid's cell keys."""

    keys: Mapping[str, str]
    cells: tuple[str, ...] = CELL_KEYS

    def __getitem__(self, action: str) -> str:
        return self.keys[action]

    def view_keys(self, view: str) -> dict[str, str]:
        """``name -> key`` of every key of a view (``single`` or ``grid``; the grid's cells as ``cell 1`` ...)."""
        if view == "single":
            return {a: self.keys[a] for a in SINGLE_VIEW}
        return {**{a: self.keys[a] for a in GRID_VIEW}, **{f"cell {i + 1}": k for i, k in enumerate(self.cells)}}

    def help_line(self, view: str) -> str:
        """One line naming the keys of a view, for the sidebar."""
        if view == "single":
            k = self.keys
            return (f"Keys: {shown(k['go'])} GO · {shown(k['no_go'])} NO GO · {shown(k['unsure'])} unsure · "
                    f"{shown(k['undo'])} undo · {shown(k['previous'])} previous · {shown(k['next'])} next.")
        cells = f"{shown(self.cells[0])}-{shown(self.cells[-1])}" if len(self.cells) > 1 else shown(self.cells[0])
        return (f"Keys: {cells} (or a click) mark a cell NO GO, again unsure, again unmarked · "
                f"{shown(self.keys['commit'])} commit the page (unmarked frames GO) · "
                f"{shown(self.keys['undo'])} undo the last page.")


def check_collisions(km: KeyMap) -> None:
    """Refuse a key map where two keys of one view are the same key.

    Raises:
        KeysError: naming the view, the key and the actions sharing it.
    """
    for view, title in (("single", "one-by-one"), ("grid", "grid")):
        seen: dict[str, str] = {}
        for name, key in km.view_keys(view).items():
            if key in seen:
                raise KeysError(f"{name}={shown(key)} collides with {seen[key]}={shown(key)} in the {title} view; "
                                "give each action of a view its own key")
            seen[key] = name


def parse_keys(specs: list[str] | None) -> KeyMap:
    """The key map from ``--keys`` values (``go=1,no_go=0`` or repeated), on top of :data:`DEFAULT_KEYS`.

    Raises:
        KeysError: an unknown action, a bad key, an action given twice, or a collision within a view.
    """
    keys = dict(DEFAULT_KEYS)
    given: set[str] = set()
    for spec in specs or []:
        for item in (p.strip() for p in spec.split(",")):
            if not item:
                continue
            action, sep, key = item.partition("=")
            action = action.strip().lower().replace("-", "_")
            if not sep or not key.strip():
                raise KeysError(f"{item!r} is not action=key (e.g. go=1,no_go=0,unsure=2)")
            if action not in ACTIONS:
                raise KeysError(f"unknown action {action!r} (one of {', '.join(ACTIONS)})")
            if action in given:
                raise KeysError(f"{action} given twice")
            given.add(action)
            keys[action] = normalise_key(key)
    km = KeyMap(MappingProxyType(keys))
    check_collisions(km)
    return km
