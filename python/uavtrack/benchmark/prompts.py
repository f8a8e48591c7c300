"""The 176 instructions: 136 seen prompts in the paper's grammar and its 40 zero-shot prompts.

The seen prompts come from the Rust core (``instructions.rs`` explains how the 136 are derived
from the city's attributes). The zero-shot prompts are the rows of the paper's appendix table
"Detailed Mapping of Unseen Zero-Shot Prompts against Seen Training Prompts", verbatim and in
its order, including its one repeated row ("Track the dark red automobile at a suitable
distance." appears twice under Object Changed, with the same base prompt).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from functools import cache

from .. import _core

SPLITS: tuple[str, ...] = ("seen", "zero-shot")
# The zero-shot table's substitution groups, as the core defines them (protocol.rs).
GROUPS: tuple[str, ...] = tuple(_core.protocol_constants()["SUBSTITUTION_GROUPS"])
_WORD_TO_DISTANCE = {"close": "close", "suitable": "suitable", "long": "far"}
_BASE = re.compile(r"^Track the (?P<phrase>.+) at a (?P<word>close|suitable|long) distance\.$")

# (substitution group, original base prompt (seen), unseen test prompt): the paper's table.
ZERO_SHOT_TABLE: tuple[tuple[str, str, str], ...] = (
    (
        "verb",
        "Track the child male pedestrian at a long distance.",
        "Focus on the child male pedestrian at a long distance.",
    ),
    (
        "verb",
        "Track the red bicycle at a long distance.",
        "Keep an eye on the red bicycle at a long distance.",
    ),
    ("verb", "Track the vehicle at a long distance.", "Focus on the vehicle at a long distance."),
    (
        "verb",
        "Track the child female pedestrian at a long distance.",
        "Focus on the child female pedestrian at a long distance.",
    ),
    (
        "verb",
        "Track the black motorcycle at a suitable distance.",
        "Pursue the black motorcycle at a suitable distance.",
    ),
    (
        "verb",
        "Track the orange motorcycle at a long distance.",
        "Pursue the orange motorcycle at a long distance.",
    ),
    (
        "verb",
        "Track the orange motorcycle at a suitable distance.",
        "Pursue the orange motorcycle at a suitable distance.",
    ),
    (
        "verb",
        "Track the red bicycle at a suitable distance.",
        "Focus on the red bicycle at a suitable distance.",
    ),
    (
        "verb",
        "Track the child female pedestrian at a suitable distance.",
        "Focus on the child female pedestrian at a suitable distance.",
    ),
    (
        "verb",
        "Track the child male pedestrian at a suitable distance.",
        "Keep an eye on the child male pedestrian at a suitable distance.",
    ),
    (
        "verb",
        "Track the black motorcycle at a long distance.",
        "Pursue the black motorcycle at a long distance.",
    ),
    (
        "verb",
        "Track the black vehicle at a suitable distance.",
        "Pursue the black vehicle at a suitable distance.",
    ),
    (
        "verb",
        "Track the pedestrian at a long distance.",
        "Keep an eye on the pedestrian at a long distance.",
    ),
    (
        "verb",
        "Track the adult female pedestrian at a long distance.",
        "Focus on the adult female pedestrian at a long distance.",
    ),
    (
        "object",
        "Track the black vehicle at a long distance.",
        "Track the black auto at a long distance.",
    ),
    (
        "object",
        "Track the adult male pedestrian at a long distance.",
        "Track the male adult at a long distance.",
    ),
    (
        "object",
        "Track the green motorcycle at a long distance.",
        "Track the green motorbike at a long distance.",
    ),
    (
        "object",
        "Track the child female pedestrian at a long distance.",
        "Track the little girl at a long distance.",
    ),
    (
        "object",
        "Track the black motorcycle at a long distance.",
        "Track the black motorbike at a long distance.",
    ),
    (
        "object",
        "Track the dark blue vehicle at a suitable distance.",
        "Track the dark blue auto at a suitable distance.",
    ),
    (
        "object",
        "Track the pedestrian at a suitable distance.",
        "Track the human at a suitable distance.",
    ),
    (
        "object",
        "Track the dark red vehicle at a suitable distance.",
        "Track the dark red automobile at a suitable distance.",
    ),
    (
        "object",
        "Track the blue bicycle at a long distance.",
        "Track the blue pedal cycle at a long distance.",
    ),
    (
        "object",
        "Track the pedestrian at a suitable distance.",
        "Track the walker at a suitable distance.",
    ),
    (
        "object",
        "Track the light gray vehicle at a suitable distance.",
        "Track the light gray auto at a suitable distance.",
    ),
    (
        "object",
        "Track the adult male pedestrian at a suitable distance.",
        "Track the man at a suitable distance.",
    ),
    (
        "object",
        "Track the child male pedestrian at a suitable distance.",
        "Track the boy at a suitable distance.",
    ),
    (
        "object",
        "Track the dark red vehicle at a suitable distance.",
        "Track the dark red automobile at a suitable distance.",
    ),
    (
        "object",
        "Track the red bicycle at a long distance.",
        "Track the red cycle at a long distance.",
    ),
    (
        "object",
        "Track the adult female pedestrian at a suitable distance.",
        "Track the woman at a suitable distance.",
    ),
    (
        "object",
        "Track the child male pedestrian at a long distance.",
        "Track the boy at a long distance.",
    ),
    (
        "distance",
        "Track the adult female pedestrian at a suitable distance.",
        "Track the adult female pedestrian nearby.",
    ),
    (
        "distance",
        "Track the adult male pedestrian at a close distance.",
        "Track the adult male pedestrian at a close range.",
    ),
    (
        "distance",
        "Track the orange motorcycle at a suitable distance.",
        "Track the orange motorcycle nearby.",
    ),
    (
        "distance",
        "Track the blue bicycle at a suitable distance.",
        "Track the blue bicycle nearby.",
    ),
    (
        "distance",
        "Track the black vehicle at a close distance.",
        "Track the black vehicle at a close range.",
    ),
    ("distance", "Track the red bicycle at a suitable distance.", "Track the red bicycle nearby."),
    (
        "distance",
        "Track the dark gray motorcycle at a close distance.",
        "Track the dark gray motorcycle at a close range.",
    ),
    (
        "distance",
        "Track the dark red vehicle at a long distance.",
        "Track the dark red vehicle from afar.",
    ),
    (
        "distance",
        "Track the white vehicle at a suitable distance.",
        "Track the white vehicle nearby.",
    ),
)


@dataclass(frozen=True)
class Prompt:
    """One instruction of the vocabulary.

    Attributes:
        text: The instruction the policy is given.
        split: ``"seen"`` or ``"zero-shot"``.
        group: The zero-shot substitution group (``"verb"``, ``"object"``, ``"distance"``);
            empty for seen prompts.
        target_type: ``"vehicle"`` or ``"pedestrian"``.
        phrase: The attribute phrase of the (base) prompt, as the city names its actors.
        distance: The distance category of the (base) prompt: close, suitable or far.
        base: The seen prompt it derives from (itself for a seen prompt).
    """

    text: str
    split: str
    group: str
    target_type: str
    phrase: str
    distance: str
    base: str


def parse_base(prompt: str) -> tuple[str, str]:
    """The (phrase, distance) of a base-template prompt.

    Raises:
        InvalidParameterError: `prompt` does not follow the base template.
    """
    from ..errors import InvalidParameterError

    m = _BASE.match(prompt)
    if not m:
        raise InvalidParameterError(
            f"invalid prompt {prompt!r}; expected 'Track the <attribute> at a "
            "<close|suitable|long> distance.'"
        )
    return m["phrase"], _WORD_TO_DISTANCE[m["word"]]


@cache
def seen_prompts() -> tuple[Prompt, ...]:
    """The 136 seen prompts, vehicles then pedestrians."""
    return tuple(
        Prompt(
            text=s["instruction"],
            split="seen",
            group="",
            target_type=s["target_type"],
            phrase=s["phrase"],
            distance=s["distance"],
            base=s["instruction"],
        )
        for s in json.loads(_core.seen_instructions())
    )


@cache
def zero_shot_prompts() -> tuple[Prompt, ...]:
    """The paper's 40 zero-shot prompts in the order of its table."""
    by_text = {p.text: p for p in seen_prompts()}
    out = []
    for group, base, text in ZERO_SHOT_TABLE:
        seen = by_text[base]
        out.append(
            Prompt(
                text=text,
                split="zero-shot",
                group=group,
                target_type=seen.target_type,
                phrase=seen.phrase,
                distance=seen.distance,
                base=base,
            )
        )
    return tuple(out)


def all_prompts() -> tuple[Prompt, ...]:
    """All 176 instructions: the seen prompts, then the zero-shot ones."""
    return seen_prompts() + zero_shot_prompts()
