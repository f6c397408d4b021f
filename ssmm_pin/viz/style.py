"""How the controllers look in every figure and view: one colour and one label each."""

from __future__ import annotations

__all__ = ["COLORS", "LABELS", "OTHER_COLORS", "color_of", "label_of"]

#: Matplotlib colour of each controller.
COLORS = {"pid": "tab:orange", "nmpc": "tab:blue", "rnmpc": "tab:green", "ofnmpc": "tab:purple"}
#: Display name of each controller.
LABELS = {"pid": "PID", "nmpc": "NMPC", "rnmpc": "R-NMPC", "ofnmpc": "offset-free NMPC"}
#: Colours of the controllers from outside, given in the order of their names' hash.
OTHER_COLORS = ("tab:red", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:gray")


def color_of(name: str) -> str:
    """The colour of controller ``name``: its own, or (a controller from outside) one of
    :data:`OTHER_COLORS`, the same one in every figure and view."""
    import zlib

    return COLORS.get(name) or OTHER_COLORS[zlib.crc32(name.encode()) % len(OTHER_COLORS)]


def label_of(name: str) -> str:
    """The display name of controller ``name`` (its name, for one from outside)."""
    return LABELS.get(name, name)
