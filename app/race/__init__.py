"""The race world: two robots on a straight track, one ``Trial`` stepped by dt."""

from app.race.trial import OUTCOMES, StepRecord, Trial, TrialResult, initial_states

__all__ = ["OUTCOMES", "StepRecord", "Trial", "TrialResult", "initial_states"]
