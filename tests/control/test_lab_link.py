import numpy as np
import pytest

from haptwin.control.ipc.lab_link import RECORD, RECORD_WIDTH, LabLink, LinkError


def lab_without_processes(link, here: str = "both"):
    """A lab's supervisor with ``link`` as its lab link and no arm process started."""
    from haptwin.control.lab_config import ArmSpec, LabConfig, NetLinkConfig
    from haptwin.runtime.lab_supervisor import LabSupervisor
    from haptwin.runtime.process import ProcessConfig

    net = None if here == "both" else NetLinkConfig(here=here)
    lab = LabConfig(ArmSpec("fr3", "10.0.0.2"), ArmSpec("fr3", "10.0.0.3"), link=net)
    supervisor = LabSupervisor(ProcessConfig(), lab)
    supervisor.link = link
    return supervisor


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


def test_a_link_of_another_version_is_refused_naming_both_versions(link):
    from haptwin.control.ipc import lab_link

    header = np.ndarray((16,), dtype=np.int64, buffer=link.shm.buf)
    header[1] = lab_link.VERSION - 1  # a haptwin of the record's previous layout made it
    with pytest.raises(
        LinkError, match=rf"v{lab_link.VERSION - 1}; this haptwin reads v{lab_link.VERSION}"
    ):
        LabLink.attach(link.name)
    header[1] = lab_link.VERSION


def test_a_network_message_of_another_record_version_is_refused():
    import struct

    from haptwin.control.ipc import lab_link
    from haptwin.control.ipc.link_session import LinkEnd

    key = bytes(range(32))
    master, slave = LinkEnd("master", key), LinkEnd("slave", key)
    record = np.ones(RECORD_WIDTH)
    for _ in range(3):  # hellos both ways, then records under the session's key
        for message in master.outgoing(record, 0.0):
            slave.accept(message, 0.0)
        for message in slave.outgoing(record, 0.0):
            master.accept(message, 0.0)
    message = bytearray(master.outgoing(record, 0.0)[0])
    old = bytes(message)
    struct.pack_into("<H", message, 4, lab_link.VERSION - 1)  # the version after the magic
    assert not slave.accept(bytes(message), 0.0)
    assert slave.refused["malformed"] == 1
    assert slave.accept(old, 0.0)


def test_a_confirmation_reaches_only_an_arm_that_waits_for_that_motion(link):
    from haptwin.control.ipc import commands as cmd
    from haptwin.control.ipc.lab_link import Motion
    from haptwin.errors import ConfigError, HaptwinError

    with pytest.raises(ConfigError, match="unknown motion 'jump'.*approach"):
        cmd.ConfirmMotion("jump")
    supervisor = lab_without_processes(link)
    master, slave = np.zeros(RECORD_WIDTH), np.zeros(RECORD_WIDTH)
    slave[RECORD["awaiting"]] = Motion.DESCEND
    link.publish("master", master)
    link.publish("slave", slave)
    with pytest.raises(
        HaptwinError,
        match="no arm waits for align: the master waits for nothing, the slave waits for descend",
    ):
        supervisor.send(cmd.ConfirmMotion("align"))
    assert link.confirms == 0  # nothing sent
    reply = supervisor.send(cmd.ConfirmMotion("descend"))
    assert reply.ok and reply.data == {"confirmed": "descend"}
    assert (link.confirms, link.confirmed) == (1, Motion.DESCEND)


def test_a_confirmation_is_refused_while_a_stop_is_latched(link):
    from haptwin.control.arm.latched import StopLatched
    from haptwin.control.ipc import commands as cmd
    from haptwin.control.ipc.lab_link import Motion
    from haptwin.control.ipc.layout import FAULT_BITS, bits

    supervisor = lab_without_processes(link)
    slave = np.zeros(RECORD_WIDTH)
    slave[RECORD["awaiting"]] = Motion.ALIGN
    slave[RECORD["faults"]] = bits(["estop"], FAULT_BITS)
    link.publish("master", np.zeros(RECORD_WIDTH))
    link.publish("slave", slave)
    with pytest.raises(StopLatched, match="slave: estop"):
        supervisor.send(cmd.ConfirmMotion("align"))
    assert link.confirms == 0


def test_a_slave_hosts_console_leaves_the_reset_and_commands_to_the_masters(link):
    """Two hosts: the slave's host e-stops and confirms its own arm's motions; the reset
    and the commands belong to the master's console, and a motion only the other host's
    arm waits for is confirmed there, where someone stands by that arm."""
    from haptwin.control.ipc import commands as cmd
    from haptwin.control.ipc.lab_link import Motion
    from haptwin.errors import HaptwinError

    supervisor = lab_without_processes(link, here="slave")
    assert supervisor.roles == ("slave",)
    master, slave = np.zeros(RECORD_WIDTH), np.zeros(RECORD_WIDTH)
    master[RECORD["awaiting"]] = Motion.APPROACH
    link.publish("master", master)  # the master's record, as the slave's process mirrors it
    link.publish("slave", slave)
    with pytest.raises(HaptwinError, match="reset from the master's console"):
        supervisor.send(cmd.Reset())
    with pytest.raises(HaptwinError, match="commands from the master's console"):
        supervisor.send(cmd.SetCondition("torque"))
    with pytest.raises(HaptwinError, match="the master arm waits for approach: confirm it at"):
        supervisor.send(cmd.ConfirmMotion("approach"))
    assert (link.resets, link.confirms) == (0, 0)  # nothing sent
    slave[RECORD["awaiting"]] = Motion.APPROACH
    link.publish("slave", slave)
    assert supervisor.send(cmd.ConfirmMotion("approach")).ok  # its own arm's motion
    assert link.confirms == 1
    assert supervisor.send(cmd.EStop()).ok and link.estops == 1  # always, on any host
    status = supervisor.arm_status("master")
    assert status["remote"] and status["phase"] == "connecting" and status["alive"]
