"""Human-input mapping, input scripts, and the settings' overrides and serialisation."""

import math

import numpy as np
import pytest

from controllers.config import HumanMapping, RobotLimits, Settings, SettingsError
from controllers.human import HumanInput, InputScript, map_input, pedal_fraction, shaped_steering

LIMITS = RobotLimits(v_max=0.61, w_max=1.0)


def test_pedal_calibration_handles_pedals_resting_at_plus_one():
    assert pedal_fraction(1.0, rest=1.0, pressed=-1.0) == 0.0
    assert pedal_fraction(0.0, rest=1.0, pressed=-1.0) == 0.5
    assert pedal_fraction(-1.0, rest=1.0, pressed=-1.0) == 1.0
    assert pedal_fraction(-3.0, rest=1.0, pressed=-1.0) == 1.0


def test_dead_zone_and_inversion():
    m = HumanMapping(dead_zone=0.1)
    assert shaped_steering(0.05, m) == 0.0
    assert math.isclose(shaped_steering(0.55, m), 0.5)
    assert shaped_steering(1.0, m) == 1.0
    assert shaped_steering(-1.0, HumanMapping(dead_zone=0.1, invert_steering=True)) == 1.0


def test_speed_ramps_at_the_acceleration_limit():
    m = HumanMapping()
    v, w = map_input(HumanInput(0.5, 1.0, 0.0), current_speed=0.2, mapping=m, limits=LIMITS, dt=0.2)
    assert math.isclose(v, 0.2 + 0.5 * 0.2) and math.isclose(w, (0.5 - 0.02) / 0.98)
    v, _ = map_input(HumanInput(0.0, 1.0, 0.0), current_speed=0.6, mapping=m, limits=LIMITS, dt=0.2)
    assert math.isclose(v, 0.61)
    v, _ = map_input(HumanInput(0.0, 1.0, 1.0), current_speed=0.5, mapping=m, limits=LIMITS, dt=0.2)
    assert math.isclose(v, 0.4)  # the brake lowers the target to 0; the ramp limits the drop


def test_script_holds_each_sample():
    s = InputScript(np.array([0.0, 1.0]), np.array([0.1, -0.2]), np.array([1.0, 0.5]), np.array([0.0, 0.0]))
    assert s.at(0.5) == HumanInput(0.1, 1.0, 0.0)
    assert s.at(1.0) == HumanInput(-0.2, 0.5, 0.0)
    assert s.at(-1.0) == HumanInput()


def test_script_rejects_nan():
    with pytest.raises(ValueError, match="NaN"):
        InputScript(np.array([0.0]), np.array([math.nan]), np.array([1.0]), np.array([0.0]))


def test_overrides_are_typed_and_validated():
    s = Settings().with_overrides(
        ["opponent.v_max=0.65", "mixing.pc_lim=0.3", "trajectory.lateral_targets=1,2"]
    )
    assert s.opponent.v_max == 0.65 and s.mixing.pc_lim == 0.3 and s.trajectory.lateral_targets == (1.0, 2.0)
    assert s.ego.v_max == 0.60
    for bad, message in [
        ("opponent.vmax=1", "unknown setting"),
        ("opponent.v_max=fast", "not a valid float"),
        ("belief.window_steps=2.5", "not a valid int"),
        ("opponent.v_max=nan", "not a valid float"),
        ("mixing.pc_lim=3", "pc_lim"),
        ("safety.other_levels_s=0.1", r"safety.other_levels_s must be >= trial.dt"),
        ("safety.confident_belief=1.5", r"safety.confident_belief must be in \[0, 1\]"),
        ("novalue", "section.field=value"),
    ]:
        with pytest.raises(SettingsError, match=message):
            Settings().with_overrides([bad])


def test_settings_round_trip_through_json():
    s = Settings().with_overrides(["opponent.v_max=0.7", "human.invert_steering=true"])
    assert Settings.from_dict(s.to_dict()) == s
    # a partial section keeps that section's defaults (the opponent's 0.61, not the ego's 0.60)
    assert Settings.from_dict({"opponent": {"w_max": 2.0}}).opponent.v_max == 0.61
    with pytest.raises(SettingsError):
        Settings.from_dict({"opponent": {"v_max": "x"}})


def test_the_keyboard_ramp_times_are_settings_stored_with_the_others():
    settings = Settings().with_overrides(["keyboard.steer_s=0.8", "keyboard.pedal_release_s=0"])
    assert settings.to_dict()["keyboard"] == {
        "steer_s": 0.8,
        "centre_s": 0.3,
        "pedal_s": 0.3,
        "pedal_release_s": 0.0,
    }
    assert Settings.from_dict(settings.to_dict()) == settings
    old = Settings().to_dict()
    del old["keyboard"]  # a trial stored before the section existed reads back with the defaults
    assert Settings.from_dict(old).keyboard == Settings().keyboard
    with pytest.raises(SettingsError, match=r"keyboard.steer_s must be in \[0, 10\] s"):
        Settings().with_overrides(["keyboard.steer_s=-0.1"])
    with pytest.raises(SettingsError, match="keyboard.steer_s: 'nan' is not a valid float"):
        Settings().with_overrides(["keyboard.steer_s=nan"])
