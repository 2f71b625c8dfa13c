"""Deployment on a DYNAP-SE2 board: placement on cores, samna-shaped configuration, samna (lazy)."""
