"""The designer's latest-wins worker and playback, without viser."""

import threading
import time

from app.gui.playback import HIDDEN, Playback, ViewReport
from app.gui.worker import LatestWins
from conftest import wait_until


def test_only_the_latest_job_is_delivered():
    gate = threading.Event()
    ran, delivered, failed = [], [], []

    def work(job):
        ran.append(job)
        if job == 0:
            gate.wait(5)  # hold the first job while newer ones arrive
        return job * 10

    w = LatestWins(work, lambda j, r: delivered.append((j, r)), lambda j, e: failed.append((j, e)))
    w.submit(0)
    assert wait_until(lambda: ran == [0], 5)
    for j in range(1, 6):
        w.submit(j)  # each replaces the last one waiting
    gate.set()
    assert wait_until(lambda: w.idle() and delivered, 5)
    assert ran == [0, 5]  # 1..4 never ran
    assert delivered == [(5, 50)]  # 0's result was stale: 5 was waiting when it finished
    assert not failed
    w.close(timeout=2)


def test_a_failing_job_does_not_kill_the_worker():
    out, errs = [], []

    def work(job):
        if job == "bad":
            raise ValueError("boom")
        return job

    w = LatestWins(work, lambda j, r: out.append(r), lambda j, e: errs.append(str(e)))
    w.submit("bad")
    assert wait_until(lambda: errs == ["boom"], 5)
    w.submit("good")
    assert wait_until(lambda: out == ["good"], 5)
    w.close(timeout=2)


def test_a_result_that_fails_to_draw_does_not_kill_the_worker():
    out, errs = [], []

    def deliver(job, result):
        if job == "undrawable":
            raise ValueError("cannot draw")
        out.append(result)

    w = LatestWins(lambda job: job, deliver, lambda j, e: errs.append(str(e)))
    w.submit("undrawable")
    assert wait_until(lambda: errs == ["cannot draw"], 5)
    w.submit("good")
    assert wait_until(lambda: out == ["good"], 5)
    w.close(timeout=2)


def test_playback_advances_loops_and_stops_when_the_view_is_gone():
    state = {"t": 0.0, "sets": 0}

    def set_time(t):
        state["sets"] += 1
        if state["sets"] > 20:
            raise RuntimeError("tab closed")
        state["t"] = t

    p = Playback(playing=lambda: True, speed=lambda: 10.0, end=lambda: 1.0, get_time=lambda: state["t"], set_time=set_time, period=0.01)
    assert wait_until(lambda: not p.running, 5)  # it stopped on the error instead of spinning
    assert 0.0 <= state["t"] < 1.0 and state["sets"] == 21
    q = Playback(playing=lambda: False, speed=lambda: 1.0, end=lambda: 1.0, get_time=lambda: 0.0, set_time=set_time, period=0.01)
    time.sleep(0.05)
    q.stop()
    assert wait_until(lambda: not q.running, 2)


def test_playback_keeps_the_pace_the_tab_reports_and_pauses_while_it_is_hidden():
    view = ViewReport()
    state = {"t": 0.0}

    def set_time(t):
        state["t"] = t

    p = Playback(playing=lambda: True, speed=lambda: 1.0, end=lambda: 100.0, get_time=lambda: state["t"], set_time=set_time,
                 period=0.01, view=view)  # fmt: skip
    time.sleep(0.5)
    unreported = p.sent
    assert unreported >= 20  # its own pace (10 ms) before the tab says anything
    view.report(4.0)  # the tab draws 4 frames a second: a pose every 0.25 s
    time.sleep(0.3)
    before = p.sent
    time.sleep(1.0)
    assert 2 <= p.sent - before <= 5
    view.report(HIDDEN)
    time.sleep(0.3)
    paused_at, t_paused = p.sent, state["t"]
    time.sleep(0.6)
    assert p.sent == paused_at and state["t"] == t_paused  # nothing sent, time stands still
    view.report(50.0)
    assert wait_until(lambda: p.sent > paused_at, 2)
    assert state["t"] - t_paused < 0.2  # resumes where it stood, without a jump for the hidden time
    p.stop(timeout=2)


def test_playback_keeps_at_most_two_poses_in_flight_to_a_tab_that_acknowledges_them(monkeypatch):
    """A tab that acknowledges its poses has at most ``IN_FLIGHT`` (2) sent and not yet applied: the
    next goes once it applied one (or after ``ACK_TIMEOUT``), so a tab busy with a large new scene
    is not sent poses to pile up."""
    import app.gui.playback as pb

    view = ViewReport()
    state = {"t": 0.0}

    def set_time(t):  # what the session does: the pose, and the token the tab sends back once applied
        state["t"] = t
        view.expect()

    p = Playback(playing=lambda: True, speed=lambda: 1.0, end=lambda: 100.0, get_time=lambda: state["t"], set_time=set_time,
                 period=0.01, view=view)  # fmt: skip
    assert wait_until(lambda: p.sent >= 10, 2)  # (a tab that never acknowledges keeps the pace alone)
    view.acked(view.token - 5)  # an old pose's acknowledgement: the tab has the script, five poses are not yet in
    time.sleep(0.1)
    held = p.sent
    time.sleep(0.4)
    assert p.sent == held  # nothing more until the tab takes them in
    view.acked(view.token - 1)  # all but the last: one more may go
    assert wait_until(lambda: p.sent == held + 1, 2)
    time.sleep(0.2)
    assert p.sent == held + 1 and view.token - view.last_acked == 2
    for _ in range(3):
        sent = p.sent
        view.acked(view.token)  # all in: two may go
        assert wait_until(lambda sent=sent: p.sent == sent + 2, 2)
        time.sleep(0.1)
        assert p.sent == sent + 2
    monkeypatch.setattr(pb, "ACK_TIMEOUT", 0.2)  # lost acknowledgements: one pose more after each timeout
    sent = p.sent
    assert wait_until(lambda: p.sent > sent, 2)
    time.sleep(0.1)
    assert p.sent == sent + 1
    p.stop(timeout=2)
