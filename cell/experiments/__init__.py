"""What is measured over many runs: randomized studies and their reports,
the fault campaign, the comparison of the collaboration modes, benchmarks
and profiles, and the calibration runs of the Kinects."""
