"""Database schema: numbered migrations and the data dictionary of every column.

Migrations are frozen history: each one spells out the tables it creates and never changes once
released; a new column needs a new numbered migration and a new entry in ``COLUMNS``. A test
checks that the migrated database and ``COLUMNS`` name exactly the same tables and columns.
"""

from __future__ import annotations

from sqlite_utils import Database
from sqlite_utils.migrations import Migrations

MIGRATION_SET = "racelab"
"""Name of RaceLab's migration set in sqlite-utils' ``_sqlite_migrations`` table."""

MIGRATIONS = Migrations(MIGRATION_SET)
"""RaceLab's migrations, applied in registration order; names are ``NNNN_description``."""


@MIGRATIONS(name="0001_initial")
def _m0001_initial(db: Database) -> None:
    db["credentials"].create(
        {"name": str, "token_hash": str, "created_at": str},
        pk="name",
        not_null=["token_hash", "created_at"],
    )
    db["participants"].create(
        {
            "id": str,
            "token_hash": str,
            "status": str,
            "notes": str,
            "input_source": str,
            "consent": str,
            "calibration": str,
            "plan_position": int,
            "created_at": str,
            "updated_at": str,
        },
        pk="id",
        not_null=[
            "token_hash",
            "status",
            "notes",
            "input_source",
            "plan_position",
            "created_at",
            "updated_at",
        ],
        defaults={"status": "new", "notes": "", "input_source": "browser", "plan_position": 0},
    )
    db["participants"].create_index(["token_hash"], unique=True)
    db["plans"].create(
        {
            "participant_id": str,
            "seed": int,
            "practice_count": int,
            "trials_per_controller": int,
            "first": str,
            "trials": str,
            "created_at": str,
        },
        pk="participant_id",
        foreign_keys=[("participant_id", "participants", "id")],
        not_null=["practice_count", "trials_per_controller", "trials", "created_at"],
    )
    db["studies"].create(
        {"id": int, "created_at": str, "finished_at": str, "config": str, "status": str},
        pk="id",
        not_null=["created_at", "config", "status"],
    )
    db["trials"].create(
        {
            "id": int,
            "participant_id": str,
            "study_id": int,
            "plan_index": int,
            "practice": int,
            "controller": str,
            "opponent_kind": str,
            "seed": int,
            "settings": str,
            "code_version": str,
            "input_source": str,
            "status": str,
            "outcome": str,
            "time_s": float,
            "final_gap": float,
            "steps": int,
            "lateness_p50_s": float,
            "lateness_p99_s": float,
            "lateness_max_s": float,
            "input_health": str,
            "mpc": str,
            "decision_mean_s": float,
            "decision_max_s": float,
            "decision_count": int,
            "wall_s": float,
            "abort_reason": str,
            "started_at": str,
            "finished_at": str,
        },
        pk="id",
        foreign_keys=[("participant_id", "participants", "id"), ("study_id", "studies", "id")],
        not_null=[
            "participant_id",
            "practice",
            "controller",
            "opponent_kind",
            "seed",
            "settings",
            "code_version",
            "input_source",
            "status",
            "started_at",
        ],
    )
    db["ticks"].create(
        {
            "trial_id": int,
            "step": int,
            "t": float,
            "ego_x": float,
            "ego_y": float,
            "ego_theta": float,
            "ego_v": float,
            "ego_w": float,
            "opponent_x": float,
            "opponent_y": float,
            "opponent_theta": float,
            "opponent_v": float,
            "opponent_w": float,
            "steering": float,
            "throttle": float,
            "brake": float,
            "input_seq": int,
            "input_age_s": float,
            "input_stale": int,
            "ego_mpc_status": str,
            "opponent_mpc_status": str,
            "ego_solve_us": float,
            "lateness_s": float,
        },
        pk=("trial_id", "step"),
        foreign_keys=[("trial_id", "trials", "id")],
    )
    db["decisions"].create(
        {
            "trial_id": int,
            "step": int,
            "t": float,
            "belief": str,
            "potential": float,
            "estimated_level": int,
            "fail_level": int,
            "best_level": int,
            "fail_safe_level": int,
            "best": str,
            "fail_safe": str,
            "mixed": str,
            "predicted": str,
        },
        pk=("trial_id", "step"),
        foreign_keys=[("trial_id", "trials", "id")],
    )


