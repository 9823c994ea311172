"""Device profiles: the shipped JSON files, the normalisation by hand, and the loader's errors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from app.inputs.profiles import DEVICES_DIR, DeviceProfile, load_profiles, pick_profile, profile_from_dict
from controllers.human import HumanInput

G29 = {
    "name": "g29_test",
    "match": ["G29"],
    "steering_axis": 0,
    "throttle_axis": 2,
    "brake_axis": 3,
    "clutch_axis": 1,
    "steering_left": -1.0,
    "steering_right": 1.0,
    "throttle_rest": 1.0,
    "throttle_pressed": -1.0,
    "brake_rest": 1.0,
    "brake_pressed": -1.0,
    "dead_zone": 0.1,
}


def profile(**changes) -> DeviceProfile:
    return profile_from_dict({**G29, **changes})


def approx(inputs: HumanInput, steering: float, throttle: float, brake: float) -> bool:
    got = (inputs.steering, inputs.throttle, inputs.brake)
    return all(
        math.isclose(a, b, abs_tol=1e-12) for a, b in zip(got, (steering, throttle, brake), strict=True)
    )


# ---------------------------------------------------------------- shipped profiles


def test_shipped_profiles_load():
    profiles = load_profiles(DEVICES_DIR)
    assert set(profiles) == {"logitech_g29", "logitech_g920", "generic_gamepad"}
    assert all(p.notes for p in profiles.values()), "every shipped profile says where its numbers come from"


def test_g29_profile_maps_axes_as_documented():
    g29 = load_profiles(DEVICES_DIR)["logitech_g29"]
    # Linux hid-logitech: ABS_X wheel, ABS_Y clutch, ABS_Z throttle, ABS_RZ brake -> SDL axes 0, 1, 2, 3.
    assert (g29.steering_axis, g29.clutch_axis, g29.throttle_axis, g29.brake_axis) == (0, 1, 2, 3)
    # Pedals read +1 released and -1 fully pressed; the wheel -1 at full left lock.
    assert (g29.throttle_rest, g29.throttle_pressed, g29.brake_rest, g29.brake_pressed) == (
        1.0,
        -1.0,
        1.0,
        -1.0,
    )
    assert (g29.steering_left, g29.steering_right) == (-1.0, 1.0)
    assert g29.matches("Logitech G29 Driving Force Racing Wheel")


def test_generic_gamepad_triggers_rest_low():
    pad = load_profiles(DEVICES_DIR)["generic_gamepad"]
    assert (pad.steering_axis, pad.throttle_axis, pad.brake_axis) == (0, 5, 2)
    released = [0.0, 0.0, -1.0, 0.0, 0.0, -1.0]
    assert pad.normalise(released) == HumanInput(0.0, 0.0, 0.0)
    full = [-1.0, 0.0, 1.0, 0.0, 0.0, 1.0]
    assert pad.normalise(full) == HumanInput(1.0, 1.0, 1.0)


def test_pick_profile_by_name():
    profiles = load_profiles(DEVICES_DIR)
    assert pick_profile("Logitech G29 Driving Force Racing Wheel", profiles).name == "logitech_g29"
    assert pick_profile("logitech g920 driving force racing wheel", profiles).name == "logitech_g920"
    assert pick_profile("Microsoft X-Box 360 pad", profiles).name == "generic_gamepad"
    assert (
        pick_profile("Logitech G920 Driving Force Racing Wheel for Xbox One", profiles).name
        == "logitech_g920"
    )
    assert pick_profile("Thrustmaster T300RS", profiles) is None


def test_pick_profile_prefers_the_longest_match():
    short = profile(name="short", match=["Wheel"])
    long = profile(name="long", match=["G29 Driving Force"])
    assert pick_profile("Logitech G29 Driving Force Racing Wheel", {"short": short, "long": long}) is long


# ---------------------------------------------------------------- normalisation by hand


def test_normalise_steering_and_pedals_by_hand():
    p = profile()  # dead zone 0.1, pedals +1 released, -1 pressed
    # raw [steering, clutch, throttle, brake]
    assert approx(p.normalise([-1.0, 1.0, 1.0, 1.0]), 1.0, 0.0, 0.0)  # full left lock, pedals up
    assert approx(p.normalise([1.0, 1.0, -1.0, 1.0]), -1.0, 1.0, 0.0)  # full right, full throttle
    assert approx(p.normalise([0.05, 1.0, 1.0, -1.0]), 0.0, 0.0, 1.0)  # inside dead zone, full brake
    # raw -0.55: s = 0.55, (0.55 - 0.1) / 0.9 = 0.5 left; throttle raw 0 -> (0 - 1) / (-1 - 1) = 0.5
    assert approx(p.normalise([-0.55, 1.0, 0.0, 0.5]), 0.5, 0.5, 0.25)


def test_normalise_clips_beyond_the_calibrated_range():
    p = profile(steering_left=-0.5, steering_right=0.5, throttle_rest=0.8, throttle_pressed=-0.8)
    assert approx(p.normalise([-0.9, 0.0, -1.0, 1.0]), 1.0, 1.0, 0.0)
    assert approx(p.normalise([0.9, 0.0, 1.0, 1.0]), -1.0, 0.0, 0.0)


def test_inverted_steering_is_explicit():
    p = profile(steering_left=1.0, steering_right=-1.0, dead_zone=0.0)
    assert p.normalise([0.25, 0, 1, 1]).steering == pytest.approx(0.25)
    assert p.normalise([-0.25, 0, 1, 1]).steering == pytest.approx(-0.25)


def test_pedal_dead_zone_rescales():
    p = profile(pedal_dead_zone=0.2)
    assert p.normalise([0, 0, 0.7, 1]).throttle == 0.0  # 15 % travel, inside the dead zone
    assert p.normalise([0, 0, 0.0, 1]).throttle == pytest.approx((0.5 - 0.2) / 0.8)
    assert p.normalise([0, 0, -1.0, 1]).throttle == 1.0


def test_normalise_needs_enough_axes():
    with pytest.raises(ValueError, match="only 3 axis readings"):
        profile().normalise([0.0, 0.0, 0.0])


# ---------------------------------------------------------------- loader errors


def write(folder: Path, text: str, name: str = "bad.json") -> Path:
    path = folder / name
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("changes", "field", "phrase"),
    [
        ({"steering_axis": "0"}, "steering_axis", "integer"),
        ({"brake_axis": True}, "brake_axis", "integer"),
        ({"throttle_axis": 2.0}, "throttle_axis", "integer"),
        ({"throttle_axis": 16}, "throttle_axis", "0..15"),
        ({"clutch_axis": -1}, "clutch_axis", "0..15"),
        ({"dead_zone": "small"}, "dead_zone", "number"),
        ({"dead_zone": 1.0}, "dead_zone", "[0, 1)"),
        ({"brake_rest": None}, "brake_rest", "number"),
        ({"match": []}, "match", "non-empty list"),
        ({"match": ["G29", 3]}, "match", "non-empty list"),
        ({"name": ""}, "name", "non-empty string"),
        ({"notes": {"a": 1}}, "notes", "string or a list"),
        ({"steering_right": -1.0}, "steering_right", "must differ"),
        ({"throttle_axis": 0}, "steering_axis", "pedal"),
        ({"dead_zon": 0.1}, "dead_zon", "not a profile field"),
    ],
)
def test_loader_names_file_and_field(tmp_path: Path, changes: dict, field: str, phrase: str):
    path = write(tmp_path, json.dumps({**G29, **changes}))
    with pytest.raises(ValueError) as error:
        load_profiles(tmp_path)
    message = str(error.value)
    assert str(path) in message and f"field {field}" in message and phrase in message, message


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity"])
def test_loader_rejects_nan_and_infinity(tmp_path: Path, literal: str):
    text = json.dumps(G29).replace('"dead_zone": 0.1', f'"dead_zone": {literal}')
    path = write(tmp_path, text)
    with pytest.raises(ValueError, match="finite") as error:
        load_profiles(tmp_path)
    assert str(path) in str(error.value) and "field dead_zone" in str(error.value)


def test_loader_rejects_missing_fields(tmp_path: Path):
    data = {k: v for k, v in G29.items() if k not in ("brake_axis", "brake_rest")}
    path = write(tmp_path, json.dumps(data))
    with pytest.raises(ValueError, match=r"field brake_axis: is missing \(and so are brake_rest\)") as error:
        load_profiles(tmp_path)
    assert str(path) in str(error.value)


def test_loader_rejects_malformed_json(tmp_path: Path):
    path = write(tmp_path, '{"name": "x", "match": ["G29"],,}')
    with pytest.raises(ValueError, match="not valid JSON.*line 1") as error:
        load_profiles(tmp_path)
    assert str(path) in str(error.value)


def test_loader_rejects_a_non_object(tmp_path: Path):
    write(tmp_path, "[1, 2, 3]")
    with pytest.raises(ValueError, match="expected a JSON object"):
        load_profiles(tmp_path)


def test_loader_rejects_duplicate_names(tmp_path: Path):
    write(tmp_path, json.dumps(G29), "a.json")
    second = write(tmp_path, json.dumps(G29), "b.json")
    with pytest.raises(ValueError, match="field name: 'g29_test' is already the name of") as error:
        load_profiles(tmp_path)
    assert str(second) in str(error.value)


def test_loader_rejects_a_missing_folder(tmp_path: Path):
    with pytest.raises(ValueError, match="does not exist"):
        load_profiles(tmp_path / "nowhere")


def test_loader_keeps_optional_fields(tmp_path: Path):
    data = {k: v for k, v in G29.items() if k != "clutch_axis"} | {"notes": "one note"}
    write(tmp_path, json.dumps(data), "ok.json")
    loaded = load_profiles(tmp_path)["g29_test"]
    assert loaded.clutch_axis is None and loaded.notes == ("one note",) and loaded.pedal_dead_zone == 0.0
    assert loaded.axes_needed == 4


def test_dataclass_checks_values_directly():
    with pytest.raises(ValueError, match="field dead_zone"):
        DeviceProfile("x", ("x",), 0, 1, 2, -1, 1, 1, -1, 1, -1, dead_zone=-0.1)
