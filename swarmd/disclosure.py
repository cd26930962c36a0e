"""What a drone may show of where it is: nothing ahead of its Reveal (issue 19 §3).

Commit-reveal hides each drone's measured point until the step's Reveal. Any channel
that shows the vehicle's position (Zenoh telemetry, the MAVLink output to a ground
station) would undo that: at its point the drone *is* its secret, and while it flies
there its position and heading draw a line to it. So both channels show the position
that `PositionDisclosure` gives, and the rule lives here only:

- Before the first flight the drone stands at the launch point: shown as it is.
- A flight to step s's point (a `FlyTo` of a step 0 <= s < K) *withholds*: from then
  on the shown position is the one the drone had at that moment, which is public (the
  launch point, or its point of step s-1, which its Reveal already published), with
  no motion. A flight issued while already withholding keeps the older position.
- The drone's own Reveal of step s, once it is on the bus, *discloses*: the true
  position again, which is now at (or near) a published point.
- The other flights go to public places (the final leg to the decided waypoint, the
  return to launch on an abort) and change nothing. A drone that withdrew (jammed),
  or aborted before its Reveal, keeps withholding: its point stays its own.

What this does not hide: the step, attempt and phase in telemetry. The phase tells
when a drone arrived, but its Commit on the bus tells that just as well.
"""

from __future__ import annotations

from swarmd.vehicle.base import Vehicle


class PositionDisclosure:
    """The position a drone shows outside the protocol (module docstring)."""

    def __init__(self, vehicle: Vehicle, steps: int) -> None:
        self.vehicle, self.steps = vehicle, steps
        self._held: tuple[float, ...] | None = None  # None: disclosing
        self._secret_step: int | None = None
        self.changes = 0  # counts switches, so a velocity is not taken across one

    @property
    def withholding(self) -> bool:
        return self._held is not None

    def position_enu_m(self) -> tuple[float, ...]:
        """Where the drone may be shown to be now."""
        if self._held is not None:
            return self._held
        return tuple(float(x) for x in self.vehicle.position_enu_m)

    def flying(self, step: int) -> None:
        """The vehicle was sent off on a leg serving `step` (K: the final leg, -1: home)."""
        if not 0 <= step < self.steps:
            return  # a public destination
        self._secret_step = step
        if self._held is None:
            self._held = tuple(float(x) for x in self.vehicle.position_enu_m)
            self.changes += 1

    def revealed(self, step: int) -> None:
        """Our Reveal of `step` has been put on the bus."""
        if self._held is not None and step == self._secret_step:
            self._held = None
            self.changes += 1


__all__ = ["PositionDisclosure"]
