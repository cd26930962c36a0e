"""Hand-written stand-ins for what the tests cannot have (an autopilot)."""
