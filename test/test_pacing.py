"""Tests of the simulator's pacing: wall-clock credit, lockstep's hold and discarded answers."""

import pytest

from ehpf_ros.nodes.pacing import Hold, MAX_LAG_WALL_S, Pacing

DT = 0.01  # [s] a physics step
SCAN_PERIOD = 0.1  # [s]


def steps_paid(pacing: Pacing) -> int:
    steps = 0
    while pacing.take_step():
        steps += 1
    return steps


def test_wall_time_times_the_factor_pays_for_whole_steps_and_keeps_the_rest():
    pacing = Pacing(DT, SCAN_PERIOD, lockstep=False, now_s=10.0)
    assert pacing.tick(10.025) == pytest.approx(0.025)
    assert not pacing.add_credit(0.025, real_time_factor=2.0)
    assert steps_paid(pacing) == 5
    assert pacing.credit_s == pytest.approx(0.0, abs=1e-12)
    pacing.add_credit(0.004, real_time_factor=1.0)
    assert steps_paid(pacing) == 0 and pacing.credit_s == pytest.approx(0.004)


def test_after_a_stall_the_credit_is_capped():
    pacing = Pacing(DT, SCAN_PERIOD, lockstep=False, now_s=0.0)
    assert pacing.add_credit(10.0, real_time_factor=4.0)
    assert pacing.credit_s == pytest.approx(MAX_LAG_WALL_S * 4.0)
    slow = Pacing(DT, SCAN_PERIOD, lockstep=False, now_s=0.0)
    assert slow.add_credit(10.0, real_time_factor=0.1)
    assert slow.credit_s == pytest.approx(SCAN_PERIOD)  # never less than a scan period


def test_in_lockstep_a_scan_holds_time_until_answered_or_timed_out():
    pacing = Pacing(DT, SCAN_PERIOD, lockstep=True, now_s=0.0)
    assert pacing.hold(1.0, timeout_s=0.5) is Hold.NONE
    pacing.scan_out(1.0)
    assert pacing.hold(1.4, timeout_s=0.5) is Hold.WAITING
    assert pacing.hold(1.5, timeout_s=0.5) is Hold.TIMED_OUT
    assert pacing.hold(1.6, timeout_s=0.5) is Hold.NONE
    pacing.scan_out(2.0)
    assert pacing.answer() == (True, False)
    assert pacing.hold(2.1, timeout_s=0.5) is Hold.NONE
    assert pacing.answer() == (False, False)  # answers no scan


def test_without_lockstep_a_scan_holds_nothing():
    pacing = Pacing(DT, SCAN_PERIOD, lockstep=False, now_s=0.0)
    pacing.scan_out(1.0)
    assert pacing.hold(1.0, timeout_s=0.5) is Hold.NONE and pacing.answer() == (False, False)


def test_the_answer_to_a_scan_out_at_a_reset_is_discarded_once():
    pacing = Pacing(DT, SCAN_PERIOD, lockstep=True, now_s=0.0)
    pacing.reset()
    assert pacing.answer() == (False, False)  # no scan was out: nothing to discard
    pacing.scan_out(1.0)
    pacing.reset()
    assert pacing.answer() == (True, True)
    pacing.scan_out(2.0)
    assert pacing.answer() == (True, False)
