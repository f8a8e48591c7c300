import csv
import json

import numpy as np
import pytest
from PIL import Image

import uavtrack
from uavtrack import OnnxPolicy, cli, testing
from uavtrack.benchmark.harness import noise_rng
from uavtrack.benchmark.suites import build_suite
from uavtrack.errors import (
    InvalidParameterError,
    PolicyContractError,
    PolicyLoadError,
    PolicyRuntimeError,
    RunExistsError,
)

# Two short episodes keep the harness tests fast; the full suites run in the slow tests.
SMALL = {"targets": ["vehicle", "pedestrian"], "distances": ["close"], "episodes_per_cell": 1}


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    d = tmp_path_factory.mktemp("models")
    return {
        "constant": testing.constant_policy(d / "constant.onnx", noise=True, target_pose=True),
        "velocity": testing.velocity_policy(d / "velocity.onnx"),
        "nan": testing.constant_policy(d / "nan.onnx", name="nan", defects=["nan"]),
        "raises": testing.broken_policy(d / "raises.onnx", "raises"),
        "dir": d,
    }


def _strip(episodes):
    return [{k: v for k, v in e.items() if k != "wall_s"} for e in episodes]


def test_expert_through_the_harness_equals_the_worlds_own_loop(tmp_path):
    res = uavtrack.evaluate("expert", "seen", out=tmp_path, progress=False, **SMALL)
    specs = [e.spec for e in build_suite("seen", **SMALL)]
    own = uavtrack.run_builtin(specs, "expert")
    assert len(res.episodes) == len(own) == 2
    for mine, theirs in zip(res.episodes, own, strict=True):
        assert {k: mine[k] for k in theirs} == theirs
    assert res.sr == 1.0


def test_onnx_policy_run_writes_episodes_summary_and_tables(tmp_path, models):
    res = uavtrack.evaluate(models["constant"], "seen", out=tmp_path, progress=False, **SMALL)
    run = tmp_path / "constant-seen"
    assert res.run_dir == run
    lines = (run / "episodes.jsonl").read_text().splitlines()
    assert len(lines) == 2 and json.loads(lines[0])["key"] == "seen/Town02/vehicle/close/0000"
    assert all("target_pose_mae" in e for e in res.episodes)
    summary = json.loads((run / "summary.json").read_text())
    assert summary["finished"] == summary["total"] == 2 and summary["complete"]
    lat = summary["latency"]
    assert lat["steps"] == sum(e["steps"] for e in res.episodes) - lat["warmup"]
    assert 0 < lat["inference"]["mean_s"] <= lat["step"]["mean_s"]
    for name in ("seen_overall", "latency", "town_Town02"):
        for ext in ("md", "csv", "tex"):
            assert (run / "tables" / f"{name}.{ext}").stat().st_size > 0
    rows = list(csv.DictReader((run / "tables" / "seen_overall.csv").open()))
    assert [r["target"] for r in rows] == ["vehicle", "pedestrian"]
    assert float(rows[0]["close_atf"]) == res.summary["by_cell"]["vehicle/close"]["atf"]
    assert "\\toprule" in (run / "tables" / "latency.tex").read_text()
    for png in ("cells.png", "latency.png"):
        assert Image.open(run / "plots" / png).size[0] == 900


def test_videos_record_what_the_policy_saw(tmp_path, models):
    res = uavtrack.evaluate(models["constant"], out=tmp_path, videos=1, progress=False, **SMALL)
    gifs = sorted((res.run_dir / "videos").glob("*.gif"))
    assert [g.name for g in gifs] == ["seen_Town02_vehicle_close_0000.gif"]
    assert Image.open(gifs[0]).n_frames == res.episodes[0]["steps"] + 1
    with pytest.raises(InvalidParameterError, match="latency mode"):
        uavtrack.evaluate("expert", out=tmp_path, videos=1, batch=2, progress=False, **SMALL)


@pytest.mark.parametrize("batch", [1, 2])
def test_each_step_splits_into_inputs_call_and_world(tmp_path, models, batch):
    # The three timers are disjoint spans of one step: the call and the world's step never
    # overlap, and the step also spends time assembling the inputs.
    uavtrack.evaluate(
        models["constant"], out=tmp_path, run="t", progress=False, batch=batch, **SMALL
    )
    for line in (tmp_path / "t" / "latency.jsonl").read_text().splitlines():
        timing = json.loads(line)
        steps = zip(timing["inference_ns"], timing["world_ns"], timing["step_ns"], strict=True)
        for inference, world, step in steps:
            assert 0 < inference and 0 < world and inference + world < step


