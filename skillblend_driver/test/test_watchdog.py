"""Command watchdog on a controlled clock."""
import pytest

from skillblend_driver.watchdog import CommandWatchdog


class Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def test_expires_once_after_timeout():
    clock = Clock()
    dog = CommandWatchdog(0.05, clock=clock)
    assert not dog.expired()  # never kicked: nothing to stop
    dog.kick()
    clock.now = 0.049
    assert not dog.expired()
    dog.kick()
    clock.now = 0.049 + 0.051
    assert dog.expired()
    assert not dog.expired() and not dog.armed


def test_bad_timeout():
    with pytest.raises(ValueError, match='> 0'):
        CommandWatchdog(0.0)
