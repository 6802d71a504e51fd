"""Built-in constraint terms, one file per entry point of the ``swmr.constraints`` group."""
