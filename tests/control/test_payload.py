import math

import numpy as np
import pytest

from haptwin.control.payload import Payload
from haptwin.errors import ConfigError


def test_solid_cylinder_mass_and_inertia_match_hand_computed_values():
    p = Payload.solid_cylinder(radius=0.01, length=0.12, density=2700.0, center_z=0.03)
    mass = 2700.0 * math.pi * 0.01**2 * 0.12  # 0.10179 kg
    assert p.mass == pytest.approx(mass)
    assert p.com == (0.0, 0.0, 0.03)
    np.testing.assert_allclose(
        p.inertia_matrix,
        np.diag([mass * (3 * 0.01**2 + 0.12**2) / 12] * 2 + [mass * 0.01**2 / 2]),
    )


@pytest.mark.parametrize("mass", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_mass_is_rejected(mass):
    with pytest.raises(ConfigError, match="payload.mass"):
        Payload(mass=mass)


def test_non_symmetric_inertia_is_rejected():
    with pytest.raises(ConfigError, match="symmetric"):
        Payload(mass=1.0, inertia=((1.0, 0.5, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)))
