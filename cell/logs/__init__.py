"""Logs and views: the MCAP recorder, the live Foxglove view of its channels,
replay of recorded body frames, plots, Meshcat drawing and the system-graph
export."""
