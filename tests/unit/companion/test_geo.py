"""companion.mission.geo: lat/lon <-> local north/east as PX4 and ArduPilot project them,
against known distances, each other, and sim_bridge's independent forward projection."""

import math

import numpy as np
import pytest

from companion.mission.geo import (
    GeoAnchor,
    check_lat_lon,
    project_ne_m,
    projection_for,
    unproject_deg,
)
from sim_bridge.mavlink.geodesy import ned_to_lat_lon_deg

ZURICH = (47.397742, 8.545594)
CMAC = (-35.363261, 149.165230)


@pytest.mark.parametrize("projection", ["aeqd", "equirect"])
@pytest.mark.parametrize("ref", [ZURICH, CMAC, (0.0, 179.9995), (69.0, 18.9)])
@pytest.mark.parametrize("ne", [(0.0, 0.0), (25.0, -40.0), (-1000.0, 700.0), (3000.0, 9000.0)])
def test_round_trip_is_exact_to_a_micrometre(projection, ref, ne):
    lat, lon = unproject_deg(*ne, *ref, projection)
    back = project_ne_m(lat, lon, *ref, projection)
    assert back == pytest.approx(ne, abs=1e-6)


@pytest.mark.parametrize("projection, radius_m", [("aeqd", 6371000.0),
                                                  ("equirect", 6378100.0)])
def test_known_distances(projection, radius_m):
    # 0.001 deg of latitude is R * pi / 180e3 on each firmware's sphere (PX4 111.195 m,
    # ArduPilot 111.319 m); 0.001 deg of longitude at 60 deg latitude half of it
    north, east = project_ne_m(47.398742, 8.545594, *ZURICH, projection)
    assert north == pytest.approx(radius_m * math.pi / 180e3, abs=1e-4) and abs(east) < 1e-6
    north, east = project_ne_m(60.0, 10.001, 60.0, 10.0, projection)
    assert east == pytest.approx(0.5 * radius_m * math.pi / 180e3, rel=1e-6)
    assert abs(north) < 1e-3


def test_firmware_projections_differ_as_documented():
    # the numbers in companion/mission/geo.py and docs/missions.md
    ratio = 6371000.0 / 6378100.0
    for d, form_m in ((100.0, 0.00085), (1000.0, 0.085), (10000.0, 8.53)):
        lat, lon = unproject_deg(0.0, d, *ZURICH, "aeqd")
        n, e = project_ne_m(lat, lon, *ZURICH, "equirect")
        assert math.hypot(n * ratio, e * ratio - d) == pytest.approx(form_m, rel=0.05)
        assert math.hypot(n, e - d) == pytest.approx(d * (1 - ratio), rel=0.02 if d < 1e4 else 0.3)


@pytest.mark.parametrize("projection", ["aeqd", "equirect"])
def test_agrees_with_the_simulators_forward_projection(projection):
    for ne in ((12.0, -7.5), (400.0, 250.0)):
        lat, lon = ned_to_lat_lon_deg(*ne, *ZURICH, projection)
        assert project_ne_m(lat, lon, *ZURICH, projection) == pytest.approx(ne, abs=1e-6)


def test_anchor_places_a_point_from_home():
    home = GeoAnchor(*ZURICH, (2.0, -1.0, -0.3), "aeqd")
    lat, lon = unproject_deg(10.0, 5.0, *ZURICH, "aeqd")
    ned = home.to_ned_m(lat, lon, 1.5)
    assert ned == pytest.approx([12.0, 4.0, -1.8], abs=1e-6)  # alt above home's z
    assert home.to_lat_lon_deg(ned) == pytest.approx((lat, lon), abs=1e-12)


def test_lat_lon_out_of_range_is_refused():
    with pytest.raises(ValueError, match="lat_deg must be in"):
        check_lat_lon(91.0, 0.0)
    with pytest.raises(ValueError, match="lon_deg must be in"):
        check_lat_lon(0.0, -180.5)
    with pytest.raises(ValueError, match="lat_deg"):
        project_ne_m(float("nan"), 0.0, *ZURICH)
    with pytest.raises(ValueError, match="ned_m"):
        GeoAnchor(*ZURICH, (0.0, np.inf, 0.0))


def test_projection_follows_the_autopilot():
    assert projection_for("ardupilot") == "equirect"
    assert projection_for("px4") == projection_for(None) == "aeqd"
