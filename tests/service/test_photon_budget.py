"""The one constant the submit-time memory check rests on, checked against what
the renderer really builds: `snell info --integrator pm` prints the photon map
of the first pass of an example scene (photons emitted, bytes)."""
import re
import subprocess

import pytest
from cluster import CLI_BIN, SCENES

from snell_service.queue.workers import PHOTON_MAP_BYTES_PER_PHOTON

pytestmark = pytest.mark.skipif(not CLI_BIN.exists(), reason="snell is not built (make build)")
LINE = re.compile(r"photon map\s+(\d+) photons emitted, (\d+) stored, ([\d.]+) MB")


def bytes_per_photon(scene: str) -> float:
    out = subprocess.run([str(CLI_BIN), "info", str(SCENES / f"{scene}.json"), "--integrator", "pm"],
                         capture_output=True, text=True, timeout=120, check=True).stdout
    emitted, _stored, mb = LINE.search(out).groups()
    return float(mb) * 1e6 / int(emitted)  # snell info's MB are 10^6 bytes


def test_bytes_per_photon_bounds_every_example_scene_and_is_not_loose():
    measured = {s: bytes_per_photon(s) for s in ("cornell", "underwater", "glass")}
    assert max(measured.values()) <= PHOTON_MAP_BYTES_PER_PHOTON, measured
    # within 15% of the largest, so the check refuses little that would fit
    assert max(measured.values()) >= 0.85 * PHOTON_MAP_BYTES_PER_PHOTON, measured
