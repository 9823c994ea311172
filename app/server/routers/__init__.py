"""The HTTP and WebSocket routers, thin over the live race (``app.live``) and the store, one URL
prefix and one resource each (``app/server/README.md`` has the table)."""
