"""A ray-cast LiDAR simulator with smoke, haze, dust and snow, for labelled test data.

>>> from smokeclean.sim import simulate_scan
>>> cloud = simulate_scan("hdl32", "yard", "dust", seed=0)     # doctest: +SKIP

Scenes: ``tunnel`` and ``junction`` (mine drifts), ``yard`` (an open pit yard) and ``road``
(a town road). Intensity models: ``velodyne``, ``ouster`` and ``legacy``
(:mod:`smokeclean.sim.intensity`). Every point carries ground truth: ``label`` (uint8) and
``source`` (uint8). A session's map as a SLAM system saves it: :mod:`smokeclean.sim.maps`.

label: 0 environment, 1 aerosol, 2 small object (also vehicles and poles: things to keep).

source:

====  ==============  =====  ===========================================================
code  name            label  what
====  ==============  =====  ===========================================================
1     rock            0      drift walls, roof, end faces (reflectivity ~0.2)
2     floor           0      wet drift floor (reflectivity ~0.12)
3     ground          0      yard gravel (~0.48, darker wet patches)
4     berm            0      yard berms, stockpile and pit wall (~0.36)
5     road            0      asphalt (~0.12, slush patches) and lane markings (0.45)
6     kerb            0      kerb stones and snow-covered pavements (~0.45)
7     building        0      building fronts (0.08-0.25) with glass windows (0.02)
10    person          2      standing person, cylinder 0.22-0.25 m radius
11    pole            2      poles, lamp posts, a lighting mast
12    pipe            2      pipes along the drift walls, 16-20 cm diameter
13    crate           2      boxes 0.5-1 m
14    tyre            2      dark rubber tyres (reflectivity 0.03)
15    hose            2      dark rubber hose on the drift floor (0.035)
16    sign            2      retro-reflective signs (reflectivity 6)
17    vehicle         2      cars, a pickup, a haul truck (paint 0.08-0.6, glass 0.02)
18    walker          2      a person walking through the scene (:mod:`smokeclean.sim.movers`)
19    moving_vehicle  2      a vehicle driving through the scene, tyres and glass included
20    smoke           1      dense smoke clouds ahead of the sensor
21    haze            1      thin haze along the drift
22    dust            1      dust thrown up by a drone's propellers or behind a vehicle
23    snow            1      falling snow flakes
24    mat             2      a dark rubber mat on the floor (reflectivity 0.03)
====  ==============  =====  ===========================================================
"""

from smokeclean.sim.aerosol import AEROSOLS, parse_aerosol
from smokeclean.sim.codes import (  # noqa: F401
    AEROSOL_SOURCES,
    ENVIRONMENT_SOURCES,
    LABEL_AEROSOL,
    LABEL_ENVIRONMENT,
    LABEL_OBJECT,
    MOVING_SOURCES,
    OBJECT_SOURCES,
    SOURCE_BERM,
    SOURCE_BUILDING,
    SOURCE_CRATE,
    SOURCE_DUST,
    SOURCE_FLOOR,
    SOURCE_GROUND,
    SOURCE_HAZE,
    SOURCE_HOSE,
    SOURCE_KERB,
    SOURCE_MAT,
    SOURCE_MOVING_VEHICLE,
    SOURCE_NAMES,
    SOURCE_PERSON,
    SOURCE_PIPE,
    SOURCE_POLE,
    SOURCE_ROAD,
    SOURCE_ROCK,
    SOURCE_SIGN,
    SOURCE_SMOKE,
    SOURCE_SNOW,
    SOURCE_TYRE,
    SOURCE_VEHICLE,
    SOURCE_WALKER,
)
from smokeclean.sim.intensity import INTENSITY_MODELS
from smokeclean.sim.scene import SCENES
from smokeclean.sim.sensors import SENSORS, Sensor, get_sensor
from smokeclean.sim.session import (
    Session,
    simulate_scan,
    simulate_session,
    write_session,
)

__all__ = [
    "AEROSOLS",
    "INTENSITY_MODELS",
    "LABEL_AEROSOL",
    "LABEL_ENVIRONMENT",
    "LABEL_OBJECT",
    "SCENES",
    "SENSORS",
    "SOURCE_NAMES",
    "Sensor",
    "Session",
    "get_sensor",
    "parse_aerosol",
    "simulate_scan",
    "simulate_session",
    "write_session",
]
