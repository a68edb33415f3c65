"""The console's view of a telemetry row (``server.state_view``)."""

import numpy as np

from haptwin.control.ipc.layout import INDEX, WIDTH
from haptwin.server.state_view import row_state


def test_the_slave_s_saturation_reaches_the_console_by_name_with_its_count():
    row = np.zeros(WIDTH)
    row[INDEX["saturation_s"]] = 5  # velocity and contact
    row[INDEX["saturation_count_s"]] = 12
    assert row_state(row)["saturation"] == {"flags": ["velocity", "contact"], "count": 12}
    row[INDEX["saturation_s"]] = 0
    assert row_state(row)["saturation"]["flags"] == []
