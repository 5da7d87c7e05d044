"""The robot: its URDF loaded into Pinocchio, the rolling constraint, the reduced dynamics and its drives."""
