"""The in-process simulator: every drone's protocol core in one process (`simulator`)."""
