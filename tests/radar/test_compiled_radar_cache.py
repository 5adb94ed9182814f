"""The compiled radar pass gives bit-identical cycles whether numba compiled its kernels in
this process (a cold cache: a fresh machine, CI) or loaded them from its cache, in any
order of first use, and the same as the NumPy reference in another process (the
estimator's kernels: ``tests/estimation/test_compiled_cache.py``)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from radar_ego_env.estimation.kernels import numba_available

pytestmark = pytest.mark.skipif(not numba_available(), reason="numba not installed")

TESTS = Path(__file__).resolve().parent
# every radar setting of the sampler tests, all radars and radar subsets, faults (the
# NumPy draw loop with the compiled geometry) and without; argv[2] the kernel or the order
SCRIPT = r"""
import hashlib, sys
import numpy as np
sys.path.insert(0, sys.argv[1])
sys.path.insert(0, sys.argv[1] + "/..")
from test_multi_cycle import CONFIGS, FAULTS, _inputs, _random_cycles
from radar_ego_env.radar import RadarConfig, RadarSensorModel
from radar_ego_env.radar.faults import FaultSettings
from radar_ego_env.radar.multi_cycle import sample_flat

kernel = "numpy" if sys.argv[2] == "numpy" else "numba"
names = sorted(CONFIGS)
if sys.argv[2] == "reversed":  # the kernels first run on other inputs
    names = names[::-1]
digests = {}
for name in names:
    model = RadarSensorModel(RadarConfig.from_dict(CONFIGS[name]))
    m = model.n_sensors
    for subsets in (False, True):
        for fault in (None, "both"):
            faults = None if fault is None else FaultSettings.from_dict(FAULTS[fault])
            inputs = _inputs(_random_cycles(np.random.default_rng(1), 19, m, subsets), m, subsets)
            rng = np.random.default_rng(7)
            flat = sample_flat(model.geometry, inputs, rng, faults, kernel=kernel)
            digest = hashlib.sha1()
            for a in (flat.sensor, flat.azimuth, flat.range, flat.radial_velocity, flat.label,
                      flat.counts, rng.random(4)):
                digest.update(np.ascontiguousarray(a).tobytes())
            digests[name, subsets, fault] = digest.hexdigest()
print(hashlib.sha1(repr(sorted(digests.items(), key=str)).encode()).hexdigest())
"""


def _digest(cache: Path, mode: str) -> str:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    run = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(TESTS), mode],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr
    return run.stdout.strip()


def test_radar_kernels_give_the_same_bits_cold_warm_and_as_the_reference(tmp_path: Path) -> None:
    cache = tmp_path / "numba-cache"
    cold = _digest(cache, "forward")  # the radar kernels compiled in the process
    assert any(cache.rglob("_compiled.visible_pairs*.nbc")), "the radar kernels were not cached"
    warm = _digest(cache, "reversed")  # loaded from the cache, first used on other inputs
    other = _digest(tmp_path / "other-cache", "reversed")  # compiled in the other order
    reference = _digest(cache, "numpy")  # the NumPy reference in a process of its own
    assert cold == warm == other == reference
