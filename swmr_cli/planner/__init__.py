"""The planner: Algorithm 1 over a backend session, the exact feasibility check every command
passes, the first iterates (starts/), the pricing of a stop and of a reversal, and the stateful
Planner."""
