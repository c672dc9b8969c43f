"""Constraints of the path and IK problems, each defined once (CasADi)."""
