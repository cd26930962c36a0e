"""The geoswarm launcher: plans missions, runs swarms, reports results (`swarm`)."""
