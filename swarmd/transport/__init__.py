"""Message buses: in-memory (simulation) and Eclipse Zenoh (real processes)."""
