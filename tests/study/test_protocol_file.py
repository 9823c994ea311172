"""The protocol file: each kind of mistake gets one line naming the file and the problem."""

import hashlib
import json
from pathlib import Path

import pytest

from app.race.exclusion import ExclusionRules
from app.study.protocol import ProtocolError, canonical_text, load_protocol, rules_in_force

TEMPLATE = (
    Path(__file__).resolve().parents[2] / "app" / "study" / "templates" / "blocked_two_controllers.yaml"
)


def write(tmp_path, text, name="protocol.yaml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def rules(max_stale_share: float) -> ExclusionRules:
    """A server's rules: its stale-input share, the other rules at their defaults."""
    return ExclusionRules(max_stale_share=max_stale_share)


def test_a_protocol_states_rules_and_the_server_supplies_the_rest(tmp_path):
    protocol = load_protocol(
        write(tmp_path, "controllers: [mixed, conventional]\nexclusions:\n  max_hidden_share: 0.1\n")
    )
    server = ExclusionRules(max_stale_share=0.2, max_connections=3)
    got = rules_in_force(protocol, server)
    assert (got.max_hidden_share, got.max_stale_share, got.max_connections) == (0.1, 0.2, 3)


def test_the_shipped_template_loads_and_its_text_is_canonical():
    protocol = load_protocol(TEMPLATE)
    assert (protocol.order, protocol.counterbalancing, protocol.practice) == ("blocked", "williams", 2)
    text = canonical_text(protocol, rules(0.05))
    content = json.loads(text)
    assert content["exclusions"]["max_stale_share"] == 0.05  # the template's, stated
    assert content["exclusions"]["max_hidden_share"] is None  # the server's: off
    assert list(content) == sorted(content)  # sorted keys: the same protocol, the same text
    assert text == canonical_text(load_protocol(TEMPLATE), rules(0.05))


def test_defaults_and_the_rules_in_force_fill_the_canonical_text(tmp_path):
    path = write(tmp_path, "controllers: [mixed, conventional]\n")
    content = json.loads(canonical_text(load_protocol(path), rules(0.2)))
    assert content["order"] == "alternating" and content["counterbalancing"] == "williams"
    assert content["exclusions"]["max_stale_share"] == 0.2  # the server's setting, stated
    assert content["primary_comparison"] == ["mixed", "conventional"]
    assert content["self_registration"] == {"enabled": False, "study_code": None, "cap": 50}
    json_path = write(tmp_path, json.dumps({"controllers": ["mixed", "conventional"]}), "p.json")
    assert canonical_text(load_protocol(json_path), rules(0.2)) == canonical_text(
        load_protocol(path), rules(0.2)
    )


@pytest.mark.parametrize(
    "text, problem",
    [
        ("controllers: [mixed, fancy]\n", "controllers.1: Input should be 'conventional', 'mixed' or 'safe'"),
        ("order: blocked\n", "controllers: is required"),
        ("controllers: [mixed, mixed]\n", "controllers: each controller may appear only once"),
        ("controllers: [mixed]\n", "controllers: a comparison needs at least two"),
        ("controllers: [mixed, safe]\norder: zigzag\n", "order: Input should be 'alternating' or 'blocked'"),
        ("controllers: [mixed, safe]\ncolour: red\n", "colour: unknown key"),
        (
            "controllers: [mixed, safe]\ntrials_per_controller: 0\n",
            "trials_per_controller: Input should be greater than or equal to 1",
        ),
        (
            "controllers: [mixed, safe]\ntrials_per_controller: 5\norder: blocked\nblocks_per_controller: 2\n",
            "trials_per_controller (5) must split into blocks_per_controller (2) equal blocks",
        ),
        (
            "controllers: [mixed, safe]\nblocks_per_controller: 2\n",
            "blocks_per_controller: only a blocked order has blocks of a controller",
        ),
        (
            "controllers: [mixed, safe]\norder: blocked\ninstructions: {before_block: 'Block {number}'}\n",
            "instructions.before_block: unknown placeholder {number}",
        ),
        (
            "controllers: [mixed, safe]\norder: blocked\ninstructions: {start: 'a { b'}\n",
            "instructions.start: ",
        ),
        (
            "controllers: [mixed, safe]\ninstructions: {before_block: 'Block {block}'}\n",
            "instructions.before_block: an alternating order changes controller every trial",
        ),
        (
            "controllers: [mixed, safe]\nprimary_outcome: overtakes\n",
            "primary_outcome: Input should be 'blocking' or 'clean'",
        ),
        (
            "controllers: [mixed, safe]\nprimary_comparison: [mixed, conventional]\n",
            "primary_comparison: conventional is not one of the controllers",
        ),
        ("controllers: [mixed, safe]\nanalysis: t_test\n", "analysis: Input should be"),
        (
            "controllers: [mixed, safe]\nexclusions: {max_stale_share: .nan}\n",
            "exclusions.max_stale_share: nan is not a number a protocol takes",
        ),
        (
            "controllers: [mixed, safe]\nexclusions: {max_stale_share: 1.5}\n",
            "exclusions.max_stale_share: Input should be less than or equal to 1",
        ),
        (
            "controllers: [mixed, safe]\nself_registration: {enabled: true}\n",
            "self_registration: self_registration.enabled needs a study_code",
        ),
        (
            "controllers: [mixed, safe]\nself_registration: {enabled: true, study_code: 'a b'}\n",
            "self_registration.study_code: String should match pattern",
        ),
        ("controllers: [mixed, safe]\npractice: '2'\n", "practice: Input should be a valid integer"),
        ("controllers: [mixed, safe\n", "is not valid YAML: "),
        ("- mixed\n- safe\n", "expected a mapping of keys"),
        ("", "expected a mapping of keys"),
    ],
)
def test_each_mistake_is_named(tmp_path, text, problem):
    path = write(tmp_path, text)
    with pytest.raises(ProtocolError) as caught:
        load_protocol(path)
    message = str(caught.value)
    assert message.startswith(f"protocol file {path}") and problem in message, message
    assert "\n" not in message


def test_files_that_cannot_be_used(tmp_path):
    cases = [
        (tmp_path / "missing.yaml", "does not exist"),
        (
            write(tmp_path, "controllers: [mixed]", "p.toml"),
            "use a YAML (.yaml) or JSON (.json) file, not '.toml'",
        ),
        (
            write(tmp_path, '{"controllers": ["mixed", "safe"], "alpha": NaN}', "p.json"),
            "NaN is not a number a protocol takes",
        ),
        (
            write(tmp_path, '{"controllers": ', "q.json"),
            "is not valid JSON: Expecting value (line 1, column 17)",
        ),
    ]
    bad = tmp_path / "latin1.yaml"
    bad.write_bytes("controllers: [mixed, safe] # caf\xe9".encode("latin-1"))
    cases.append((bad, "is not UTF-8 text (byte 32)"))  # 12 + 14 + 6 characters before the é
    for path, problem in cases:
        with pytest.raises(ProtocolError) as caught:
            load_protocol(path)
        assert problem in str(caught.value), str(caught.value)


def test_a_changed_file_has_another_hash(tmp_path):
    one = canonical_text(
        load_protocol(write(tmp_path, "controllers: [mixed, safe]\npractice: 1\n")), rules(0.05)
    )
    two = canonical_text(
        load_protocol(write(tmp_path, "controllers: [mixed, safe]\npractice: 2\n")), rules(0.05)
    )
    assert hashlib.sha256(one.encode()).hexdigest() != hashlib.sha256(two.encode()).hexdigest()


def test_the_report_holds_the_frozen_protocol_with_its_hash(tmp_path):
    import hashlib
    import sqlite3

    from app.storage.store import Store
    from app.study.plans import make_plan
    from app.study.report import write_report

    text = canonical_text(load_protocol(TEMPLATE), rules(0.05))
    with Store(tmp_path / "s.db") as store:
        version = store.store_protocol(name="pilot study", source="study.yaml", text=text)
        plan = {
            **make_plan(0, practice=0, trials_per_controller=2, seed=1),
            "protocol_version": version["version"],
        }
        store.create_participant("r1", plan=plan)
    with sqlite3.connect(tmp_path / "s.db") as db:  # as the first trial under it does
        db.execute("UPDATE protocols SET frozen_at = '2026-12-22T08:00:00+00:00'")
    html = write_report(tmp_path / "s.db", tmp_path / "out").read_text()
    section = html[html.index('<section id="protocol">') :]
    section = section[: section.index("</section>")]
    assert hashlib.sha256(text.encode()).hexdigest() in section
    assert "1 participant(s): r1" in section
    assert "blocking rate, conventional vs mixed, by wilcoxon_signed_rank" in section  # the template's
