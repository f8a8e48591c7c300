"""The model's configuration files (no torch needed) and the torch boundary of the package."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from uavtrack.model import Config, ConfigError, load_config
from uavtrack.model.configuration import config_from_dict

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = sorted((ROOT / "configs").glob("*.toml"))


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_every_shipped_config_loads(path):
    config = load_config(path)
    assert config.name
    assert config.train.batch_size % config.train.micro_batch == 0


def test_ablation_configs_switch_one_thing_each():
    reference = load_config(ROOT / "configs" / "vla.toml")
    base = reference.model
    assert base == type(base)()  # the shipped config is the defaults
    switches = {
        "ablation-no-aux-head.toml": ("aux_head", False),
        "ablation-no-temporal-compression.toml": ("temporal_compression", False),
        "ablation-no-language.toml": ("language", False),
        "vla-minilm-text.toml": ("text_encoder", "minilm"),
    }
    # The ablations (and the MiniLM variant) start from the recipe on the procedural towns'
    # collection, where they were tried; the recipe is otherwise the same.
    procedural = load_config(ROOT / "configs" / "vla-procedural.toml")
    assert procedural.model == base
    assert procedural.train.datasets != reference.train.datasets
    assert vars(procedural.train) | {"datasets": None} == vars(reference.train) | {"datasets": None}
    for name, (key, value) in switches.items():
        config = load_config(ROOT / "configs" / name)
        assert getattr(config.model, key) == value
        others = {k: v for k, v in vars(config.model).items() if k != key}
        assert others == {k: v for k, v in vars(base).items() if k != key}, name
        assert config.train == procedural.train, name


def test_a_config_starts_from_its_base_key_by_key(tmp_path):
    (tmp_path / "a.toml").write_text(
        'name = "a"\nseed = 3\n[model]\nhidden = 64\nheads = 2\n[train]\nsteps = 9\n'
    )
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "b.toml").write_text('base = "../a.toml"\nname = "b"\n[model]\nheads = 4\n')
    c = load_config(tmp_path / "sub" / "b.toml")
    assert (c.name, c.seed, c.model.hidden, c.model.heads, c.train.steps) == ("b", 3, 64, 4, 9)


def test_a_base_that_is_missing_or_circular_is_named(tmp_path):
    (tmp_path / "a.toml").write_text('base = "b.toml"\n')
    with pytest.raises(ConfigError, match="b.toml.*does not exist"):
        load_config(tmp_path / "a.toml")
    (tmp_path / "b.toml").write_text('base = "a.toml"\n')
    with pytest.raises(ConfigError, match="comes back to itself"):
        load_config(tmp_path / "a.toml")
    (tmp_path / "c.toml").write_text("base = 3\n")
    with pytest.raises(ConfigError, match="expected a config file name"):
        load_config(tmp_path / "c.toml")


def test_defaults_follow_the_paper():
    c = Config()
    assert (c.train.lr, c.train.min_lr, c.train.grad_clip) == (1.2e-4, 1e-6, 0.8)
    assert (c.train.ema_decay, c.train.batch_size) == (0.999, 64)
    assert (c.train.pos_weight, c.train.flow_weight) == (2.0, 0.1)
    assert c.train.warmup_fraction == pytest.approx(2000 / 37000)
    assert (c.model.compression_ratio, c.model.euler_steps) == (4, 10)


def test_relative_datasets_resolve_against_the_config_file(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text('[train]\ndatasets = ["data/a", "/abs/b"]\n')
    assert load_config(f).dataset_paths() == [tmp_path / "data/a", Path("/abs/b")]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[model]\nimage_sise = 112\n", "unknown key model.'image_sise'"),
        ("[model]\nimage_size = 100\n", "model.image_size is 100"),
        ('[model]\ntext_encoder = "gpt"\n', "model.text_encoder is 'gpt'; expected one of"),
        ("[model]\naux_head = 1\n", "model.aux_head is 1; expected true or false"),
        ("[model]\nhidden = 250\nheads = 4\n", "not a multiple of model.heads"),
        (
            "[model]\naux_head = false\npose_to_expert = true\n",
            "model.pose_to_expert needs model.aux_head = true",
        ),
        ('[train]\nsteps = "many"\n', "train.steps is 'many'; expected an integer"),
        ("[train]\nbatch_size = 64\nmicro_batch = 10\n", "not a multiple of train.micro_batch"),
        ("[train]\ndagger_beta = 1.5\n", "train.dagger_beta is 1.5"),
        ("[train]\nlr = 1e-4\nmin_lr = 1e-3\n", "train.min_lr is 0.001"),
        ("model = 3\n", "model is 3; expected a table"),
        ("colour = 'red'\n", "unknown key 'colour'"),
        ("[export]\ntolerance = 0\n", "export.tolerance is 0"),
    ],
)
def test_bad_configs_name_the_key_and_the_file(tmp_path, text, message):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ConfigError, match="bad.toml") as e:
        load_config(f)
    assert message in str(e.value)


def test_missing_and_broken_files(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(tmp_path / "none.toml")
    (tmp_path / "x.toml").write_text("[model\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(tmp_path / "x.toml")


def test_to_dict_round_trips():
    config = load_config(ROOT / "configs" / "smoke.toml")
    again = config_from_dict(config.to_dict(), base_dir=config.base_dir)
    assert again == config
    assert config_from_dict(Config().to_dict()) == Config()


def _run(code: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=ROOT
    )


def test_importing_the_package_and_its_config_does_not_import_torch():
    r = _run(
        "import sys, uavtrack, uavtrack.model, uavtrack.cli\n"
        "assert 'torch' not in sys.modules, 'torch was imported'\n"
    )
    assert r.returncode == 0, r.stderr


def test_train_without_torch_says_which_extra_to_install():
    # torch hidden: an import of it fails as it does where it is not installed
    code = (
        "import sys\nsys.modules['torch'] = None\nfrom uavtrack.cli import main\n"
        "sys.exit(main(['train', 'configs/smoke.toml', '--out', '/nonexistent/x']))\n"
    )
    r = _run(code, env=os.environ | {"PYTHONWARNINGS": "ignore"})
    assert r.returncode == 2, r.stderr
    assert "pip install 'uavtrack[train]'" in r.stderr


@pytest.mark.parametrize("variant", ["no-aux-head", "no-language", "no-temporal-compression"])
def test_each_ablation_export_is_its_config_trained_to_the_end(variant):
    """`make ablation-eval` evaluates the committed exports: each must be its config's model."""
    from uavtrack import OnnxPolicy

    path = ROOT / "docs" / "training" / f"uavtrack-vla-{variant}" / f"uavtrack-vla-{variant}.onnx"
    config = load_config(ROOT / "configs" / f"ablation-{variant}.toml")
    policy = OnnxPolicy(path)  # loads it under the contract, or raises
    assert policy.name == config.name
    # uavtrack.model.export.read_metadata would open a second session and needs torch.
    meta = policy.session.get_modelmeta().custom_metadata_map
    recorded = json.loads(meta["uavtrack.config"])
    assert recorded["model"] == vars(config.model)
    assert (recorded["name"], recorded["seed"]) == (config.name, config.seed)
    assert recorded["train"]["steps"] == config.train.steps
    outputs = [o.name for o in policy.session.get_outputs()]
    assert ("target_pose" in outputs) == config.model.aux_head
