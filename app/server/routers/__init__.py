"""The HTTP and WebSocket routers, thin over the live race (``app.live``) and the store: the
experimenter's API, the participant's, the dashboard's, the pages and the participant socket."""
