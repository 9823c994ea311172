"""Build drivers from their names, sharing each role's MPC tracker across trials of a process."""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, get_args

from controllers.config import Settings
from controllers.ego import EgoController
from controllers.human import InputScript
from controllers.levelk import GameModel
from controllers.mpc import MpcTracker
from controllers.opponents import (
    GreedyOpponent,
    HumanOpponent,
    KeepingClear,
    LevelKOpponent,
    RandomOpponent,
    ScriptedOpponent,
)
from controllers.players import Driver
from controllers.trajectories import CandidateLibrary

ControllerName = Literal["conventional", "mixed", "safe"]
"""An ego controller's name (the type of the names below)."""
OpponentName = Literal["level0", "level1", "level2", "random", "greedy"]
"""A simulated opponent's name (the type of ``SIMULATED_OPPONENTS``)."""

CONTROLLERS: tuple[ControllerName, ...] = ("conventional", "mixed")
"""The paper's ego controllers: its baseline (P_c held at 0) and its adaptive mixing; the ones a
participant's plan alternates and every results chart lists."""
EGO_CONTROLLERS: tuple[ControllerName, ...] = get_args(ControllerName)
"""Every ego controller: the paper's two and 'safe', the mixed controller with collision avoidance
against the predicted opponent (``controllers.safety``)."""
SIMULATED_OPPONENTS: tuple[OpponentName, ...] = get_args(OpponentName)
"""Opponent kinds that need no person and no file."""


@dataclass(frozen=True)
class OpponentSpec:
    """A parsed opponent name: kind, and the script file for 'scripted:FILE'."""

    kind: str
    script: Path | None = None

    @property
    def label(self) -> str:
        """The name as the command line writes it."""
        return f"scripted:{self.script}" if self.script else self.kind


def parse_opponent(text: str) -> OpponentSpec:
    """'level0'..'level2', 'random', 'greedy', 'human' or 'scripted:FILE'; ValueError otherwise."""
    if text.startswith("scripted:"):
        path = text.split(":", 1)[1]
        if not path:
            raise ValueError("scripted opponent needs a file: scripted:FILE")
        return OpponentSpec("scripted", Path(path))
    if text in SIMULATED_OPPONENTS or text == "human":
        return OpponentSpec(text)
    raise ValueError(
        f"unknown opponent {text!r}; choose from {', '.join(SIMULATED_OPPONENTS)}, human, scripted:FILE"
    )


MAX_CHASERS = 3
"""The most chasers a race takes."""


def parse_race(text: str) -> tuple[OpponentSpec, ...]:
    """The chasers of one race: simulated opponent names joined by '+' ('level1+level2'; one name
    alone is a two-robot race); ValueError naming the problem otherwise."""
    if "+" not in text:
        return (parse_opponent(text),)
    unknown = f"several chasers are each one of {', '.join(SIMULATED_OPPONENTS)}"
    return tuple(OpponentSpec(part) for part in _chaser_names(text, SIMULATED_OPPONENTS, unknown))


def _chaser_names(text: str, allowed: Collection[str], unknown: str) -> list[str]:
    """The chaser names of race ``text`` (joined by '+'); ValueError for more than ``MAX_CHASERS``,
    an empty name, or a name not in ``allowed`` (the message ends with ``unknown``)."""
    parts = text.split("+")
    if len(parts) > MAX_CHASERS:
        raise ValueError(f"race {text!r}: at most {MAX_CHASERS} chasers, got {len(parts)}")
    for part in parts:
        if not part:
            raise ValueError(f"race {text!r}: an empty chaser name (a '+' at the start, the end or twice)")
        if part not in allowed:
            raise ValueError(f"race {text!r}: unknown chaser {part!r}; {unknown}")
    return parts


HUMAN = "human"
"""The chaser a participant drives, in a live race's name."""


