"""The simulated operator: a kinematic human who does the paper's assembly
phases, reaches, leans and intrudes."""
