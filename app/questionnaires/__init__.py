"""Questionnaires asked between a participant's races: the file format, the templates and the results."""
