"""A ray-cast LiDAR simulator with smoke, haze and dust, for labelled test data.

>>> from smokeclean.sim import simulate_scan
>>> cloud = simulate_scan("vlp16", "tunnel", "smoke", seed=0)     # doctest: +SKIP

Every point carries ground truth: ``label`` (uint8) and ``source`` (uint8).

label: 0 environment (rock walls, roof, floor), 1 aerosol, 2 small object.

source:

====  =======  =====  ============================================
code  name     label  what
====  =======  =====  ============================================
1     rock     0      walls, roof, end faces (reflectivity ~0.2)
2     floor    0      wet floor (reflectivity ~0.12)
10    person   2      standing person, cylinder 0.22-0.25 m radius
11    pole     2      thin pole, 5 cm diameter, 2.6 m
12    pipe     2      pipes along the walls, 16-20 cm diameter
13    crate    2      boxes 0.5-1 m
14    tyre     2      dark rubber tyres (reflectivity 0.03)
15    hose     2      dark rubber hose on the floor (0.035)
16    sign     2      retro-reflective signs (reflectivity 6)
20    smoke    1      dense smoke clouds ahead of the sensor
21    haze     1      thin haze along the drift
22    dust     1      dust thrown up by a drone's propellers
====  =======  =====  ============================================
"""

from smokeclean.sim.codes import (  # noqa: F401
    AEROSOL_SOURCES,
    ENVIRONMENT_SOURCES,
    LABEL_AEROSOL,
    LABEL_ENVIRONMENT,
    LABEL_OBJECT,
    OBJECT_SOURCES,
    SOURCE_CRATE,
    SOURCE_DUST,
    SOURCE_FLOOR,
    SOURCE_HAZE,
    SOURCE_HOSE,
    SOURCE_NAMES,
    SOURCE_PERSON,
    SOURCE_PIPE,
    SOURCE_POLE,
    SOURCE_ROCK,
    SOURCE_SIGN,
    SOURCE_SMOKE,
    SOURCE_TYRE,
)
from smokeclean.sim.aerosol import AEROSOLS, parse_aerosol  # noqa: E402
from smokeclean.sim.scene import SCENES  # noqa: E402
from smokeclean.sim.sensors import SENSORS, Sensor, get_sensor  # noqa: E402
from smokeclean.sim.session import (  # noqa: E402
    Session,
    simulate_scan,
    simulate_session,
    write_session,
)

__all__ = [
    "AEROSOLS", "SCENES", "SENSORS", "Sensor", "Session", "get_sensor", "parse_aerosol",
    "simulate_scan", "simulate_session", "write_session",
    "LABEL_ENVIRONMENT", "LABEL_AEROSOL", "LABEL_OBJECT", "SOURCE_NAMES",
]
