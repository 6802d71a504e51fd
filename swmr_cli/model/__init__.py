"""The model stage: the layout file (config), plugin discovery (registry), the planner's model
built from both (build), and swmr init's starters."""