def test_runs_are_reproducible_and_batch_mode_gives_the_same_scores(tmp_path, models):
    a = uavtrack.evaluate(models["constant"], out=tmp_path, run="a", progress=False, **SMALL)
    b = uavtrack.evaluate(models["constant"], out=tmp_path, run="b", progress=False, **SMALL)
    c = uavtrack.evaluate(
        models["constant"], out=tmp_path, run="c", progress=False, batch=2, **SMALL
    )
    assert _strip(a.episodes) == _strip(b.episodes) == _strip(c.episodes)
    assert c.summary["latency"]["batch"] == 2 and c.summary["throughput"]["batch"] == 2
    e = uavtrack.evaluate("expert", out=tmp_path, run="e", batch=2, progress=False, **SMALL)
    f = uavtrack.evaluate("expert", out=tmp_path, run="f", progress=False, **SMALL)
    assert _strip(e.episodes) == _strip(f.episodes)


def test_the_velocity_policy_reads_state(models):
    p = OnnxPolicy(models["velocity"])
    state = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 2.0, 0.5, 0.1]], np.float32)
    batch = uavtrack.PolicyBatch(
        state=state,
        instructions=("Track the red bicycle at a long distance.", "Track the man."),
        keys=("a", "b"),
        steps=np.zeros(2, np.int64),
        images=np.zeros((2, 4, 224, 224, 3), np.uint8),
    )
    actions, pose = p.run(batch)
    assert actions.shape == (2, 25, 4) and pose is None
    np.testing.assert_allclose(actions[0, 24], [1.0, 0.0, 0.0, 0.0], rtol=1e-6)
    np.testing.assert_allclose(actions[1, 0], state[1] * 0.04, rtol=1e-6)


def test_tokens_use_the_models_tokenizer(models):
    p = OnnxPolicy(models["constant"])
    ids, mask = p.tokenize("Track the red bicycle at a long distance.")
    assert ids.dtype == np.int64 and len(ids) == 9 and mask.sum() == 9
    unk, _ = p.tokenize("Track the purple unicorn.")
    assert 1 in unk  # [UNK]


def test_noise_is_seeded_by_the_episode():
    a = noise_rng(7).standard_normal((25, 4), np.float32)
    b = noise_rng(7).standard_normal((25, 4), np.float32)
    c = noise_rng(8).standard_normal((25, 4), np.float32)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


@pytest.mark.parametrize(
    ("defect", "message"),
    [
        ("missing-input", "missing input 'instruction_mask'"),
        ("unexpected-input", "unexpected input 'depth'"),
        ("wrong-dtype", "input 'state' has type tensor(double); expected tensor(float)"),
        ("channels-first", "input 'images' has shape [B, 4, 3, 224, 224]"),
        ("fixed-batch", "fixed batch dimension 1"),
        ("missing-output", "missing output 'actions'"),
        ("wrong-output-shape", "output 'actions' has shape [B, 4, 25]"),
        ("no-metadata", "missing metadata 'uavtrack.tokenizer'"),
        ("wrong-contract", "'uavtrack.contract' is '0'"),
        ("bad-tokenizer", "is not a tokenizers JSON"),
        ("unencodable-tokenizer", "loads but cannot encode the instruction"),
        ("zero-token-length", "'instruction_ids' has a fixed length 0"),
    ],
)
def test_each_contract_violation_is_named(tmp_path, defect, message):
    path = testing.broken_policy(tmp_path / f"{defect}.onnx", defect)
    with pytest.raises(PolicyContractError) as info:
        OnnxPolicy(path)
    assert message in str(info.value)
    assert len(info.value.problems) >= 1


def test_all_violations_are_reported_at_once(tmp_path):
    defects = ["wrong-dtype", "missing-output", "no-metadata", "unexpected-input"]
    path = testing.broken_policy(tmp_path / "many.onnx", defects)
    with pytest.raises(PolicyContractError) as info:
        OnnxPolicy(path)
    text = str(info.value)
    for part in ("tensor(double)", "missing output 'actions'", "uavtrack.contract", "'depth'"):
        assert part in text
    assert len(info.value.problems) == 5


def test_missing_and_non_onnx_files(tmp_path):
    with pytest.raises(PolicyLoadError, match="is not a file"):
        OnnxPolicy(tmp_path / "nope.onnx")
    junk = tmp_path / "junk.onnx"
    junk.write_text("definitely not protobuf")
    with pytest.raises(PolicyLoadError, match="is not a loadable ONNX model"):
        OnnxPolicy(junk)
    with pytest.raises(PolicyLoadError, match="not available"):
        OnnxPolicy(junk, device=["NoSuchExecutionProvider"])


def test_nan_outputs_are_invalid_control_and_the_run_goes_on(tmp_path, models):
    res = uavtrack.evaluate(models["nan"], out=tmp_path, progress=False, **SMALL)
    assert len(res.episodes) == 2
    for e in res.episodes:
        assert e["invalid_controls"] == e["steps"] and e["tracked_steps"] == 0
        assert not e["success"] and e["termination"] == "lost"


