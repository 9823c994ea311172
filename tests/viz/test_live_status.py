"""What the live view reports per participant: its own 3D view's best health, and its observers."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from app.viz.live import _observers, _view_state


@dataclass
class _Client:
    """A client's role and the health it answers (as ``ClientView.health`` would)."""

    role: str
    state: str

    def health(self, now_s: float) -> str:
        return self.state


@pytest.mark.parametrize(
    ("clients", "expected"),
    [
        ([], "none"),
        ([("observer", "drawing")], "none"),  # an observer is not the participant's view
        ([("participant", "paired")], "paired"),
        ([("participant", "paired"), ("participant", "frozen")], "frozen"),
        ([("participant", "frozen"), ("participant", "drawing"), ("participant", "paired")], "drawing"),
        ([("participant", "frozen"), ("observer", "drawing")], "frozen"),
    ],
)
def test_the_view_state_is_the_best_of_the_participants_clients(clients, expected):
    assert _view_state([_Client(*c) for c in clients], 0.0) == expected


def test_observers_are_the_experimenters_clients():
    clients = [
        _Client("observer", "drawing"),
        _Client("participant", "drawing"),
        _Client("observer", "paired"),
    ]
    assert _observers(clients) == 2
    assert _observers([]) == 0
