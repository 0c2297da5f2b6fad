"""Logs and views: the MCAP recorder, replay of recorded body frames, plots,
Meshcat drawing and the system-graph export."""