def test_a_model_that_raises_stops_with_a_clear_error(tmp_path, models):
    with pytest.raises(
        PolicyRuntimeError, match=r"raised in session.run.*episode seen/Town02/vehicle/close/0000"
    ):
        uavtrack.evaluate(models["raises"], out=tmp_path, progress=False, **SMALL)
    summary = json.loads((tmp_path / "broken-seen" / "summary.json").read_text())
    assert summary["finished"] == 0 and not summary["complete"]


class _FailAfter:
    """Wraps a session so that session.run raises after `n` calls (a crash mid-run)."""

    def __init__(self, session, n):
        self.session, self.n = session, n

    def run(self, *args, **kwargs):
        self.n -= 1
        if self.n < 0:
            raise RuntimeError("simulated crash")
        return self.session.run(*args, **kwargs)


def test_resume_never_loses_or_reruns_a_finished_episode(tmp_path, models):
    small = {"targets": ["vehicle"], "distances": ["close", "suitable", "far"]}
    small["episodes_per_cell"] = 1
    fresh = uavtrack.evaluate(
        models["velocity"], out=tmp_path, run="fresh", progress=False, **small
    )
    crashing = OnnxPolicy(models["velocity"])
    first_steps = fresh.episodes[0]["steps"]
    crashing.session = _FailAfter(crashing.session, first_steps + 3)
    with pytest.raises(PolicyRuntimeError, match="simulated crash"):
        uavtrack.evaluate(crashing, out=tmp_path, run="r", progress=False, **small)
    path = tmp_path / "r" / "episodes.jsonl"
    kept = path.read_text().splitlines()
    assert len(kept) == 1
    with path.open("a") as f:  # a line cut short by a kill
        f.write('{"key": "seen/000')
    with pytest.raises(RunExistsError, match="--resume"):
        uavtrack.evaluate(models["velocity"], out=tmp_path, run="r", progress=False, **small)
    with pytest.raises(RunExistsError, match="suite differs"):
        uavtrack.evaluate(
            models["velocity"],
            "unseen",
            out=tmp_path,
            run="r",
            resume=True,
            progress=False,
            **small,
        )
    other = testing.velocity_policy(tmp_path / "other.onnx", noise=True)
    with pytest.raises(RunExistsError, match="it evaluated"):
        uavtrack.evaluate(other, out=tmp_path, run="r", resume=True, progress=False, **small)
    done = uavtrack.evaluate(
        models["velocity"], out=tmp_path, run="r", resume=True, progress=False, **small
    )
    lines = path.read_text().splitlines()
    assert len(lines) == 3 and lines[0] == kept[0]
    assert done.summary["throughput"]["episodes"] == 2
    assert _strip(done.episodes) == _strip(fresh.episodes)


def test_resume_refuses_a_changed_model_at_the_same_path(tmp_path, models):
    path = tmp_path / "model.onnx"
    path.write_bytes(models["velocity"].read_bytes())
    uavtrack.evaluate(path, out=tmp_path, run="s", progress=False, **SMALL)
    path.write_bytes(models["constant"].read_bytes())
    with pytest.raises(RunExistsError, match="a different model file"):
        uavtrack.evaluate(path, out=tmp_path, run="s", resume=True, progress=False, **SMALL)


def test_prompt_sensitivity_normalises_within_each_town():
    spec = uavtrack.sample_spec("Town02", seed=1, target_type="vehicle", distance="close")
    template = uavtrack.run_builtin([spec], "hover")[0]

    def eps(town, group, target, tracked, success):
        e = dict(template, town=town, group=group, target_type=target)
        return e | {"tracked_steps": tracked, "success": success}

    episodes = [
        eps("A", "object", "vehicle", 100, True),
        eps("A", "verb", "vehicle", 200, True),
        eps("A", "distance", "vehicle", 300, False),
        eps("B", "object", "vehicle", 50, False),
        eps("B", "verb", "vehicle", 50, True),
        eps("B", "distance", "vehicle", 200, True),
    ]
    summary = uavtrack.summarize(episodes)
    sens = summary["prompt_sensitivity"]["vehicle"]
    assert sens["atf"]["normalised"] == {"object": 1.0, "verb": 1.5, "distance": 3.5}
    assert sens["atf"]["towns"] == ["A", "B"]
    # SR: town A's lowest is 0 and town B's too, so neither can be normalised.
    assert sens["sr"]["towns"] == [] and sens["sr"]["normalised"]["verb"] is None
    assert summary["prompt_sensitivity"]["pedestrian"]["atf"]["towns"] == []
    assert summary["by_group"]["verb/vehicle"]["episodes"] == 2
    # Without groups (the seen and unseen suites) neither key is there.
    plain = uavtrack.summarize([dict(e, group=None) for e in episodes])
    assert "by_group" not in plain and "prompt_sensitivity" not in plain


