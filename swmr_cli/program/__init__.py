"""The conic program of each subproblem (eq. 17): its fixed structure per horizon, the numbers
of each period and iteration, and the small programs of the first iterates. Pure: nothing here
solves."""