@MIGRATIONS(name="0002_trial_lookups")
def _m0002_trial_lookups(db: Database) -> None:
    db["trials"].create_index(["participant_id", "id"])
    db["trials"].create_index(["status"])
    db["trials"].create_index(["study_id"])


@MIGRATIONS(name="0003_input_stream")
def _m0003_input_stream(db: Database) -> None:
    db["ticks"].add_column("wall_unix_s", float)
    db["inputs"].create(
        {
            "trial_id": int,
            "n": int,
            "participant_id": str,
            "phase": str,
            "seq": int,
            "t_client": float,
            "received_unix_s": float,
            "steering": float,
            "throttle": float,
            "brake": float,
            "raw": str,
        },
        pk=("trial_id", "n"),
        foreign_keys=[("trial_id", "trials", "id")],
        not_null=["participant_id", "phase", "seq", "t_client", "received_unix_s"],
    )


@MIGRATIONS(name="0004_substep_inputs")
def _m0004_substep_inputs(db: Database) -> None:
    db["ticks"].add_column("substep_inputs", str)


@MIGRATIONS(name="0005_connections_and_counters")
def _m0005_connections_and_counters(db: Database) -> None:
    db["inputs"].add_column("connection", int)
    db["ticks"].add_column("input_connection", int)
    db["counters"].create({"name": str, "value": int}, pk="name", not_null=["value"])
    # the participant number behind counterbalancing: the participants made so far, never less
    made = db.execute("SELECT count(*) FROM participants WHERE id != 'sim'").fetchone()[0]
    db["counters"].insert({"name": "participant_number", "value": made})
    db["page_sessions"].create(
        {"token_hash": str, "participant_id": str, "created_at": str},
        pk="token_hash",
        foreign_keys=[("participant_id", "participants", "id")],
        not_null=["participant_id", "created_at"],
    )
    db["page_sessions"].create_index(["participant_id"])


@MIGRATIONS(name="0006_questionnaires")
def _m0006_questionnaires(db: Database) -> None:
    db["questionnaires"].create(
        {"sha256": str, "questionnaire_id": str, "definition": str, "source": str, "first_loaded_at": str},
        pk="sha256",
        not_null=["questionnaire_id", "definition", "first_loaded_at"],
    )
    db["answers"].create(
        {
            "id": int,
            "participant_id": str,
            "questionnaire_id": str,
            "questionnaire_sha256": str,
            "occasion": str,
            "after_index": int,
            "trial_id": int,
            "block": int,
            "controller": str,
            "practice": int,
            "item_id": str,
            "kind": str,
            "value_number": float,
            "value_text": str,
            "duration_s": float,
            "answered_at": str,
        },
        pk="id",
        foreign_keys=[
            ("participant_id", "participants", "id"),
            ("questionnaire_sha256", "questionnaires", "sha256"),
            ("trial_id", "trials", "id"),
        ],
        not_null=[
            "participant_id",
            "questionnaire_id",
            "questionnaire_sha256",
            "occasion",
            "after_index",
            "practice",
            "item_id",
            "kind",
            "duration_s",
            "answered_at",
        ],
    )
    db["answers"].create_index(["participant_id", "questionnaire_id", "after_index", "item_id"], unique=True)


@MIGRATIONS(name="0007_protocols")
def _m0007_protocols(db: Database) -> None:
    db["protocols"].create(
        {
            "version": int,
            "name": str,
            "source": str,
            "text": str,
            "sha256": str,
            "created_at": str,
            "frozen_at": str,
        },
        pk="version",
        not_null=["name", "source", "text", "sha256", "created_at"],
    )
    db["protocols"].create_index(["sha256"])
    db["plans"].add_column("design", str)
    db["plans"].add_column("protocol_version", int, fk="protocols", fk_col="version")
    db["participants"].add_column("pilot", int, not_null_default=0)
    db["participants"].add_column("registered_via", str)
    db["instruction_views"].create(
        {"participant_id": str, "screen": str, "protocol_version": int, "shown_at": str, "continued_at": str},
        pk=("participant_id", "screen"),
        foreign_keys=[("participant_id", "participants", "id")],
        not_null=["shown_at"],
    )


