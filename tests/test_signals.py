"""morph.signals: the first stop signal is recorded, a second takes the previous action."""

from __future__ import annotations

import os
import signal
import threading

import pytest

from morph.signals import StopRequest, exit_code, was_stopped


@pytest.fixture
def recorded_sigterm():
    """A SIGTERM handler that records, standing for the previous disposition."""
    seen: list[int] = []
    old = signal.signal(signal.SIGTERM, lambda signum, frame: seen.append(signum))
    yield seen
    signal.signal(signal.SIGTERM, old)


def test_the_first_signal_is_recorded_and_the_second_reaches_the_previous_handler(
    recorded_sigterm: list[int], capfd: pytest.CaptureFixture[str]
) -> None:
    with StopRequest("morph.test", "stopping soon") as stop:
        assert not stop.requested
        os.kill(os.getpid(), signal.SIGTERM)
        assert stop.requested and stop.signum == signal.SIGTERM
        assert recorded_sigterm == []
        os.kill(os.getpid(), signal.SIGTERM)  # the previous handler again
        assert recorded_sigterm == [signal.SIGTERM] and stop.signum == signal.SIGTERM
    assert "morph.test: SIGTERM received: stopping soon" in capfd.readouterr().err


@pytest.fixture
def handled_sigint():
    """SIGINT handled by Python, as in a terminal (a background shell starts it ignored, and an
    ignored signal stays ignored inside the block)."""
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, old)


def test_a_disabled_request_installs_nothing(recorded_sigterm: list[int]) -> None:
    with StopRequest("morph.test", "x", enabled=False) as stop:
        os.kill(os.getpid(), signal.SIGTERM)
    assert recorded_sigterm == [signal.SIGTERM] and not stop.requested


@pytest.mark.usefixtures("handled_sigint")
def test_the_previous_handlers_come_back_after_the_block(recorded_sigterm: list[int]) -> None:
    before = signal.getsignal(signal.SIGINT)
    with StopRequest("morph.test", "x") as stop:
        assert signal.getsignal(signal.SIGINT) != before
    assert signal.getsignal(signal.SIGINT) == before
    os.kill(os.getpid(), signal.SIGTERM)
    assert recorded_sigterm == [signal.SIGTERM] and not stop.requested


def test_an_ignored_signal_stays_ignored() -> None:
    old = signal.signal(signal.SIGTERM, signal.SIG_IGN)  # as nohup does with SIGHUP
    try:
        with StopRequest("morph.test", "x") as stop:
            assert signal.getsignal(signal.SIGTERM) is signal.SIG_IGN
            os.kill(os.getpid(), signal.SIGTERM)
            assert not stop.requested
    finally:
        signal.signal(signal.SIGTERM, old)


def test_outside_the_main_thread_nothing_is_installed() -> None:
    before = signal.getsignal(signal.SIGTERM)
    seen = []

    def worker() -> None:
        with StopRequest("morph.test", "x") as stop:
            seen.append((stop.requested, signal.getsignal(signal.SIGTERM)))

    t = threading.Thread(target=worker)
    t.start()
    t.join()
    assert seen == [(False, before)]


def test_exit_codes() -> None:
    assert exit_code(signal.SIGTERM) == 143 and exit_code(signal.SIGINT) == 130
    assert was_stopped(143) and was_stopped(130) and was_stopped(-signal.SIGTERM)
    assert was_stopped(-signal.SIGINT) and was_stopped(128 + signal.SIGHUP)
    # an out-of-memory kill, a crash, success and "never started" are not stops
    assert not any(was_stopped(c) for c in (-signal.SIGKILL, 137, 1, 2, 0, None))
