"""PygameWheel and WheelReader against virtual SDL joysticks (no hardware, no display)."""

from __future__ import annotations

import logging
import math
import time

import pytest

from app.inputs.profiles import DEVICES_DIR, load_profiles
from app.inputs.wheel import PygameWheel, WheelReader, list_devices
from controllers.human import RELEASED, HumanInput

STEER, CLUTCH, THROTTLE, BRAKE = 0, 1, 2, 3  # the G29 profile's axes
PROFILES = load_profiles(DEVICES_DIR)
G29 = PROFILES["logitech_g29"]  # dead zone 0.01, pedal dead zone 0.02, pedals +1 up / -1 down


def g29_at_rest(joystick) -> None:
    """Put a virtual G29 where a real one rests: wheel centred, all three pedals up (+1)."""
    joystick.set_axis(STEER, 0)
    for axis in (CLUTCH, THROTTLE, BRAKE):
        joystick.set_axis(axis, 32767)


def close(inputs: HumanInput, steering: float, throttle: float, brake: float) -> bool:
    got = (inputs.steering, inputs.throttle, inputs.brake)
    return all(
        math.isclose(a, b, abs_tol=1e-9) for a, b in zip(got, (steering, throttle, brake), strict=True)
    )


def test_display_driver_is_dummy():
    import os

    assert os.environ["SDL_VIDEODRIVER"] == "dummy"


def raw(sdl_value: int) -> float:
    """pygame's reading of an SDL axis value, with the top (32767) taken as 1.0 by the wheel."""
    return 1.0 if sdl_value == 32767 else sdl_value / 32768


# Hand-worked values: pygame reads an SDL value v as v / 32768, except 32767 that the wheel takes as
# 1.0 (SDL's Sint16 tops out one short of 32768); steering s = -raw (left is -1),
# then (|s| - 0.01) / 0.99 outside the 0.01 dead zone; a pedal travels (raw - 1) / (-1 - 1), then
# (f - 0.02) / 0.98 outside the 0.02 pedal dead zone.
@pytest.mark.parametrize(
    ("sdl_values", "expected"),
    [
        ({}, (0.0, 0.0, 0.0)),  # at rest: pedals at 32767, read as raw 1.0
        ({STEER: -32768}, (1.0, 0.0, 0.0)),  # full left lock
        ({STEER: 32767}, (-1.0, 0.0, 0.0)),  # full right lock
        ({STEER: -16384}, ((0.5 - 0.01) / 0.99, 0.0, 0.0)),  # half left
        ({STEER: -300}, (0.0, 0.0, 0.0)),  # raw -0.00916: inside the dead zone
        ({STEER: 8192}, (-((0.25 - 0.01) / 0.99), 0.0, 0.0)),  # quarter right
        ({THROTTLE: 0}, (0.0, (0.5 - 0.02) / 0.98, 0.0)),  # 50 % throttle
        ({THROTTLE: -32768}, (0.0, 1.0, 0.0)),  # full throttle
        ({BRAKE: -32768}, (0.0, 0.0, 1.0)),  # full brake
        ({CLUTCH: -32768}, (0.0, 0.0, 0.0)),  # the clutch moves nothing
        ({STEER: -32768, THROTTLE: -16384, BRAKE: 16384}, (1.0, (0.75 - 0.02) / 0.98, (0.25 - 0.02) / 0.98)),
    ],
)
def test_poll_normalises_virtual_g29(virtual_g29, sdl_values: dict[int, int], expected: tuple):
    g29_at_rest(virtual_g29)
    with PygameWheel(G29) as wheel:
        assert wheel.poll() == RELEASED
        for axis, value in sdl_values.items():
            virtual_g29.set_axis(axis, value)
        inputs = wheel.poll()
        assert close(inputs, *expected), inputs
        assert wheel.raw_axes == tuple(
            raw(sdl_values.get(axis, 0 if axis == STEER else 32767)) for axis in range(4)
        )


def test_profile_picked_by_the_device_name(virtual_g29):
    g29_at_rest(virtual_g29)
    with PygameWheel(PROFILES) as wheel:
        assert wheel.name == "Logitech G29 Driving Force Racing Wheel"
        assert wheel.profile is G29
        virtual_g29.set_axis(BRAKE, -32768)
        assert wheel.poll().brake == 1.0


def test_fresh_device_with_pedals_at_zero_counts_as_released(virtual_g29):
    # A fresh virtual joystick reads 0 on every axis, as some drivers do until a pedal first moves;
    # 0 would otherwise be half throttle and half brake on a G29.
    with PygameWheel(G29) as wheel:
        assert wheel.poll() == RELEASED
        virtual_g29.set_axis(THROTTLE, 32767)
        wheel.poll()
        virtual_g29.set_axis(THROTTLE, 0)  # now a real mid-travel reading
        assert wheel.poll().throttle == pytest.approx((0.5 - 0.02) / 0.98)
        assert wheel.poll().brake == 0.0  # the brake has still never moved


def test_last_event_time_moves_only_on_change(virtual_g29):
    g29_at_rest(virtual_g29)
    with PygameWheel(G29) as wheel:
        wheel.poll()
        first = wheel.last_event_s
        time.sleep(0.01)
        wheel.poll()
        assert wheel.last_event_s == first
        assert wheel.last_poll_s > first
        virtual_g29.set_axis(STEER, -1000)
        before = time.monotonic()
        wheel.poll()
        assert before <= wheel.last_event_s <= time.monotonic()
        changed = wheel.last_event_s
        time.sleep(0.01)
        virtual_g29.set_button(3, True)
        wheel.poll()
        assert wheel.last_event_s > changed  # a button counts as activity too


