"""The pick-and-place task sequencer and the monitor that measures cycles,
waits and safety figures."""
