"""The collision-avoidance controller of equations (1)-(4) and the speed and
separation monitoring layer beside it."""
