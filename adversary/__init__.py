"""Adversaries: lying insiders, outsiders and GNSS attackers (`swarm-adversary`)."""
