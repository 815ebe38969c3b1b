"""Tele-operation recorder for demonstrations (arrives with its own issue)."""
