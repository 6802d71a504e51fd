"""What a finished plan says: its summary, the binding limits, what relaxing them buys
(explain), the verdict of swmr plan, and swmr plot's figures."""
