"""Mission planning: the planner (`plan`) and the per-step fault certificate (`certificate`)."""