def test_zero_shot_run_has_group_and_sensitivity_tables(tmp_path):
    res = uavtrack.evaluate(
        "expert",
        "zero-shot",
        out=tmp_path,
        progress=False,
        episodes_per_cell=5,
        towns=["Town05"],
        distances=["close"],
    )
    # The three close zero-shot prompts, each with 5 episodes over the 5 seen towns: one each
    # in Town05.
    assert len(res.episodes) == 3
    names = {t.name for t in res.tables()}
    assert {"zero-shot_overall", "zero_shot_groups", "prompt_sensitivity"} <= names
    assert set(res.summary["by_group"]) == {"distance/vehicle", "distance/pedestrian"}


def test_cli_evaluate_report_and_bad_input(tmp_path, models, capsys):
    args = ["--targets", "vehicle", "--distances", "close", "--episodes-per-cell", "1"]
    small_cli = {"targets": ["vehicle"], "distances": ["close"], "episodes_per_cell": 1}
    base = ["evaluate", "--out", str(tmp_path), "--no-progress", *args]
    assert cli.main([*base[:1], str(models["constant"]), *base[1:]]) == 0
    assert cli.main([*base[:1], "hover", *base[1:]]) == 0
    out = capsys.readouterr().out
    assert "constant on seen: 1/1 episodes" in out and "Inference efficiency" in out
    api = uavtrack.evaluate(models["constant"], out=tmp_path / "api", progress=False, **small_cli)
    from_cli = uavtrack.EvaluationResults.load(tmp_path / "constant-seen")
    assert _strip(api.episodes) == _strip(from_cli.episodes)
    assert api.summary["by_cell"] == from_cli.summary["by_cell"]
    code = cli.main(["report", str(tmp_path / "constant-seen"), str(tmp_path / "hover-seen")])
    out = capsys.readouterr().out
    assert code == 0 and "| constant | Veh. / Ped. |" in out and "| hover | Veh. / Ped. |" in out
    broken = testing.broken_policy(tmp_path / "b.onnx", ["fixed-batch", "no-metadata"])
    assert cli.main(["evaluate", str(broken), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "does not follow the uavtrack policy contract v1" in err and "fixed batch" in err
    assert cli.main(["evaluate", str(tmp_path / "missing.onnx")]) == 2
    assert cli.main([*base[:1], str(models["raises"]), *base[1:]]) == 1
    assert "--resume" in capsys.readouterr().err
    assert cli.main(["report", str(tmp_path)]) == 2


@pytest.mark.slow
def test_acceptance_expert_quick_suites(tmp_path):
    for suite in ("seen", "unseen", "zero-shot"):
        res = uavtrack.evaluate("expert", suite, quick=True, out=tmp_path, progress=False)
        assert res.summary["complete"] and res.sr >= 0.9, (suite, res.sr)
    hover = uavtrack.evaluate("hover", quick=True, out=tmp_path, progress=False)
    assert hover.sr == 0.0


def test_report_sets_the_papers_numbers_beside_a_run(tmp_path, capsys):
    uavtrack.evaluate("hover", out=tmp_path, progress=False, **SMALL)
    assert (
        cli.main(["report", str(tmp_path / "hover-seen"), "--paper", "--out", str(tmp_path / "r")])
        == 0
    )
    out = capsys.readouterr().out
    row = "| UAV-Track VLA (paper) | Veh. / Ped. | 98.47 / 203.93 | 12.73 / 31.82 |"
    assert row in out and "| hover | Veh. / Ped. |" in out
    assert "| UAV-Track VLA (paper, latency) | inference | 57.100 |" in out
    assert "Unseen" not in out  # only the suites of the runs given
    assert (tmp_path / "r" / "seen_overall.tex").is_file()


def test_add_metadata_makes_an_export_compliant_and_self_contained(tmp_path):
    import onnx

    from uavtrack.benchmark.contract import add_metadata, word_level_tokenizer

    bare = testing.broken_policy(tmp_path / "bare.onnx", "no-metadata")
    exported = tmp_path / "exported.onnx"  # as torch.onnx.export leaves it: weights in a side file
    model = onnx.load(bare)
    for i, t in enumerate(model.graph.initializer):  # raw bytes, which external data needs
        model.graph.initializer[i].CopyFrom(
            onnx.numpy_helper.from_array(onnx.numpy_helper.to_array(t), t.name)
        )
    onnx.save(model, exported, save_as_external_data=True, size_threshold=0,
              location="exported.onnx.data")  # fmt: skip
    assert (tmp_path / "exported.onnx.data").is_file()
    add_metadata(exported, word_level_tokenizer(), name="exported")
    (tmp_path / "exported.onnx.data").unlink()
    p = OnnxPolicy(exported)
    assert p.name == "exported" and p.tokenize("Track the man at a suitable distance.")[0].size == 8
