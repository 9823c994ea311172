"""Figures for a paper (matplotlib): study results, sweep curves, a trial's belief and paths."""
