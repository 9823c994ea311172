"""Virtual SDL joysticks for the wheel tests, made through ctypes on pygame's own bundled SDL2.

pygame's wheels carry their own libSDL2 (in ``pygame.libs/`` on Linux); loading that very file with
ctypes shares SDL's state with pygame, so a joystick attached here is one pygame sees.
"""

from __future__ import annotations

import ctypes
import glob
import os
from collections.abc import Iterator
from pathlib import Path

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import pygame  # noqa: E402
import pytest  # noqa: E402

SDL_JOYSTICK_TYPE_WHEEL = 2
SDL_VIRTUAL_JOYSTICK_DESC_VERSION = 1
G29_NAME = "Logitech G29 Driving Force Racing Wheel"


class VirtualJoystickDesc(ctypes.Structure):
    """SDL_VirtualJoystickDesc as of SDL 2.24-2.30 (version 1)."""

    _fields_ = [
        ("version", ctypes.c_uint16),
        ("type", ctypes.c_uint16),
        ("naxes", ctypes.c_uint16),
        ("nbuttons", ctypes.c_uint16),
        ("nhats", ctypes.c_uint16),
        ("vendor_id", ctypes.c_uint16),
        ("product_id", ctypes.c_uint16),
        ("padding", ctypes.c_uint16),
        ("button_mask", ctypes.c_uint32),
        ("axis_mask", ctypes.c_uint32),
        ("name", ctypes.c_char_p),
        ("userdata", ctypes.c_void_p),
        ("Update", ctypes.c_void_p),
        ("SetPlayerIndex", ctypes.c_void_p),
        ("Rumble", ctypes.c_void_p),
        ("RumbleTriggers", ctypes.c_void_p),
        ("SetLED", ctypes.c_void_p),
        ("SendEffect", ctypes.c_void_p),
    ]


def bundled_sdl_path() -> Path | None:
    """pygame's own libSDL2 file, or None when pygame uses a system SDL."""
    package = Path(pygame.__file__).parent
    for pattern in ("../pygame.libs/libSDL2-2*.so*", "libSDL2-2*.so*", "../pygame.libs/libSDL2*.dylib"):
        found = sorted(glob.glob(str(package / pattern)))
        if found:
            return Path(found[0])
    return None


def load_sdl() -> ctypes.CDLL:
    path = bundled_sdl_path()
    if path is None:
        pytest.skip("pygame's bundled libSDL2 not found; virtual joysticks need it")
    sdl = ctypes.CDLL(str(path))
    if not hasattr(sdl, "SDL_JoystickAttachVirtualEx"):
        pytest.skip(f"{path.name} lacks SDL_JoystickAttachVirtualEx (SDL < 2.24)")
    sdl.SDL_GetError.restype = ctypes.c_char_p
    sdl.SDL_JoystickAttachVirtualEx.argtypes = [ctypes.POINTER(VirtualJoystickDesc)]
    sdl.SDL_JoystickAttachVirtualEx.restype = ctypes.c_int
    sdl.SDL_JoystickOpen.argtypes = [ctypes.c_int]
    sdl.SDL_JoystickOpen.restype = ctypes.c_void_p
    sdl.SDL_JoystickClose.argtypes = [ctypes.c_void_p]
    sdl.SDL_JoystickInstanceID.argtypes = [ctypes.c_void_p]
    sdl.SDL_JoystickInstanceID.restype = ctypes.c_int32
    sdl.SDL_JoystickGetDeviceInstanceID.argtypes = [ctypes.c_int]
    sdl.SDL_JoystickGetDeviceInstanceID.restype = ctypes.c_int32
    sdl.SDL_JoystickSetVirtualAxis.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_int16]
    sdl.SDL_JoystickSetVirtualButton.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_uint8]
    sdl.SDL_JoystickDetachVirtual.argtypes = [ctypes.c_int]
    return sdl


class VirtualJoystick:
    """A joystick that exists only inside SDL; axes are driven with SDL Sint16 values."""

    def __init__(self, sdl: ctypes.CDLL, *, name: str, naxes: int, nbuttons: int = 0, nhats: int = 0) -> None:
        self.sdl = sdl
        self.name = name
        self._name_bytes = name.encode()
        desc = VirtualJoystickDesc(
            version=SDL_VIRTUAL_JOYSTICK_DESC_VERSION,
            type=SDL_JOYSTICK_TYPE_WHEEL,
            naxes=naxes,
            nbuttons=nbuttons,
            nhats=nhats,
            vendor_id=0x046D,
            product_id=0xC24F,
            name=self._name_bytes,
        )
        index = sdl.SDL_JoystickAttachVirtualEx(ctypes.byref(desc))
        if index < 0:
            raise RuntimeError(f"SDL_JoystickAttachVirtualEx failed: {sdl.SDL_GetError()!r}")
        self.pointer = sdl.SDL_JoystickOpen(index)
        if not self.pointer:
            raise RuntimeError(f"SDL_JoystickOpen failed: {sdl.SDL_GetError()!r}")
        self.instance_id = sdl.SDL_JoystickInstanceID(self.pointer)
        self.attached = True

    def set_axis(self, axis: int, value: int) -> None:
        """Set ``axis`` to the SDL value ``value`` in -32768..32767; pygame reads value / 32768."""
        if self.sdl.SDL_JoystickSetVirtualAxis(self.pointer, axis, value) != 0:
            raise RuntimeError(f"SDL_JoystickSetVirtualAxis failed: {self.sdl.SDL_GetError()!r}")

    def set_button(self, button: int, pressed: bool) -> None:
        self.sdl.SDL_JoystickSetVirtualButton(self.pointer, button, int(pressed))

    def device_index(self) -> int:
        for index in range(self.sdl.SDL_NumJoysticks()):
            if self.sdl.SDL_JoystickGetDeviceInstanceID(index) == self.instance_id:
                return index
        raise LookupError(f"virtual joystick {self.name!r} is not attached")

    def detach(self) -> None:
        """Unplug the joystick (SDL then posts a device-removed event)."""
        if self.attached:
            index = self.device_index()
            self.sdl.SDL_JoystickClose(self.pointer)
            self.sdl.SDL_JoystickDetachVirtual(index)
            self.attached = False


@pytest.fixture(scope="session")
def sdl() -> ctypes.CDLL:
    """pygame's bundled SDL2 loaded through ctypes, with pygame's display and joystick modules up."""
    library = load_sdl()
    pygame.display.init()
    pygame.joystick.init()
    return library


@pytest.fixture
def attach(sdl: ctypes.CDLL) -> Iterator:
    """Attach virtual joysticks for one test: ``attach(name=..., naxes=...)``; all detached afterwards."""
    made: list[VirtualJoystick] = []

    def make(*, name: str = G29_NAME, naxes: int = 4, nbuttons: int = 25, nhats: int = 1) -> VirtualJoystick:
        joystick = VirtualJoystick(sdl, name=name, naxes=naxes, nbuttons=nbuttons, nhats=nhats)
        made.append(joystick)
        return joystick

    yield make
    for joystick in made:
        joystick.detach()
    pygame.event.clear()


@pytest.fixture
def virtual_g29(attach) -> VirtualJoystick:
    """A virtual joystick named like a G29 under Linux: 4 axes, 25 buttons, 1 hat, all axes at 0."""
    return attach()
