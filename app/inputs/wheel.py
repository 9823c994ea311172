"""A steering wheel and pedals (or a gamepad) on the server host, read through pygame's joystick API.

The server runs headless: importing this module sets ``SDL_VIDEODRIVER`` and ``SDL_AUDIODRIVER`` to
``dummy`` unless they are already set. pygame only pumps events (which is when SDL refreshes the
joystick axes) once its display module is initialised, so :class:`PygameWheel` initialises the display
(no window is opened) and the joystick module, nothing else.

Readings are normalised through a :class:`~app.inputs.profiles.DeviceProfile`: steering in [-1, 1]
with +1 a full left turn (towards +y), throttle and brake in [0, 1]. Times are ``time.monotonic()``
seconds. :class:`WheelReader` polls a wheel at 60 Hz on a background thread so that the session loop
only has to take the latest sample each tick.

All pygame calls made here hold one module lock, so a wheel may be polled from any one thread; SDL
advises pumping events on the thread that initialised video, which does not matter for the dummy driver.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Protocol

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS", "1")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import pygame  # noqa: E402

from app.inputs.profiles import DeviceProfile, pick_profile  # noqa: E402
from controllers.human import RELEASED, HumanInput  # noqa: E402

logger = logging.getLogger(__name__)

POLL_RATE_HZ = 60.0
"""How often a :class:`WheelReader` polls its wheel [Hz]."""

_LOCK = threading.RLock()
_JOYSTICK_EVENTS = (
    pygame.JOYAXISMOTION,
    pygame.JOYBALLMOTION,
    pygame.JOYHATMOTION,
    pygame.JOYBUTTONDOWN,
    pygame.JOYBUTTONUP,
    pygame.JOYDEVICEADDED,
    pygame.JOYDEVICEREMOVED,
)
_held: dict[int, int] = {}
"""How many open wheels hold each SDL joystick instance id (pygame shares one object per device)."""
_removed: set[int] = set()
"""SDL instance ids whose device has gone; SDL never reuses an instance id."""
_added = 0
"""How many device-added events any wheel has seen, so others know when to look for their device."""


def _init_pygame() -> None:
    """Initialise pygame's display (for the event pump; no window) and joystick modules, once."""
    with _LOCK:
        if not pygame.display.get_init():
            try:
                pygame.display.init()
            except pygame.error as error:
                driver = os.environ.get("SDL_VIDEODRIVER")
                raise RuntimeError(
                    f"pygame cannot start its event pump with SDL_VIDEODRIVER={driver!r}: {error}; "
                    "set SDL_VIDEODRIVER=dummy on a headless host"
                ) from None
        if not pygame.joystick.get_init():
            pygame.joystick.init()


def _pump() -> list[pygame.event.Event]:
    """Pump SDL's events and take the joystick ones (other events stay queued for their owners)."""
    global _added
    events = pygame.event.get(eventtype=_JOYSTICK_EVENTS)
    for event in events:
        if event.type == pygame.JOYDEVICEREMOVED:
            _removed.add(event.instance_id)
        elif event.type == pygame.JOYDEVICEADDED:
            _added += 1
    return events


def _release(joystick: pygame.joystick.JoystickType) -> None:
    """Close ``joystick`` unless an open wheel holds it."""
    with contextlib.suppress(pygame.error):
        if _held.get(joystick.get_instance_id(), 0) == 0:
            joystick.quit()


_TOP = 32767 / 32768
"""pygame's highest axis reading: SDL's Sint16 axes reach -32768 but only +32767 [-]."""


def _full_scale(raw: float) -> float:
    """A pygame axis reading with its top (32767 / 32768) taken as 1.0, so both ends are reachable [-]."""
    return 1.0 if raw >= _TOP else raw


def _describe(index: int, joystick: pygame.joystick.JoystickType) -> dict:
    return {
        "index": index,
        "name": joystick.get_name(),
        "axes": joystick.get_numaxes(),
        "buttons": joystick.get_numbuttons(),
        "hats": joystick.get_numhats(),
        "guid": joystick.get_guid(),
    }


def list_devices() -> list[dict]:
    """The joysticks SDL sees now: index, name, axes, buttons, hats (counts) and SDL guid of each."""
    _init_pygame()
    with _LOCK:
        _pump()
        devices = []
        for index in range(pygame.joystick.get_count()):
            try:
                joystick = pygame.joystick.Joystick(index)
            except pygame.error as error:
                logger.warning("joystick %d cannot be opened: %s", index, error)
                continue
            devices.append(_describe(index, joystick))
            _release(joystick)
        return devices


