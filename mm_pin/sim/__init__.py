"""The simulator: the closed loop of a plant and a law, in Python and compiled, and its result."""