def test_unplug_releases_and_replug_reconnects(attach):
    first = attach()
    g29_at_rest(first)
    with PygameWheel(G29) as wheel:
        first.set_axis(THROTTLE, -32768)
        assert wheel.poll().throttle == 1.0 and wheel.connected
        first.detach()
        assert wheel.poll() == RELEASED
        assert not wheel.connected
        second = attach()
        g29_at_rest(second)
        second.set_axis(BRAKE, -32768)
        assert wheel.poll().brake == 1.0
        assert wheel.connected


def test_list_devices_describes_the_virtual_wheel(virtual_g29):
    devices = list_devices()
    assert len(devices) == 1
    device = devices[0]
    assert device["index"] == 0 and device["name"] == "Logitech G29 Driving Force Racing Wheel"
    assert (device["axes"], device["buttons"], device["hats"]) == (4, 25, 1)
    assert isinstance(device["guid"], str) and len(device["guid"]) == 32


def test_no_joystick_is_a_clear_error(sdl):
    assert list_devices() == []
    with pytest.raises(RuntimeError, match="no joystick found"):
        PygameWheel(G29)


def test_index_out_of_range_is_a_clear_error(virtual_g29):
    with pytest.raises(RuntimeError, match=r"joystick index 3 is out of range: 1 joystick\(s\) present"):
        PygameWheel(G29, device_index=3)


def test_name_that_matches_nothing_is_a_clear_error(virtual_g29):
    with pytest.raises(RuntimeError, match="no joystick name contains 'T300'"):
        PygameWheel(G29, name_contains="T300")


def test_device_without_a_profile_is_a_clear_error(attach):
    attach(name="Thrustmaster T300RS Racing wheel")
    with pytest.raises(RuntimeError, match="no joystick matches a device profile"):
        PygameWheel(PROFILES)


def test_too_few_axes_for_the_profile_is_a_clear_error(attach):
    attach(naxes=3)
    with pytest.raises(RuntimeError, match="has 3 axes but profile 'logitech_g29' reads axis 3"):
        PygameWheel(G29)


def test_explicit_profile_and_name_selection(attach, caplog):
    attach(name="Generic USB Wheel", naxes=4)
    pad = attach(name="Microsoft X-Box 360 pad", naxes=6)
    with PygameWheel(PROFILES, name_contains="x-box") as wheel:
        assert wheel.profile.name == "generic_gamepad"
        pad.set_axis(2, -32768)  # left trigger released
        pad.set_axis(5, 32767)  # right trigger fully pulled
        pad.set_axis(0, -32768)  # stick full left
        assert close(wheel.poll(), 1.0, 1.0, 0.0)
    with caplog.at_level(logging.WARNING), PygameWheel(G29, device_index=0) as wheel:
        assert wheel.name == "Generic USB Wheel"


def test_closed_wheel_refuses_to_poll(virtual_g29):
    wheel = PygameWheel(G29)
    wheel.close()
    wheel.close()
    with pytest.raises(RuntimeError, match="closed"):
        wheel.poll()


def wait_for(condition, timeout_s: float = 2.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.005)
    return False


def test_reader_keeps_the_latest_sample(virtual_g29):
    g29_at_rest(virtual_g29)
    with PygameWheel(G29) as wheel:
        reader = WheelReader(wheel)
        assert reader.latest().inputs == RELEASED and reader.latest().polled_s == -math.inf
        with reader:
            assert reader.running
            assert wait_for(lambda: reader.polls >= 2)
            virtual_g29.set_axis(STEER, -32768)
            virtual_g29.set_axis(THROTTLE, -32768)
            assert wait_for(lambda: reader.latest().inputs == HumanInput(1.0, 1.0, 0.0))
            sample = reader.latest()
            assert sample.connected and sample.last_event_s <= sample.polled_s <= time.monotonic()
        assert not reader.running


class FlakyWheel:
    """A stand-in wheel whose polls fail while ``broken`` is set."""

    def __init__(self) -> None:
        self.broken = False
        self.last_event_s = 12.5
        self.calls = 0

    def poll(self) -> HumanInput:
        self.calls += 1
        if self.broken:
            raise OSError("device went away")
        return HumanInput(0.5, 0.25, 0.0)


def test_reader_survives_failing_polls(caplog):
    wheel = FlakyWheel()
    with caplog.at_level(logging.ERROR, logger="app.inputs.wheel"), WheelReader(wheel, rate_hz=200) as reader:
        assert wait_for(lambda: reader.latest().inputs == HumanInput(0.5, 0.25, 0.0))
        assert reader.latest().last_event_s == 12.5
        wheel.broken = True
        assert wait_for(lambda: reader.latest().inputs == RELEASED and not reader.latest().connected)
        calls = wheel.calls
        assert wait_for(lambda: wheel.calls > calls + 3)  # still polling
        wheel.broken = False
        assert wait_for(lambda: reader.latest().connected)
    assert len([r for r in caplog.records if "wheel poll failed" in r.getMessage()]) == 1


def test_reader_polls_near_its_rate():
    wheel = FlakyWheel()
    with WheelReader(wheel, rate_hz=60) as reader:
        time.sleep(0.5)
    assert 20 <= reader.polls <= 35  # 30 expected in 0.5 s at 60 Hz


def test_reader_rejects_a_bad_rate():
    with pytest.raises(ValueError, match="rate_hz"):
        WheelReader(FlakyWheel(), rate_hz=0)
