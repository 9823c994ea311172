"""The instruction screens of a participant's plan: which one is due, and its safe HTML.

A protocol (``app.study.protocol``) may have a screen at the start (before the first trial),
before every block (``before_block``, the first block included, after the start screen) and at
the end (after the last trial). At plan position p (the next plan item to race) the screens are
'start' (p = 0), 'block-N' (item p opens block N, 0-based) and 'end' (p past the last item), in
that order; the first one the participant has not continued is due, and the session shows it
(phase 'instructions') instead of 'ready' or 'done' until they press Continue.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from app.study.plans import blocks_of
from app.study.protocol import Protocol, render_screen


@dataclass(frozen=True)
class Screen:
    """One instruction screen: its key ('start', 'block-N', 'end'), kind, block (0-based, for
    'block'), and its text rendered as safe HTML."""

    key: str
    kind: str
    block: int | None
    html: str


def screens_at(plan: Mapping[str, Any], protocol: Protocol | None, position: int) -> list[Screen]:
    """The instruction screens before plan item ``position`` (or after the last one), in order."""
    if protocol is None:
        return []
    items: Sequence[Mapping[str, Any]] = plan.get("trials") or []
    blocks = blocks_of(items)
    practice = sum(1 for item in items if item["practice"])
    totals = {
        "blocks": len(blocks),
        "trials": len(items),
        "practice": practice,
        "measured": len(items) - practice,
    }
    texts = protocol.instructions
    screens = []
    if position == 0 and texts.start is not None:
        screens.append(Screen("start", "start", None, render_screen(texts.start, totals)))
    if texts.before_block is not None and position < len(items):
        opened = 0
        for number, block in enumerate(blocks):
            if opened == position:
                in_practice = sum(1 for item in block if item["practice"])
                values = {
                    "block": number + 1,
                    "blocks": len(blocks),
                    "trials": len(block),
                    "practice": in_practice,
                    "measured": len(block) - in_practice,
                }
                screens.append(
                    Screen(f"block-{number}", "block", number, render_screen(texts.before_block, values))
                )
                break
            opened += len(block)
    if position >= len(items) and items and texts.end is not None:
        screens.append(Screen("end", "end", None, render_screen(texts.end, totals)))
    return screens


def due_screen(
    plan: Mapping[str, Any], protocol: Protocol | None, position: int, continued: Collection[str]
) -> Screen | None:
    """The first screen at ``position`` whose Continue the participant has not pressed, or None."""
    return next((s for s in screens_at(plan, protocol, position) if s.key not in continued), None)