def _summary(devices: list[dict]) -> str:
    if not devices:
        return "none"
    return "; ".join(f"{d['index']}: {d['name']!r} ({d['axes']} axes)" for d in devices)


_NO_DEVICE_HINT = (
    "plug the wheel in, check that this user may read /dev/input/event* (usually the 'input' group), "
    "and run app.inputs.wheel.list_devices() to see what SDL finds"
)


class PygameWheel:
    """One joystick device read through pygame and normalised by a device profile.

    ``profile_or_profiles`` is either the profile to use or profiles by name, from which the one
    matching the device's SDL name is picked. The device is the one at SDL ``device_index``, else the
    first whose name contains ``name_contains`` (any case), else the first that a profile matches
    (with a single profile and no match, device 0). RuntimeError when there is no such device or its
    axes do not fit the profile.
    """

    def __init__(
        self,
        profile_or_profiles: DeviceProfile | Mapping[str, DeviceProfile],
        *,
        device_index: int | None = None,
        name_contains: str | None = None,
    ) -> None:
        if device_index is not None and name_contains is not None:
            raise ValueError("give device_index or name_contains, not both")
        _init_pygame()
        with _LOCK:
            _pump()
            devices = list_devices()
            if not devices:
                raise RuntimeError(f"no joystick found: {_NO_DEVICE_HINT}")
            index = self._choose(devices, profile_or_profiles, device_index, name_contains)
            try:
                joystick = pygame.joystick.Joystick(index)
            except pygame.error as error:
                raise RuntimeError(f"joystick {index} cannot be opened: {error}") from None
            name = joystick.get_name()
            numaxes = joystick.get_numaxes()
            try:
                profile = self._resolve(name, profile_or_profiles)
                if numaxes < profile.axes_needed:
                    raise RuntimeError(
                        f"joystick {index} {name!r} has {numaxes} axes but profile {profile.name!r} reads "
                        f"axis {profile.axes_needed - 1}; pick another device or profile"
                    )
            except RuntimeError:
                _release(joystick)
                raise
            self._profile = profile
            self._name = name
            self._guid = joystick.get_guid()
            self._closed = False
            self._adopt(joystick)
            now = time.monotonic()
            self._last_event_s = now
            self._last_poll_s = now
            self._inputs = RELEASED
            logger.info("wheel %d %r opened with profile %r", index, name, profile.name)

    @staticmethod
    def _choose(
        devices: list[dict],
        profiles: DeviceProfile | Mapping[str, DeviceProfile],
        device_index: int | None,
        name_contains: str | None,
    ) -> int:
        if device_index is not None:
            count = pygame.joystick.get_count()
            if not 0 <= device_index < count:
                raise RuntimeError(
                    f"joystick index {device_index} is out of range: {count} joystick(s) present "
                    f"({_summary(devices)})"
                )
            return device_index
        if name_contains is not None:
            for d in devices:
                if name_contains.lower() in d["name"].lower():
                    return d["index"]
            raise RuntimeError(f"no joystick name contains {name_contains!r}; present: {_summary(devices)}")
        if isinstance(profiles, DeviceProfile):
            for d in devices:
                if profiles.matches(d["name"]):
                    return d["index"]
            logger.warning(
                "no joystick name matches profile %r %s; using joystick 0 %r",
                profiles.name,
                list(profiles.match),
                devices[0]["name"],
            )
            return devices[0]["index"]
        for d in devices:
            if pick_profile(d["name"], profiles) is not None:
                return d["index"]
        raise RuntimeError(
            f"no joystick matches a device profile ({', '.join(profiles) or 'none loaded'}); present: "
            f"{_summary(devices)}; pass device_index and a profile, or add a profile under app/inputs/devices/"
        )

    @staticmethod
    def _resolve(name: str, profiles: DeviceProfile | Mapping[str, DeviceProfile]) -> DeviceProfile:
        if isinstance(profiles, DeviceProfile):
            return profiles
        profile = pick_profile(name, profiles)
        if profile is None:
            raise RuntimeError(
                f"joystick {name!r} matches no device profile ({', '.join(profiles) or 'none loaded'}); "
                "pass the profile explicitly or add one under app/inputs/devices/"
            )
        return profile

    def _adopt(self, joystick: pygame.joystick.JoystickType) -> None:
        self._joystick: pygame.joystick.JoystickType | None = joystick
        self._instance_id = joystick.get_instance_id()
        _held[self._instance_id] = _held.get(self._instance_id, 0) + 1
        self._numaxes = joystick.get_numaxes()
        self._raw_axes: tuple[float, ...] = ()
        self._buttons: tuple[int, ...] = ()
        self._hats: tuple[tuple[int, int], ...] = ()
        self._live_axes: set[int] = set()
        self._added_seen = _added

    def _drop(self) -> None:
        """Forget the device (it has gone, or closes); poll() then reports released inputs."""
        joystick, self._joystick = self._joystick, None
        if joystick is None:
            return
        count = _held.get(self._instance_id, 0) - 1
        if count > 0:
            _held[self._instance_id] = count
            return
        _held.pop(self._instance_id, None)
        with contextlib.suppress(pygame.error):
            joystick.quit()

    def _reconnect(self) -> None:
        """Reopen the device if one of the same name and guid, held by no other wheel, is plugged in."""
        if self._added_seen == _added:
            return
        self._added_seen = _added
        for index in range(pygame.joystick.get_count()):
            try:
                joystick = pygame.joystick.Joystick(index)
            except pygame.error:
                continue
            if (
                joystick.get_instance_id() not in _removed
                and _held.get(joystick.get_instance_id(), 0) == 0
                and joystick.get_name() == self._name
                and joystick.get_guid() == self._guid
                and joystick.get_numaxes() >= self._profile.axes_needed
            ):
                self._adopt(joystick)
                self._last_event_s = time.monotonic()
                logger.info("wheel %r is back as joystick %d", self._name, index)
                return
            _release(joystick)

    @property
    def name(self) -> str:
        """The device's SDL joystick name."""
        return self._name

    @property
    def profile(self) -> DeviceProfile:
        """The profile that normalises this device's readings."""
        return self._profile

    @property
    def connected(self) -> bool:
        """Whether the device was present at the last poll."""
        return self._joystick is not None

    @property
    def last_event_s(self) -> float:
        """``time.monotonic()`` of the last axis, button or hat change seen (or of opening) [s].

        A wheel held still and pedals held steady send nothing, so a long gap means "no change", not
        necessarily "no driver"; :attr:`connected` and :attr:`last_poll_s` say whether the device is there.
        """
        return self._last_event_s

    @property
    def last_poll_s(self) -> float:
        """``time.monotonic()`` of the last poll that read the device [s]."""
        return self._last_poll_s

    @property
    def raw_axes(self) -> tuple[float, ...]:
        """Every axis reading at the last poll, in [-1, 1], before the profile [-] (for calibration).

        pygame reads SDL's Sint16 as value / 32768, so its top is 32767 / 32768; that is taken as 1.0.
        """
        return self._raw_axes

    @property
    def buttons(self) -> tuple[int, ...]:
        """Every button at the last poll (1 pressed, 0 not) [-]."""
        return self._buttons

    @property
    def inputs(self) -> HumanInput:
        """The normalised inputs of the last poll."""
        return self._inputs

    def poll(self) -> HumanInput:
        """Pump events, read the axes and return them normalised (released when the device is gone).

        Steering in [-1, 1] (+ left), throttle and brake in [0, 1]. A pedal axis that has read exactly
        0 ever since the device opened counts as released: some drivers report 0 until a pedal first moves.
        """
        with _LOCK:
            if self._closed:
                raise RuntimeError(f"wheel {self._name!r} is closed")
            changed = False
            for event in _pump():
                if event.type in (pygame.JOYDEVICEADDED, pygame.JOYDEVICEREMOVED):
                    continue
                if getattr(event, "instance_id", None) == self._instance_id:
                    changed = True
            if self._joystick is not None and self._instance_id in _removed:
                logger.warning("wheel %r was unplugged; inputs count as released", self._name)
                self._drop()
            if self._joystick is None:
                self._reconnect()
            if self._joystick is None:
                self._inputs = RELEASED
                return RELEASED
            try:
                j = self._joystick
                axes = tuple(_full_scale(j.get_axis(i)) for i in range(self._numaxes))
                buttons = tuple(j.get_button(i) for i in range(j.get_numbuttons()))
                hats = tuple(j.get_hat(i) for i in range(j.get_numhats()))
            except pygame.error as error:
                logger.warning("wheel %r cannot be read (%s); inputs count as released", self._name, error)
                self._drop()
                self._inputs = RELEASED
                return RELEASED
            now = time.monotonic()
            if changed or axes != self._raw_axes or buttons != self._buttons or hats != self._hats:
                self._last_event_s = now
            self._raw_axes, self._buttons, self._hats = axes, buttons, hats
            self._last_poll_s = now
            self._live_axes.update(i for i, value in enumerate(axes) if value != 0.0)
            self._inputs = self._profile.normalise(self._guard_pedals(axes))
            return self._inputs

    def _guard_pedals(self, axes: tuple[float, ...]) -> list[float]:
        p = self._profile
        guarded = list(axes)
        for axis, rest in ((p.throttle_axis, p.throttle_rest), (p.brake_axis, p.brake_rest)):
            if axis not in self._live_axes and rest != 0.0:
                guarded[axis] = rest
        return guarded

    def close(self) -> None:
        """Release the device; poll() afterwards is an error. Closing twice is harmless."""
        with _LOCK:
            if not self._closed:
                self._drop()
                self._closed = True
                logger.info("wheel %r closed", self._name)

    def __enter__(self) -> PygameWheel:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"PygameWheel({self._name!r}, profile={self._profile.name!r}, connected={self.connected})"


