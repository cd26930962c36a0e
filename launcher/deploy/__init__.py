"""Containers: the Docker and compose tools, the offline image, the in-container netem."""
