"""How the controllers look in every figure and view: one colour and one label each."""

from __future__ import annotations

__all__ = ["COLORS", "LABELS"]

#: Matplotlib colour of each controller.
COLORS = {"pid": "tab:orange", "nmpc": "tab:blue", "rnmpc": "tab:green", "ofnmpc": "tab:purple"}
#: Display name of each controller.
LABELS = {"pid": "PID", "nmpc": "NMPC", "rnmpc": "R-NMPC", "ofnmpc": "offset-free NMPC"}
