"""The geoswarm launcher: plans missions, runs swarms, reports results (`swarm`).

Its sub-packages are layers. A layer imports only from the layers below it (and from
`swarmd` and `adversary`), never from one beside or above it:

    cli                   the `swarm` command, one module per sub-command
    study     runner      the campaign study; swarms as real processes or containers (local,
                          compose, fault schedules, live view)
    results   deploy      drone logs, summary.json, the mission plot, provenance; docker,
                          the offline image, netem inside a container
    simulation  planning  the in-process simulator; the planner and its certificate
    mission_dir           the checks of a mission directory, before anything starts

So no engine imports a CLI module, and the simulator and the planner know nothing of
how their outcomes are reported. `tests/unit/test_layers.py` enforces this.
"""
