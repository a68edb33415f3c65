import numpy as np

from haptwin.sim.hand import Tremor
from haptwin.sim.normal_blocks import BLOCK_TICKS, NormalBlocks


def test_blocks_give_the_per_call_draws_in_order():
    per_call = np.random.default_rng([0, 0, 7])
    blocks = NormalBlocks(np.random.default_rng([0, 0, 7]), 3)
    for _ in range(2 * BLOCK_TICKS + 17):  # across refills
        assert blocks.next() == per_call.standard_normal(3).tolist()


def test_two_tremors_sharing_blocks_draw_as_two_sharing_the_generator():
    shared = NormalBlocks(np.random.default_rng(5), 3)
    a, b = Tremor(0.3, 10.0, 0.001, shared), Tremor(0.2, 9.0, 0.001, shared)
    rng = np.random.default_rng(5)
    a1, a2, b1, b2 = np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3)
    for k in range(1500):
        tremor = a if k % 3 else b
        got = tremor.sample()
        # The vector form of the AR(2) resonator, on the same generator.
        y1, y2 = (a1, a2) if k % 3 else (b1, b2)
        y = tremor._a1 * y1 + tremor._a2 * y2 + tremor._gain * rng.standard_normal(3)
        if k % 3:
            a1, a2 = y, a1
        else:
            b1, b2 = y, b1
        np.testing.assert_array_equal(got, y)
