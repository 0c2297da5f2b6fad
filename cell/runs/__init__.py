"""What a user runs: the scenario file, the cell Diagram built from it,
simulations, the fault campaign, benchmarks and profiles, and the body-tracker
PC's node."""
