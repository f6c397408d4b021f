"""Figures (matplotlib) and, lazily, the 3D view."""
