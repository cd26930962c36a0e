"""geoswarm drone daemon: one drone, one process."""
