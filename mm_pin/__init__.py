"""mm_pin: an exact Pinocchio model of a nonholonomic mobile manipulator and its control."""
