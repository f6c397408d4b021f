"""The peers' bench."""
