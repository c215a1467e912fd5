"""The coordinator's error estimate (queue/estimate.py) without Redis: its fast form for
tiles whose pixels share a sample count gives the general form's floats."""
import numpy as np
import pytest

from snell_service.queue import estimate
from snell_service.queue.estimate import REPLICAS


@pytest.mark.parametrize("samples", [REPLICAS, REPLICAS + 1, 7, 64, 1000])
def test_uniform_samples_give_the_general_forms_floats(samples):
    rng = np.random.default_rng(samples)
    pixels = 4096
    rs = (rng.random(pixels * REPLICAS) * rng.choice([1e-4, 1.0, 1e5], pixels * REPLICAS)).reshape(-1, REPLICAS)
    counts = np.full(pixels, samples, np.uint32)
    fast = estimate.replica_variance(rs.ravel(), counts)
    general = estimate._general_replica_variance(rs, counts)
    assert all(np.array_equal(a, b) for a, b in zip(fast, general))


def test_mixed_or_too_few_samples_take_the_general_form():
    rs = np.arange(4.0 * REPLICAS)
    for counts in ([5, 6, 5, 5], [1, 1, 1, 1], [0, 0, 0, 0]):
        counts = np.array(counts, np.uint32)
        got = estimate.replica_variance(rs, counts)
        want = estimate._general_replica_variance(rs.reshape(-1, REPLICAS), counts)
        assert all(np.array_equal(a, b) for a, b in zip(got, want))
