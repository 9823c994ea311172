"""Viser views of races: only draws what it is handed."""
