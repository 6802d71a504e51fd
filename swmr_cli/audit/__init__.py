"""swmr check: a plan file audited against its layout by code of its own (it shares no formula
with the planner; tests/test_audit.py holds the wall)."""
