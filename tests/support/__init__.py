"""Shared test support: a real uvicorn server and a real browser."""