class PolledWheel(Protocol):
    """What :class:`WheelReader` needs of a wheel: :class:`PygameWheel`, or a stand-in in tests."""

    @property
    def last_event_s(self) -> float: ...

    def poll(self) -> HumanInput: ...


@dataclass(frozen=True)
class WheelSample:
    """The latest reading a :class:`WheelReader` holds."""

    inputs: HumanInput
    """Normalised inputs: steering [-1, 1] (+ left), throttle and brake [0, 1]."""
    last_event_s: float
    """``time.monotonic()`` of the wheel's last change [s]; -inf before the first poll."""
    polled_s: float
    """``time.monotonic()`` of the poll that produced this sample [s]; -inf before the first poll."""
    connected: bool
    """Whether the device was present and readable at that poll."""


_NO_SAMPLE = WheelSample(RELEASED, -math.inf, -math.inf, False)


class WheelReader:
    """Polls a wheel at ``rate_hz`` [Hz] on a daemon thread and keeps the latest :class:`WheelSample`.

    A poll that raises is logged (once per run of failures) and recorded as released inputs with
    ``connected`` False; polling goes on. Once started, the reader should be the only caller of poll().
    """

    def __init__(self, wheel: PolledWheel, *, rate_hz: float = POLL_RATE_HZ) -> None:
        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be positive, got {rate_hz}")
        self.wheel = wheel
        self.rate_hz = rate_hz
        self.polls = 0
        """How many polls the thread has made [-]."""
        self.on_poll: Callable[[WheelSample, PolledWheel, int], None] | None = None
        """Called on the polling thread after each poll with the sample, the wheel and the poll's
        number (e.g. to store the input stream); an exception in it is logged, polling goes on."""
        self._lock = threading.Lock()
        self._sample = _NO_SAMPLE
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def running(self) -> bool:
        """Whether the polling thread is alive."""
        return self._thread is not None and self._thread.is_alive()

    def latest(self) -> WheelSample:
        """The most recent sample (released, never polled, before the first poll)."""
        with self._lock:
            return self._sample

    def start(self) -> WheelReader:
        """Start polling (no effect if already running); returns self."""
        if self.running:
            return self
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="wheel-reader", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 1.0) -> None:
        """Stop polling and wait up to ``timeout_s`` [s] for the thread to end."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
            if self._thread.is_alive():
                logger.warning("wheel reader thread did not stop within %.2f s", timeout_s)
            self._thread = None

    def _run(self) -> None:
        period = 1.0 / self.rate_hz
        deadline = time.monotonic()
        failing = False
        while not self._stop.is_set():
            try:
                inputs = self.wheel.poll()
                sample = WheelSample(
                    inputs,
                    self.wheel.last_event_s,
                    time.monotonic(),
                    bool(getattr(self.wheel, "connected", True)),
                )
                if failing:
                    logger.info("wheel polls again")
                failing = False
            except Exception:
                if not failing:
                    logger.exception("wheel poll failed; inputs count as released until it recovers")
                failing = True
                sample = WheelSample(RELEASED, self.latest().last_event_s, time.monotonic(), False)
            with self._lock:
                self._sample = sample
            self.polls += 1
            if self.on_poll is not None:
                try:
                    self.on_poll(sample, self.wheel, self.polls)
                except Exception:
                    logger.exception("wheel: on_poll failed")
            deadline += period
            delay = deadline - time.monotonic()
            if delay < 0:
                deadline, delay = time.monotonic(), 0.0
            self._stop.wait(delay)

    def __enter__(self) -> WheelReader:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
