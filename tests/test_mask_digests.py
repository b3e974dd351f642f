"""The results of every preset on the bundled sample scans, pinned: a digest of each run's stage
codes (one uint8 per point: 0 kept, else the stage that removed it) and the count removed.

A change of mechanics (how neighbours are found and shared, conversions, I/O) must leave these
unchanged; a change that means to move a result updates the digest in the same commit and says
why. Digests are sha256 of the codes' bytes, first 16 hex digits.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

import smokeclean
from smokeclean.config import resolve
from smokeclean.pipeline import run

ROOT = Path(__file__).resolve().parents[1]
# path -> preset -> (digest of the stage codes, points removed)
PINNED = {
    "data/hdl32_yard_dust.pcd": {
        "default": ("248f69f5f2769040", 4024), "paper": ("febcb34365b01025", 30932),
        "ror": ("982f9a156f15a34f", 22730), "sor": ("9009cc61a2b8848c", 3141),
        "dror": ("14256345ffe97b7a", 4056), "dsor": ("661004d8c2ec4261", 37778),
        "lior": ("3880e4bbe27d6b8c", 879), "lidror": ("25b9f2b207e9b610", 1893),
    },
    "data/os0-128_tunnel_haze.pcd": {
        "default": ("96d06ca8532def99", 0), "paper": ("401e492cce3b824b", 34619),
        "ror": ("cf9b73a63a8d2f44", 6901), "sor": ("e9759e4b697fe689", 1462),
        "dror": ("497d573a7a5ce228", 150), "dsor": ("96d06ca8532def99", 0),
        "lior": ("e2aab7dd5d89e5af", 5358), "lidror": ("d8eedb39be3adc88", 78),
    },
    "data/os1-64_tunnel_smoke.pcd": {
        "default": ("34eec8a7baf19b98", 2166), "paper": ("d1c0d6f531aa2c95", 14517),
        "ror": ("ddf69b7c76785832", 2907), "sor": ("de56f4fc4899495a", 2630),
        "dror": ("606ced700ac58351", 389), "dsor": ("55e9ef03f37153c1", 0),
        "lior": ("1b97ddd2f215148d", 3407), "lidror": ("b747309f4c0eb771", 235),
    },
    "data/vlp16_junction_dust.pcd": {
        "default": ("ea541264f98ce2bf", 13777), "paper": ("a47968e30e004ee9", 25621),
        "ror": ("8708ecc4e5c77e12", 2111), "sor": ("9af386be771bb2ca", 400),
        "dror": ("5ee32c66330c6572", 2725), "dsor": ("3eba10b4ef952f00", 0),
        "lior": ("4f992ebad165c77f", 189), "lidror": ("442a6871eeba4c60", 1035),
    },
    "data/vlp32c_road_snow.pcd": {
        "default": ("0c924c4b1f7574c3", 3790), "paper": ("48d7ec742782c463", 26872),
        "ror": ("15cf01034fa70401", 27934), "sor": ("5db1d6d93f94908b", 1243),
        "dror": ("fc168c76ee8c99d2", 5456), "dsor": ("ae712c926e5a20ee", 12451),
        "lior": ("35371f3eede57e65", 4796), "lidror": ("fd50582eb35504f8", 4036),
    },
    "smokeclean/data/demo_hdl32_yard_dust.pcd": {
        "default": ("0cd4b96ee887b883", 4234), "paper": ("a7c927fa5d1395da", 29464),
        "ror": ("c55e2d356a547f1e", 21769), "sor": ("846c39f8540cd97a", 4030),
        "dror": ("b3064cef8a849404", 4356), "dsor": ("05d030859b7fc125", 48910),
        "lior": ("fe670e2e979836ee", 1028), "lidror": ("af5f897368a7e657", 2203),
    },
}


def _digest(codes) -> str:
    return hashlib.sha256(codes.tobytes()).hexdigest()[:16]


@pytest.mark.parametrize("path", sorted(PINNED))
def test_masks_of_every_preset_are_pinned(path):
    cloud = smokeclean.load(ROOT / path)
    found = {}
    for preset in PINNED[path]:
        codes = run(cloud, resolve(preset)[1]).stage
        found[preset] = (_digest(codes), int((codes != 0).sum()))
    assert found == PINNED[path]
