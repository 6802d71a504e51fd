"""References: reference files read and resampled onto the planner's grid (samples), and the
generators of swmr ref."""
