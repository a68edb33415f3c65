import numpy as np
import pytest

from haptwin.control.config import ChannelWeights
from haptwin.control.laws.negotiation import RampedWeights, negotiate
from haptwin.errors import ConfigError


def test_equal_weights_sum_the_channels():
    real, virtual = np.arange(7.0), np.ones(7)
    np.testing.assert_allclose(negotiate(real, virtual, 1.0, 1.0), real + virtual)
    np.testing.assert_allclose(negotiate(real, virtual, 0.25, 0.5), 0.25 * real + 0.5 * virtual)


@pytest.mark.parametrize(
    "real, virtual", [(7.0, 1.0), (-0.1, 1.0), (1.0, float("nan")), (1.0, float("inf"))]
)
def test_invalid_weights_are_rejected(real, virtual):
    with pytest.raises(ConfigError, match="weights"):
        ChannelWeights(real=real, virtual=virtual)


def test_a_weight_change_ramps_at_the_configured_rate():
    ramp = RampedWeights(ChannelWeights(), rate=2.0)
    ramp.set_target(ChannelWeights(real=0.0, virtual=1.0))
    live = [ramp.advance(0.001)[0] for _ in range(600)]
    assert live[0] == pytest.approx(0.998)
    assert max(abs(a - b) for a, b in zip([1.0, *live], live, strict=False)) <= 0.002 + 1e-12
    assert live[498] == pytest.approx(0.002) and live[-1] == 0.0


def test_a_rejected_weight_leaves_the_target_unchanged():
    ramp = RampedWeights(ChannelWeights(real=0.5, virtual=0.5), rate=2.0)
    with pytest.raises(ConfigError):
        ramp.set_target(ChannelWeights(real=7.0))
    assert ramp.target == ChannelWeights(real=0.5, virtual=0.5)