@MIGRATIONS(name="0009_wall_contact")
def _m0009_wall_contact(db: Database) -> None:
    db["ticks"].add_column("wall_contact", int)
    db["trials"].add_column("wall_contact_ticks", int)


@MIGRATIONS(name="0010_chasers")
def _m0010_chasers(db: Database) -> None:
    db["trial_chasers"].create(
        {
            "trial_id": int,
            "chaser": int,
            "kind": str,
            "participant_id": str,
            "outcome": str,
            "passed_s": float,
            "final_gap": float,
            "braked": int,
            "dropped_s": float,
            "stale_ticks": int,
        },
        pk=("trial_id", "chaser"),
        foreign_keys=[("trial_id", "trials", "id"), ("participant_id", "participants", "id")],
        not_null=["kind"],
    )
    db["ticks"].add_column("chasers", str)
    db["decisions"].add_column("threat", int)
    db["decisions"].add_column("rivals", str)


JSON_COLUMNS: dict[str, frozenset[str]] = {
    "participants": frozenset({"consent", "calibration"}),
    "plans": frozenset({"trials", "design"}),
    "studies": frozenset({"config"}),
    "trials": frozenset({"settings", "input_health", "mpc"}),
    "decisions": frozenset({"belief", "best", "fail_safe", "mixed", "predicted", "rivals"}),
    "inputs": frozenset({"raw"}),
    "ticks": frozenset({"substep_inputs", "chasers"}),
    "questionnaires": frozenset({"definition"}),
}
"""Columns that hold JSON text; the Store encodes and decodes them (dicts and lists)."""

SECRET_COLUMNS: dict[str, frozenset[str]] = {
    "credentials": frozenset({"token_hash"}),
    "participants": frozenset({"token_hash"}),
    "page_sessions": frozenset({"token_hash"}),
}
"""Columns that are never returned by reads nor exported."""

_XY = "[[x, y], ...] points in the track frame [m]"

