"""The benchmarks: decision and MPC timings (``decisions``, ``racelab bench``), live sessions under
load against a real server (``server_load``, ``racelab bench-server``) and the participant's view
in chromium (``view``, ``racelab bench-view``). Product code never imports them."""
