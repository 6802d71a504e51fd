"""Built-in cost terms, one file per entry point of the ``swmr.costs`` group."""
