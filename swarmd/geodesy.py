"""WGS-84 <-> local ENU, through pymap3d (tested geodesy, not hand-written formulas)."""

from __future__ import annotations

import pymap3d

from swarmd.mission import Origin


def geodetic_to_enu(
    lat_deg: float, lon_deg: float, alt_m: float, origin: Origin
) -> tuple[float, float, float]:
    e, n, u = pymap3d.geodetic2enu(
        lat_deg, lon_deg, alt_m, origin.lat_deg, origin.lon_deg, origin.alt_m
    )
    return float(e), float(n), float(u)


def enu_to_geodetic(pos_enu_m: tuple[float, ...], origin: Origin) -> tuple[float, float, float]:
    """Latitude and longitude in degrees, altitude in metres.

    A 2-D point flies at the origin's altitude."""
    e, n = pos_enu_m[0], pos_enu_m[1]
    u = pos_enu_m[2] if len(pos_enu_m) > 2 else 0.0
    lat, lon, alt = pymap3d.enu2geodetic(e, n, u, origin.lat_deg, origin.lon_deg, origin.alt_m)
    return float(lat), float(lon), float(alt)
