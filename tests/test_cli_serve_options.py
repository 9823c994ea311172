"""``racelab serve``'s options are the server settings' fields: each one reachable, each spelled once."""

from __future__ import annotations

from pathlib import Path

import pytest

from app.cli.settings_options import add_settings_options, flag_of, settings_from_args
from app.cli.types import CliError, OneLineParser
from app.server.config import ServerSettings

DEVICES = Path(__file__).resolve().parents[1] / "app" / "inputs" / "devices"

# the spellings labs' scripts use: a rename must be a decision, not a side effect
SPELLED = [
    (["--host", "0.0.0.0"], "host", "0.0.0.0"),
    (["--port", "8123"], "port", 8123),
    (["--public-url", "http://lab-pc:8000"], "public_url", "http://lab-pc:8000"),
    (["--viser-port", "8181"], "viser_port", 8181),
    (["--db", "x/study.db"], "db", Path("x/study.db")),
    (["--clock", "simulated"], "clock", "simulated"),
    (["--tick-pause-ms", "7.5"], "tick_pause_ms", 7.5),
    (["--countdown", "1.5"], "countdown_s", 1.5),
    (["--result", "0"], "result_s", 0.0),
    (["--max-stale-share", "0.1"], "max_stale_share", 0.1),
    (["--min-free-mib", "16"], "min_free_mib", 16.0),
    (["--no-viser"], "viser", False),
    (["--devices", str(DEVICES)], "devices", DEVICES),
    (
        ["--set", "ego.horizon=8", "--set", "trial.dt=0.2"],
        "settings_overrides",
        ["ego.horizon=8", "trial.dt=0.2"],
    ),
    (["--participant-view", "plans, belief"], "participant_view", ["plans", "belief"]),
    (["--view-host", "view.lab"], "view_host", "view.lab"),
    (["--view-hz", "30"], "view_hz", 30.0),
    (["--view-nice", "10"], "view_nice", 10),
    (["--consent", "consent.md"], "consent", Path("consent.md")),
    (["--protocol", "study.yaml"], "protocol", Path("study.yaml")),
]


def parse(*argv: str) -> ServerSettings:
    parser = OneLineParser(prog="racelab serve")
    add_settings_options(parser, ServerSettings)
    return settings_from_args(parser.parse_args(list(argv)), ServerSettings)


@pytest.mark.parametrize(("argv", "field", "value"), SPELLED, ids=[row[1] for row in SPELLED])
def test_each_option_sets_its_setting_and_only_it(argv, field, value):
    settings, default = parse(*argv), ServerSettings()
    assert getattr(settings, field) == value
    others = {k: v for k, v in settings.model_dump().items() if k != field}
    assert others == {k: v for k, v in default.model_dump().items() if k != field}


def test_no_option_given_is_the_settings_defaults():
    assert parse() == ServerSettings()


def test_every_setting_is_reachable_from_the_command_line():
    # not through the table above: a field added later must get an option of its own
    parser = OneLineParser(prog="racelab serve")
    add_settings_options(parser, ServerSettings)
    flags = {a.dest: a.option_strings for a in parser._actions if a.dest != "help"}
    assert set(flags) == set(ServerSettings.model_fields)
    for name, field in ServerSettings.model_fields.items():
        assert flags[name] == [flag_of(name, field)]
        assert field.description, f"setting {name} has no docstring, so its option has no help"
    assert len({f[0] for f in flags.values()}) == len(flags)  # no two settings share a spelling


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--countdown", "-1"], "argument --countdown: must be a number in [0, 60], got -1"),
        (["--view-hz", "nan"], "argument --view-hz: must be a number in [5, 120], got nan"),
        (["--participant-view", "plans,maps"], "argument --participant-view: unknown value 'maps'"),
        (["--clock", "fast"], "argument --clock: invalid choice: 'fast'"),
    ],
)
def test_a_bad_value_is_one_line_naming_the_option(capsys, argv, message):
    with pytest.raises(SystemExit) as exit_:
        parse(*argv)
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--devices", "/no/such/folder"], "argument --devices: no such folder: /no/such/folder"),
        (["--public-url", "lab-pc:8000"], "argument --public-url: must be an http(s) base URL"),
    ],
)
def test_the_settings_own_checks_name_the_option(argv, message):
    with pytest.raises(CliError, match=message.replace("(", r"\(").replace(")", r"\)")):
        parse(*argv)


def test_help_states_each_default_from_the_settings():
    parser = OneLineParser(prog="racelab serve")
    add_settings_options(parser, ServerSettings)
    text = " ".join(parser.format_help().split())
    assert "--countdown COUNTDOWN Countdown before each trial [s]. (default 3)" in text
    assert "--no-viser Start the Viser view" in text
