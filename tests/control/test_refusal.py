"""One refusal for every loop (``control.ipc.refusal``) and the status the console gives it."""

from haptwin.control.arm.latched import StopLatched
from haptwin.control.ipc.refusal import refusal
from haptwin.control.link.passivity import check_torque_delay
from haptwin.errors import ConfigError
from haptwin.runtime.supervisor import CommandConflict, CommandRejected, rejected
from haptwin.task.trial import TrialRefused


def test_a_refusal_for_the_state_carries_conflict_and_comes_back_as_a_conflict():
    reply = refusal(7, TrialRefused("no trial is running"))
    assert (reply.id, reply.ok, reply.error) == (7, False, "no trial is running")
    assert reply.data == {"conflict": True}
    exc = rejected(reply)
    assert isinstance(exc, CommandConflict) and str(exc) == "no trial is running"


def test_a_refusal_for_the_content_is_a_plain_rejection():
    reply = refusal(8, ConfigError("x", "must be finite"))
    assert reply.data == {} and reply.error == "x: must be finite"
    exc = rejected(reply)
    assert type(exc) is CommandRejected


def test_a_latched_stop_names_what_latched():
    reply = refusal(9, StopLatched(["estop", "estop"], "the master"))
    assert reply.data == {"latched": ["estop"]}
    assert isinstance(rejected(reply), StopLatched)


def test_torque_coupling_on_a_slow_link_is_a_config_error_and_a_conflict():
    try:
        check_torque_delay("torque", 0.1, "off")
    except ConfigError as exc:
        assert "passivity" in str(exc)
        assert refusal(1, exc).data == {"conflict": True}  # a change refused by the other
    else:
        raise AssertionError("100 ms without passivity was taken")
    check_torque_delay("torque", 0.1, "two-layer")  # with passivity: taken
    check_torque_delay("position", 0.1, "off")
