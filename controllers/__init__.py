"""RaceLab's controllers: the paper's level-K overtake-blocking controller and its opponents.

Plain numpy and CasADi; no I/O, no web or GUI imports, so it can be used from a notebook.
"""

from controllers.config import Settings, SettingsError
from controllers.ego import EgoController, EgoDecision
from controllers.human import HumanInput, InputScript
from controllers.kinematics import RobotState
from controllers.levelk import Game, play, solve_levels
from controllers.opponents import (
    GreedyOpponent,
    HumanOpponent,
    LevelKOpponent,
    RandomOpponent,
    ScriptedOpponent,
)
from controllers.players import Action, Driver, Observation
from controllers.trajectories import CandidateLibrary, Trajectory, tracking_reference

__all__ = [
    "Action",
    "CandidateLibrary",
    "Driver",
    "EgoController",
    "EgoDecision",
    "Game",
    "GreedyOpponent",
    "HumanInput",
    "HumanOpponent",
    "InputScript",
    "LevelKOpponent",
    "Observation",
    "RandomOpponent",
    "RobotState",
    "ScriptedOpponent",
    "Settings",
    "SettingsError",
    "Trajectory",
    "play",
    "solve_levels",
    "tracking_reference",
]
