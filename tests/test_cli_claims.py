"""Claims of app/cli/README.md about `racelab settings`, `--settings-file` and `racelab token`,
through the CLI."""

from __future__ import annotations

import dataclasses
import json

import httpx
import pytest

from app.cli import main
from app.storage.store import Store
from controllers.config import Settings
from tests.support.live import LiveServer, server_config


def flattened(settings: Settings) -> dict[str, object]:
    return {
        f"{section}.{name}": value
        for section, fields in dataclasses.asdict(settings).items()
        for name, value in fields.items()
    }


def test_settings_lists_every_setting_with_its_default_and_set_takes_each(capsys):
    assert main(["settings"]) == 0
    lines = capsys.readouterr().out.splitlines()
    listed = dict(line.split(" = ", 1) for line in lines)
    defaults = flattened(Settings())
    assert sorted(listed) == sorted(defaults)
    for name, text in listed.items():
        value = text if isinstance(defaults[name], str) else json.loads(text)
        assert value == (list(defaults[name]) if isinstance(defaults[name], tuple) else defaults[name])
        # what the listing prints, --set takes back, and it is the default again
        assert Settings().with_overrides([f"{name}={text}"]) == Settings(), name


def test_settings_file_starts_from_stored_settings(tmp_path, capsys):
    stored = Settings().with_overrides(["opponent.v_max=0.65", "trial.duration_s=20"])
    path = tmp_path / "settings.json"
    path.write_text(json.dumps(stored.to_dict()))
    base = ["sim", "--opponent", "level1", "--controller", "mixed", "--seed", "3", "--json"]
    assert main([*base, "--settings-file", str(path), "--trace", str(tmp_path / "a.jsonl")]) == 0
    from_file = json.loads(capsys.readouterr().out)
    overrides = ["--set", "opponent.v_max=0.65", "--set", "trial.duration_s=20"]
    assert main([*base, *overrides, "--trace", str(tmp_path / "b.jsonl")]) == 0
    from_set = json.loads(capsys.readouterr().out)
    for key in ("outcome", "time_s", "final_gap", "steps"):
        assert from_file[key] == from_set[key], key
    header = json.loads((tmp_path / "a.jsonl").read_text().splitlines()[0])
    assert Settings.from_dict(header["settings"]) == stored
    # --set applies on top of the file
    assert main([*base, "--settings-file", str(path), "--set", "trial.duration_s=2"]) == 0
    assert json.loads(capsys.readouterr().out)["steps"] <= 10


@pytest.mark.parametrize(
    "content, message",
    [("{not json", "is not valid JSON"), ('{"opponent": {"v_max": "fast"}}', "opponent.v_max")],
)
def test_a_bad_settings_file_is_one_line(tmp_path, capsys, content, message):
    path = tmp_path / "bad.json"
    path.write_text(content)
    assert main(["sim", "--opponent", "level0", "--settings-file", str(path)]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert main(["sim", "--opponent", "level0", "--settings-file", str(tmp_path / "missing.json")]) == 2
    assert "settings file" in capsys.readouterr().err


def test_token_makes_a_new_experimenter_token_and_retires_the_old(tmp_path, capsys):
    db = tmp_path / "racelab.db"
    with pytest.raises(SystemExit) as refused:  # no database yet: refused, none created
        main(["token", "--db", str(db)])
    assert refused.value.code == 2
    assert not db.exists()
    capsys.readouterr()
    Store(db).close()  # as racelab serve makes it
    assert main(["token", "--db", str(db)]) == 0
    first = capsys.readouterr().out.strip()
    assert main(["token", "--db", str(db)]) == 0
    second = capsys.readouterr().out.strip()
    assert first and second and first != second and len(second.split()) == 1
    with LiveServer(server_config(tmp_path, db=db)) as server:
        assert server.token is None  # the server found a token and made none
        with httpx.Client(base_url=server.http) as http:
            for token, status in ((second, 200), (first, 403)):
                answer = http.get("/api/participants", headers={"Authorization": f"Bearer {token}"})
                assert answer.status_code == status, token
