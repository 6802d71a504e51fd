"""PathPlanner's files: robot settings (``settings.json``) as layouts, paths (``.path``) as
references and as plans to audit, timed by PathPlannerLib itself (extra ``interop``)."""
