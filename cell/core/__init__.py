"""The data every part of the cell shares: the skeleton and body-capsule types,
capsule geometry, the input errors and the fault definitions. Imports
nothing else of the cell."""
