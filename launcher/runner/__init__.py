"""Swarms as real processes: the local supervisor (`local`) and the live view (`view`)."""
