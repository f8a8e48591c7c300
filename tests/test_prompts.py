import json
from collections import Counter

import pytest

import uavtrack
from uavtrack import cli
from uavtrack.benchmark.prompts import ZERO_SHOT_TABLE, parse_base
from uavtrack.benchmark.suites import build_suite
from uavtrack.errors import InvalidParameterError


def test_vocabulary_has_176_instructions_split_136_40():
    seen, zero = uavtrack.seen_prompts(), uavtrack.zero_shot_prompts()
    assert len(seen) == 136 and len({p.text for p in seen}) == 136
    assert len(zero) == 40 and len(uavtrack.all_prompts()) == 176
    assert Counter(p.group for p in zero) == {"verb": 14, "object": 17, "distance": 9}
    seen_texts = {p.text for p in seen}
    assert all(p.base in seen_texts for p in zero)
    assert not seen_texts & {p.text for p in zero}


def test_zero_shot_prompts_are_the_papers_verbatim():
    zero = uavtrack.zero_shot_prompts()
    assert zero[0].text == "Focus on the child male pedestrian at a long distance."
    assert zero[17].text == "Track the little girl at a long distance."
    assert zero[-1].text == "Track the white vehicle nearby."
    assert zero[-1].base == "Track the white vehicle at a suitable distance."
    # The table repeats one row; we keep it, as printed.
    assert Counter(t for _, _, t in ZERO_SHOT_TABLE).most_common(1)[0] == (
        "Track the dark red automobile at a suitable distance.",
        2,
    )


def test_seen_prompts_follow_the_grammar():
    for p in uavtrack.seen_prompts():
        assert parse_base(p.text) == (p.phrase, p.distance)
    phrases = {p.phrase for p in uavtrack.seen_prompts()}
    for want in ("red bicycle", "dark gray motorcycle", "light gray vehicle", "boy"):
        assert (want in phrases) == (want != "boy")
    assert {"adult female pedestrian", "teenager male pedestrian", "pedestrian"} <= phrases
    # Plain class names are never close (as in the paper's table).
    assert not [
        p for p in uavtrack.seen_prompts() if p.phrase == "vehicle" and p.distance == "close"
    ]
    with pytest.raises(InvalidParameterError, match="expected 'Track the"):
        parse_base("Follow the car.")


def test_zero_shot_suite_targets_match_their_base_prompt():
    suite = build_suite("zero-shot", episodes_per_cell=1)
    assert len(suite) == 40
    assert suite == build_suite("zero-shot", episodes_per_cell=1)
    for ep, prompt in zip(suite, uavtrack.zero_shot_prompts(), strict=True):
        assert ep.instruction == prompt.text and ep.group == prompt.group
        assert (ep.spec["target_type"], ep.spec["distance"]) == (
            prompt.target_type,
            prompt.distance,
        )
        world = uavtrack._core.World(json.dumps(ep.spec))
        actor = json.loads(world.actor_attributes_json())[world.target_index]
        if prompt.phrase not in ("vehicle", "pedestrian"):
            assert ep.spec["phrase"] == prompt.phrase
            assert actor["phrase"] == prompt.phrase


def test_suites_filter_and_count():
    assert len(build_suite("seen", quick=True)) == 12
    assert {e.spec["town"] for e in build_suite("seen", quick=True)} == set(uavtrack.SEEN_TOWNS)
    unseen = build_suite("unseen", targets=["pedestrian"], distances=["far"], episodes_per_cell=3)
    # The cell (pedestrian, far) is the suite's sixth: its episodes start at the third town.
    assert [e.spec["town"] for e in unseen] == ["Town04", "Town01", "Town03"]
    z = build_suite("zero-shot", targets=["vehicle"], distances=["close"], episodes_per_cell=2)
    assert len(z) == 2 * 2 and all(e.group == "distance" for e in z)
    with pytest.raises(InvalidParameterError, match="unknown suite"):
        build_suite("hard")
    with pytest.raises(InvalidParameterError, match="episodes_per_cell"):
        build_suite("seen", episodes_per_cell=0)


def test_cli_prompts(capsys):
    assert cli.main(["prompts"]) == 0
    out = capsys.readouterr().out
    assert "176 instructions: 136 seen, 40 zero-shot" in out
    assert "zero-shot distance vehicle    far      Track the dark red vehicle from afar." in out
    assert cli.main(["prompts", "--split", "zero-shot", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 40 and rows[1]["group"] == "verb"
