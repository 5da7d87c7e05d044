"""The plants a run can integrate: the rolling plant, the plant that can slip, and their support loads."""
