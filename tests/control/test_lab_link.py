import numpy as np
import pytest

from haptwin.control.ipc.lab_link import RECORD, RECORD_WIDTH, LabLink, LinkError


@pytest.fixture
def link():
    made = LabLink.create()
    yield made
    made.close()


def test_a_record_round_trips_between_mappings(link):
    other = LabLink.attach(link.name)
    assert other.read("slave") is None  # nothing published yet
    record = np.arange(RECORD_WIDTH, dtype=float)
    link.publish("slave", record)
    got = other.read("slave")
    assert np.array_equal(got, record)
    assert np.array_equal(got[RECORD["q"]], record[RECORD["q"]])
    assert other.read("master") is None
    other.close()


def test_a_record_being_written_is_not_returned(link):
    link.publish("master", np.ones(RECORD_WIDTH))
    link._int[5] += 1  # the master's sequence counter left odd: a writer mid-way
    assert link.read("master", tries=5) is None
    link._int[5] += 1
    assert link.read("master") is not None


def test_console_words_count_and_the_heartbeat_ages(link):
    other = LabLink.attach(link.name)
    assert (other.estops, other.resets, other.shutdown) == (0, 0, False)
    assert other.heartbeat_age() == float("inf")
    link.estop()
    link.estop()
    link.request_reset()
    link.request_shutdown()
    link.beat()
    assert (other.estops, other.resets, other.shutdown) == (2, 1, True)
    assert other.heartbeat_age() < 1.0
    other.close()


def test_attaching_to_a_missing_link_names_it():
    with pytest.raises(LinkError, match="no lab link named"):
        LabLink.attach("haptwin_no_such_link")
