"""Studies of many closed loops: comparisons, held-out conditions, sweeps, tunes."""