COLUMNS: dict[str, dict[str, str]] = {
    "_sqlite_migrations": {
        "id": "row id of the applied migration [-]",
        "migration_set": "name of the migration set ('racelab') [-]",
        "name": "migration name, NNNN_description, applied in numeric order [-]",
        "applied_at": "when the migration was applied, UTC [timestamp]",
    },
    "credentials": {
        "name": "which credential ('experimenter') [-]",
        "token_hash": "sha256 hex digest of the token; the token itself is never stored [-] (not exported)",
        "created_at": "when the token was made, ISO-8601 UTC [timestamp]",
    },
    "participants": {
        "id": "participant id, 1-64 chars of [A-Za-z0-9_-]; 'sim' holds simulated studies [-]",
        "token_hash": "sha256 hex digest of the participant's session token [-] (not exported)",
        "status": "'new' at creation, then as the server sets it (e.g. active, done, withdrawn) [-]",
        "notes": "experimenter's free-text notes [-]",
        "input_source": "the participant's input device: 'browser' or 'pygame[:profile]' [-]",
        "consent": "consent record as the server stores it (JSON), NULL until consent is given [-]",
        "calibration": "input-device calibration (JSON: pedal rest/pressed readings, inversion) [-]",
        "plan_position": "index in the plan's trials of the next trial to run [-]",
        "created_at": "when the participant was created, ISO-8601 UTC [timestamp]",
        "updated_at": "when the participant row last changed, ISO-8601 UTC [timestamp]",
        "pilot": "1 for a pilot participant: out of the results and `racelab analyse` unless pilots are "
        "asked for [bool]; 0 before migration 0007",
        "registered_via": "study code of the self-registration link the participant joined by "
        "(/join/STUDY_CODE?pid=ID); NULL when the experimenter created them [-]",
    },
    "plans": {
        "participant_id": "participant the plan belongs to [-]",
        "seed": "seed the plan's order and trial seeds were drawn from [-]; NULL for 'sim'",
        "practice_count": "number of practice trials at the start of the plan [-]",
        "trials_per_controller": "measured (non-practice) trials per ego controller [-]",
        "first": "controller of the first measured trial (counterbalancing) [-]; NULL for 'sim'",
        "trials": "ordered JSON list of {index, controller, seed, practice, block, race}; block: 0-based "
        "block number (missing before migration 0007: a block is then a run of one controller and "
        "practice flag); race: the chasers of a race against several, joined by '+' ('human+level1'; "
        "missing: the two-robot race 'human') [-]",
        "created_at": "when the plan was stored, ISO-8601 UTC [timestamp]",
        "design": "the realised order (JSON: order 'alternating' or 'blocked', counterbalancing "
        "'rotation' or 'williams', blocks_per_controller, row: the participant's controller order, "
        "blocks: each block's controller in order) [-]; NULL before migration 0007 and for 'sim'",
        "protocol_version": "protocols.version the plan was made from; NULL without a protocol file [-]",
    },
    "protocols": {
        "version": "protocol version, from 1; a changed protocol is a new version, never an edit [-]",
        "name": "the protocol's name (its file's `name`, else the file name) [-]",
        "source": "file the protocol was read from, as given to racelab serve --protocol [-]",
        "text": "canonical text of the protocol in force: sorted-key JSON of the validated file with "
        "defaults filled in and the exclusion rules in force [-]",
        "sha256": "SHA-256 of the canonical text's UTF-8 bytes, 64 hex digits [-]",
        "created_at": "when this version was first stored, ISO-8601 UTC [timestamp]",
        "frozen_at": "when the first participant started a trial under it, ISO-8601 UTC [timestamp]; "
        "NULL while no one has",
    },
    "instruction_views": {
        "participant_id": "participant who was shown the screen [-]",
        "screen": "which instruction screen: 'start', 'block-N' (before block N, 0-based) or 'end' [-]",
        "protocol_version": "protocols.version whose text was shown [-]",
        "shown_at": "when the screen was first shown, ISO-8601 UTC [timestamp]",
        "continued_at": "when the participant pressed Continue, ISO-8601 UTC [timestamp]; NULL before",
    },
    "studies": {
        "id": "study id [-]",
        "created_at": "when the study started, ISO-8601 UTC [timestamp]",
        "finished_at": "when the study ended, ISO-8601 UTC [timestamp]; NULL while it runs",
        "config": "study configuration (JSON: opponents, controllers, trials per cell, seed, settings) [-]",
        "status": "'running', 'finished' (every planned trial stored) or 'incomplete' [-]",
    },
    "trials": {
        "id": "trial id [-]",
        "participant_id": "participant who raced, 'sim' for simulated trials; a shared race of several "
        "participants: the first of them (all of them: trial_chasers) [-]",
        "study_id": "simulated study the trial belongs to [-]; NULL for human trials",
        "plan_index": "index of the trial in the participant's plan (or in the study's task list) [-]; NULL "
        "for a shared race of several participants (outside their plans)",
        "practice": "1 for a practice trial, 0 for a measured one [bool]",
        "controller": "ego controller ('conventional' or 'mixed') [-]",
        "opponent_kind": "opponent kind (human, level0, level1, level2, random, greedy, scripted); for a live "
        "race of several chasers their kinds joined by '+' in start order, e.g. 'human+level1' (each chaser: "
        "trial_chasers) [-]",
        "seed": "seed of the trial's start state [-]",
        "settings": "every algorithm setting used (JSON of Settings.to_dict()) [-]",
        "code_version": "version of the code that ran the trial (package version and git commit) [-]",
        "input_source": "source of the opponent's inputs (browser, wheel, keyboard, script, simulated) [-]",
        "status": "'running', 'finished', 'aborted', or 'invalid' (finished, but its input was stale for "
        "more than input_health.max_stale_share of its ticks: repeated in the plan, out of the results) [-]",
        "outcome": "'blocked', 'collision' or 'overtaken'; NULL unless finished. A race of several chasers: "
        "the ego's outcome, 'overtaken' by at least one chaser, 'collision' (the ego and a chaser), "
        "'chaser_collision' (two chasers) or 'blocked' (each chaser's: trial_chasers) [-]",
        "time_s": "race time when the outcome was judged [s]",
        "final_gap": "ego x minus opponent x at the end; negative once overtaken (several chasers: the "
        "participant's robot) [m]",
        "steps": "number of steps raced (stored ticks for human trials) [-]",
        "lateness_p50_s": "median lateness of the server's step clock [s]; NULL for simulated trials",
        "lateness_p99_s": "99th percentile lateness of the step clock [s]; NULL for simulated trials",
        "lateness_max_s": "largest lateness of the step clock [s]; NULL for simulated trials",
        "input_health": "input summary from the server (JSON: stale_ticks and ticks [-], stale_share [-], "
        "max_stale_share: the setting it was judged by [-], valid: whether it counts, connections: the "
        "page connections whose input it used [-]) [-]",
        "mpc": "each robot's tracker counters (JSON: {ego|opponent: {solves, failures, fallback_*}}) [-]",
        "decision_mean_s": "mean wall time of an ego decision [s]",
        "decision_max_s": "largest wall time of an ego decision [s]",
        "decision_count": "number of ego decisions [-]",
        "wall_s": "wall time of the whole trial [s]",
        "wall_contact_ticks": "steps in which the opponent's (the participant's) robot touched a track wall "
        "(ticks.wall_contact not 0) [-]; NULL for trials stored before migration 0009 and aborted ones",
        "abort_reason": "why the trial was aborted, or why it is invalid [-]; NULL unless aborted or invalid",
        "started_at": "when the trial started, ISO-8601 UTC [timestamp]",
        "finished_at": "when the trial ended (finished or aborted), ISO-8601 UTC [timestamp]; "
        "NULL if the process ended before the trial did",
    },
    "trial_chasers": {
        "trial_id": "trial of a live race against several chasers, or of a shared race of several "
        "participants (one row per chaser; a two-robot trial has none) [-]",
        "chaser": "the chaser's number, 1 = nearest the ego at the start, in start order; ticks.chasers and "
        "decisions.rivals list them in this order [-]",
        "kind": "'human' (a participant drives it) or the simulated opponent kind (level0, level1, level2, "
        "random, greedy) [-]",
        "participant_id": "participant who drove it; NULL for a simulated chaser [-]",
        "outcome": "'passed' (got past the ego, x greater than the ego's, with no collision before), "
        "'collision' (with the ego), 'chaser_collision' (with another chaser) or 'blocked' (still behind "
        "at the end); NULL until the trial finished (aborted trials keep NULL) [-]",
        "passed_s": "race time at which it got past the ego [s]; NULL if it never did",
        "final_gap": "ego x minus this chaser's x at the end; negative once past [m]; NULL until finished",
        "braked": "steps in which its check against the other chasers slowed it (a simulated chaser) [-]; "
        "0 for a participant; NULL until finished",
        "dropped_s": "a shared race's participant whose page went during the race: the race time it went "
        "[s] (their robot then had the released input, zero throttle, once it was 0.5 s old); NULL if it "
        "stayed, and for a simulated chaser",
        "stale_ticks": "ticks whose input from this chaser's participant was stale (older than 0.5 s: "
        "released) [-]; NULL for a simulated chaser and until finished",
    },
    "ticks": {
        "trial_id": "trial the step belongs to [-]",
        "step": "index of the step in the trial [-]",
        "t": "race time at the end of the step [s]",
        "ego_x": "ego centre x (along the track) after the step [m]",
        "ego_y": "ego centre y (across the track) after the step [m]",
        "ego_theta": "ego heading from +x, counter-clockwise [rad]",
        "ego_v": "ego speed applied over the step [m/s]",
        "ego_w": "ego turn rate applied over the step [rad/s]",
        "opponent_x": "opponent centre x after the step [m]",
        "opponent_y": "opponent centre y after the step [m]",
        "opponent_theta": "opponent heading from +x, counter-clockwise [rad]",
        "opponent_v": "opponent speed applied over the step (mapped from the inputs if human) [m/s]",
        "opponent_w": "opponent turn rate applied over the step (mapped if human) [rad/s]",
        "steering": "raw steering input, +1 full left [-1, 1]; NULL when the opponent is simulated",
        "throttle": "raw throttle pedal reading [-]; NULL when the opponent is simulated",
        "brake": "raw brake pedal reading [-]; NULL when the opponent is simulated",
        "input_seq": "sequence number of the input message used [-]; NULL when simulated",
        "input_connection": "the page connection (tab) that input came from, numbered from 1 per server "
        "session and participant (inputs.connection) [-]; NULL when simulated, before migration 0005, or "
        "no input had arrived",
        "input_age_s": "age of the input used at the step [s]; NULL when simulated",
        "input_stale": "1 if no input arrived for 0.5 s (the step used a safe default) [bool]",
        "ego_mpc_status": "ego tracker status: ok, fallback_shift or fallback_stop [-]",
        "opponent_mpc_status": "opponent tracker status [-]; NULL for a human opponent",
        "ego_solve_us": "wall time of the ego's MPC solve [us]",
        "lateness_s": "how late the step started against the 5 Hz clock [s]",
        "wall_contact": "which track wall the opponent's (the participant's) robot touched in the step: its "
        "turned footprint reached the wall line, half a robot outside the centre's range, at the step's end "
        "or a sub-step's: +1 the left wall (y_max side, +y), -1 the right wall (y_min side), 0 none [-]; "
        "NULL before migration 0009",
        "wall_unix_s": "wall-clock time the server read the step's input, UTC seconds since the Unix "
        "epoch [s]; NULL for simulated trials and trials stored before this column existed",
        "chasers": "a race of several chasers: JSON list, one entry per chaser in trial_chasers order, "
        "[x [m], y [m], theta [rad], v [m/s], w [rad/s], wall_contact [-], steering [-1, 1], throttle [0, 1], "
        "brake [0, 1], input_stale [bool]] after the step, the last four the input its participant's robot "
        "used (null for a simulated chaser); the first participant's robot and input are also in "
        "opponent_* and the input columns; NULL for a two-robot trial",
        "substep_inputs": "with trial.human_substeps N > 1: JSON list of the N [steering, throttle, brake] "
        "the human's robot used in the step's sub-steps, in order [-]; NULL at 1 sub-step (the step's "
        "own steering, throttle, brake)",
    },
    "inputs": {
        "trial_id": "trial the input message arrived in (its countdown or its race) [-]",
        "n": "index of the message in the trial's input stream, in order of arrival at the server [-]",
        "participant_id": "participant who sent it [-]",
        "phase": "'countdown' or 'running' when the message arrived [-]",
        "seq": "the page's sequence number of the message; for a server-host wheel the poll's number [-]",
        "t_client": "the page's clock when it sent the message, as sent (performance.now()); for a "
        "server-host wheel the server's monotonic clock at the poll [ms]",
        "received_unix_s": "server wall-clock receive time, UTC seconds since the Unix epoch [s]",
        "steering": "mapped steering the page sent, +1 full left [-1, 1]",
        "throttle": "mapped throttle the page sent [0, 1]",
        "brake": "mapped brake the page sent [0, 1]",
        "raw": "raw device values the page sent (JSON {axes: [-1..1], buttons: [0..1], keys: [left|right|"
        "throttle|brake]}, each key optional) [-]; NULL when the page sent none; a server-host wheel's "
        "rows (the first poll of each countdown, then every poll that changed) have its axes and buttons",
        "connection": "which page connection (socket) sent it, numbered from 1 per server session and "
        "participant: a reload or another tab is a new connection with its own seq [-]; NULL for a "
        "server-host wheel's polls and rows from before migration 0005",
    },
    "counters": {
        "name": "which counter ('participant_number': participants ever created, deleted ones included) [-]",
        "value": "the counter's value; it never decreases [-]",
    },
    "page_sessions": {
        "token_hash": "sha256 hex digest of a participant page's session credential, which the page got "
        "for its join link's token [-] (not exported)",
        "participant_id": "whose page it is [-]",
        "created_at": "when the page exchanged the join token, ISO-8601 UTC [timestamp]",
    },
    "questionnaires": {
        "sha256": "SHA-256 (hex) of the questionnaire's checked definition as canonical JSON: what answers "
        "name, so a changed file is never confused with the old [-]",
        "questionnaire_id": "the questionnaire's id in its file [-]",
        "definition": "the checked definition (JSON: id, title, intro, when, practice, items, scores; "
        "app/questionnaires/README.md) [-]",
        "source": "the file (or shipped template) it was read from when first stored [-]",
        "first_loaded_at": "when a server first ran with this definition, ISO-8601 UTC [timestamp]",
    },
    "answers": {
        "id": "answer id, in order of storing [-]",
        "participant_id": "participant who answered [-]",
        "questionnaire_id": "questionnaire the item belongs to [-]",
        "questionnaire_sha256": "SHA-256 of the questionnaire's definition the page showed (questionnaires.sha256) [-]",
        "occasion": "when it was asked: 'after_trial', 'after_block' or 'end' [-]",
        "after_index": "plan index of the trial after which it was asked (the block's last trial; "
        "at the end the plan's last) [-]",
        "trial_id": "the finished trial it was asked about (after_trial) [-]; NULL for after_block and end",
        "block": "0-based number of the block it was asked about (after_block; app.study.plans.blocks_of) "
        "[-]; NULL for after_trial and end",
        "controller": "ego controller of that trial or block [-]; NULL at the end",
        "practice": "1 when asked about a practice trial or block [bool]",
        "item_id": "the item's id in the questionnaire [-]",
        "kind": "the item's kind: likert, slider, choice or text [-]",
        "value_number": "likert point (1..points) or slider value (0-100) [-]; NULL for choice, text or skipped",
        "value_text": "the choice's option label or the free text [-]; NULL for likert, slider or skipped",
        "duration_s": "time from the item shown to answered, measured by the page, at most the time the "
        "server saw pass [s]",
        "answered_at": "when the server stored the answer, ISO-8601 UTC [timestamp]",
    },
    "decisions": {
        "trial_id": "trial the decision belongs to [-]",
        "step": "step at which the ego decided [-]",
        "t": "race time of the decision [s]",
        "belief": "JSON list of 3 probabilities that the opponent is level 0, 1, 2 [-]",
        "potential": "level-change potential P_c used for mixing, in [0, pc_lim] [-]",
        "estimated_level": "estimated opponent level k* = argmax belief [-]",
        "fail_level": "opponent level k_fail the fail-safe reference answers [-]",
        "best_level": "ego level used for the best reference, k* + 1 [-]",
        "fail_safe_level": "ego level used for the fail-safe reference, k_fail + 1 [-]",
        "best": f"best-response reference trajectory, {_XY}",
        "fail_safe": f"fail-safe reference trajectory, {_XY}",
        "mixed": f"(1 - P_c) best + P_c fail-safe reference the tracker followed, {_XY}",
        "predicted": "predicted opponent trajectories for levels 0, 1, 2: JSON 3 x N x 2 [m]",
        "threat": "a race of several chasers: the most threatening chaser, 0-based in trial_chasers order "
        "(its game gives belief, potential, the levels and predicted) [-]; NULL for a two-robot trial",
        "rivals": "a race of several chasers: JSON list, one entry per chaser in trial_chasers order, "
        "{belief: P(level 0, 1, 2) [-], potential: its P_c [-], estimated_level, fail_level [-]}; NULL for "
        "a two-robot trial",
    },
}
"""Data dictionary: {table: {column: "meaning [unit]"}} for every column of every table."""

TICK_COLUMNS: tuple[str, ...] = tuple(c for c in COLUMNS["ticks"] if c != "trial_id")
"""Columns a tick row may carry (``trial_id`` is set by the Store)."""

DECISION_COLUMNS: tuple[str, ...] = tuple(c for c in COLUMNS["decisions"] if c != "trial_id")
"""Columns a decision row may carry (``trial_id`` is set by the Store)."""

INPUT_COLUMNS: tuple[str, ...] = tuple(c for c in COLUMNS["inputs"] if c not in ("trial_id", "n"))
"""Columns an input row may carry (``trial_id`` and ``n`` are set by the Store)."""


def migrate(db: Database) -> list[str]:
    """Apply pending migrations, each in its own transaction; returns the names applied."""
    pending = [m.name for m in MIGRATIONS.pending(db)]
    MIGRATIONS.apply(db)
    return pending
