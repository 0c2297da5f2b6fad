"""The cell put together: the scenario file (its schema, loading and
checks), the Diagram built from it by short `add_*` helpers, the station
factory and the simulation loop that runs it and measures its summary."""
