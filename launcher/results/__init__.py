"""What a mission left behind: drone logs (`logs`), summary.json and its table (`report`),
the mission plot (`plot`), and where a benchmark's figures came from (`provenance`)."""