def parse_live_race(text: str, humans: int = 1) -> tuple[OpponentSpec, ...]:
    """The chasers of a live race: 'human' alone (the two-robot race), or the participant and
    simulated chasers joined by '+' in their start order ('human+level1': the participant nearest
    the ego); a shared race names ``humans`` participants ('human+human+level1'). ValueError
    naming the problem otherwise (an unknown or empty name, more than ``MAX_CHASERS`` chasers,
    'human' not ``humans`` times)."""
    unknown = (
        f"a live race's chasers are {HUMAN} (the participant) and any of {', '.join(SIMULATED_OPPONENTS)}"
    )
    parts = _chaser_names(text, (HUMAN, *SIMULATED_OPPONENTS), unknown)
    named = parts.count(HUMAN)
    if named != humans:
        who = "a participant's race" if humans == 1 else f"a race of {humans} participants"
        raise ValueError(f"race {text!r}: {who} names {HUMAN!r} exactly {_times(humans)}, got {named}")
    return tuple(OpponentSpec(part) for part in parts)


def _times(n: int) -> str:
    return {1: "once", 2: "twice"}.get(n, f"{n} times")


def parse_controller(text: str) -> str:
    """'conventional', 'mixed' or 'safe'; ValueError otherwise."""
    if text not in EGO_CONTROLLERS:
        raise ValueError(f"unknown controller {text!r}; choose from {', '.join(EGO_CONTROLLERS)}")
    return text


class Workshop:
    """Builds drivers for one settings object, reusing one tracker per role (build once, warm-start)."""

    def __init__(self, settings: Settings, *, tracker_factory=MpcTracker):
        """tracker_factory: the tracker class (MpcTracker, or OptiTracker for the baseline)."""
        self.settings = settings
        self.tracker_factory = tracker_factory
        self.model = GameModel(CandidateLibrary(settings.trajectory, settings.trial.dt), settings)
        self._trackers: dict[str, MpcTracker] = {}

    def tracker(self, role: str) -> MpcTracker:
        """The MPC tracker of 'ego' or 'opponent', built on first use."""
        if role not in self._trackers:
            s = self.settings
            limits = s.ego if role == "ego" else s.opponent
            self._trackers[role] = self.tracker_factory(
                limits=limits, track=s.track, config=s.mpc, dt=s.trial.dt
            )
        return self._trackers[role]

    def ego(self, controller: str) -> EgoController:
        """The ego controller 'conventional', 'mixed' or 'safe'."""
        parse_controller(controller)
        return EgoController(
            self.settings,
            mixing=controller != "conventional",
            safety=controller == "safe",
            tracker=self.tracker("ego"),
            model=self.model,
        )

    def opponent(
        self, spec: OpponentSpec, *, script: InputScript | None = None, role: str = "opponent"
    ) -> Driver:
        """The opponent for ``spec``; 'scripted' needs the loaded ``script``; ``role`` names its
        tracker (each chaser of a race has its own)."""
        s, kind = self.settings, spec.kind
        if kind.startswith("level"):
            return LevelKOpponent(s, level=int(kind[5:]), tracker=self.tracker(role), model=self.model)
        if kind == "random":
            return RandomOpponent(s, tracker=self.tracker(role), model=self.model)
        if kind == "greedy":
            return GreedyOpponent(s, tracker=self.tracker(role), model=self.model)
        if kind == "human":
            return HumanOpponent(s)
        if kind == "scripted":
            if script is None:
                raise ValueError("a scripted opponent needs its script")
            return ScriptedOpponent(s, script=script)
        raise ValueError(f"unknown opponent kind {kind!r}")

    def live_chasers(self, specs: tuple[OpponentSpec, ...], humans: list[Driver]) -> list[Driver]:
        """The chasers of a live race (``parse_live_race``): the next of ``humans`` where it names
        'human', each simulated one as ``chasers`` builds it (its own tracker, keeping clear)."""
        people = iter(humans)
        return [
            next(people)
            if spec.kind == HUMAN
            else KeepingClear(self.opponent(spec, role=_chaser_role(i)), self.settings)
            for i, spec in enumerate(specs)
        ]

    def chasers(self, specs: tuple[OpponentSpec, ...]) -> list[Driver]:
        """The simulated chasers of a race, each with its own tracker ('opponent', 'opponent2', ...)
        and the collision check against the other chasers (``KeepingClear``)."""
        return [
            KeepingClear(self.opponent(spec, role=_chaser_role(i)), self.settings)
            for i, spec in enumerate(specs)
        ]


def _chaser_role(index: int) -> str:
    """The tracker role of the race's chaser ``index`` (0-based): 'opponent', 'opponent2', ..."""
    return "opponent" if index == 0 else f"opponent{index + 1}"
