"""Built-in layouts, one file per entry point of the ``swmr.layouts`` group."""
