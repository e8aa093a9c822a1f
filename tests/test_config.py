import pytest
from conftest import REPO

from avoidcli.config import Config, ConfigError, dump_config, load_config, to_dict


def test_quick_yaml_is_the_builtin_default():
    # configs/quick.yaml spells out the defaults: the two must not drift apart.
    assert to_dict(load_config(REPO / "configs" / "quick.yaml")) == to_dict(Config())


def test_demo_yaml_is_the_quick_config_with_the_lever_chosen_for_time():
    # make demo's recipe is ablations/speed.yaml's leaner lever over the quick config, nothing else
    from avoidcli.experiments.ablation_file import load_ablation

    lean = next(lv for lv in load_ablation(REPO / "ablations" / "speed.yaml").levers if lv.name == "leaner")
    demo = to_dict(load_config(REPO / "configs" / "demo.yaml"))
    assert demo == to_dict(load_config(REPO / "configs" / "quick.yaml", lean.overrides))
    assert demo != to_dict(Config())  # it is not the built-in default: that stays quick.yaml's


def test_unknown_key_names_the_closest_valid_key(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("sim:\n  sped_mps: 3\n")
    with pytest.raises(ConfigError, match=r"c.yaml: unknown config key 'sim.sped_mps'; did you mean 'sim.speed_mps'"):
        load_config(p)


def test_wrong_type_names_the_field(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("record:\n  episodes: many\n")
    with pytest.raises(ConfigError, match=r"field 'record.episodes' must be an integer"):
        load_config(p)


def test_invalid_yaml_names_the_line(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("sim:\n  speed_mps: [1,\n")
    with pytest.raises(ConfigError, match=r"c.yaml: line \d+"):
        load_config(p)


def test_set_overrides_nested_fields_and_keeps_section_defaults():
    cfg = load_config(None, ["gen_world.test.obstacle_density=2.5", "sim.camera.width=48"])
    assert cfg.gen_world.test.obstacle_density == 2.5
    assert cfg.gen_world.test.length_m == Config().gen_world.test.length_m  # not the train default
    assert cfg.sim.camera.width == 48


def test_a_number_in_exponent_form_is_a_number_from_set_and_from_yaml(tmp_path):
    """PyYAML reads 1e-4 (no dot) as a string; a float field takes it as the number it is, and nothing else."""
    assert load_config(None, ["train.lr=1e-4"]).train.lr == pytest.approx(1e-4)
    p = tmp_path / "c.yaml"
    p.write_text("train:\n  lr: 3E-4\n")
    assert load_config(p).train.lr == pytest.approx(3e-4)
    with pytest.raises(ConfigError, match="train.lr' must be a number, got '1e-x'"):
        load_config(None, ["train.lr=1e-x"])
    with pytest.raises(ConfigError, match="record.episodes' must be an integer"):
        load_config(None, ["record.episodes=1e3"])  # an integer field stays strict


def test_validation_message_says_how_to_fix():
    with pytest.raises(ConfigError, match="heading_step_deg"):
        load_config(None, ["sim.heading_step_deg=90", "sim.heading_limit_deg=45"])


def test_dump_round_trips(tmp_path):
    cfg = load_config(None, ["record.episodes=7"])
    p = tmp_path / "c.yaml"
    p.write_text(dump_config(cfg))
    assert to_dict(load_config(p)) == to_dict(cfg)


def test_every_field_is_explained_and_docs_config_md_is_current():
    import dataclasses

    from avoidcli.config import config_markdown, explain

    rows = explain(Config())
    assert rows and all(r["doc"] for r in rows), [r["field"] for r in rows if not r["doc"]]
    from avoidcli.config.explain import CONFIG_PAGES

    for page in CONFIG_PAGES:
        assert (REPO / "docs" / page).read_text() == config_markdown(page), (
            f"docs/{page} is stale: avoid config --explain --markdown --page {page} > docs/{page}"
        )
    # every field stands on one page: a section named on no page lands on the last
    fields = [line for page in CONFIG_PAGES for line in config_markdown(page).splitlines() if line.startswith("| `")]
    assert len(fields) == len(rows) and len(set(fields)) == len(rows)

    def leaves(obj) -> int:  # nested sections (train.photometric) count by their own fields
        return sum(
            leaves(getattr(obj, f.name)) if dataclasses.is_dataclass(getattr(obj, f.name)) else 1
            for f in dataclasses.fields(obj)
        )

    assert len(explain(Config(), "train")) == leaves(Config().train)


def test_config_explain_prints_the_documented_fields(monkeypatch):
    from typer.testing import CliRunner

    from avoidcli.cli import app

    r = CliRunner().invoke(app, ["config", "--explain", "train", "--set", "train.lr=0.01"], env={"COLUMNS": "300"})
    assert r.exit_code == 0, r.output
    for text in (
        "train.lr",
        "Adam, as in the paper",
        "0.001",
        "0.01",
        "train.class_weights",
        "clips per training step",
    ):
        assert text in r.output, text
    assert "sim.speed_mps" not in r.output
    bad = CliRunner().invoke(app, ["config", "--explain", "trian"])
    assert bad.exit_code == 1 and "no such config section; did you mean 'train'?" in bad.stderr


def test_a_config_names_its_base_and_says_only_what_it_changes(tmp_path):
    from avoidcli.config import to_dict

    # the shipped default's recipe is the quick config with its DAgger schedule
    recipe = load_config(REPO / "configs" / "default.yaml")
    quick = load_config(REPO / "configs" / "quick.yaml", ["dagger.rounds=4", "dagger.epochs=2"])
    assert {**to_dict(recipe), "run_dir": ""} == {**to_dict(quick), "run_dir": ""}
    assert recipe.run_dir != quick.run_dir  # its own folder, not make demo's
    # a mapping merges section by section, over a base of a base; --set goes over all of them
    (tmp_path / "a.yaml").write_text("train:\n  lr: 0.002\n  epochs: 3\nsim:\n  speed_mps: 3.0\n")
    (tmp_path / "b.yaml").write_text("base: a.yaml\ntrain:\n  epochs: 5\n")
    (tmp_path / "c.yaml").write_text("base: b.yaml\nsim: {speed_mps: 2.5}\n")
    c = load_config(tmp_path / "c.yaml", ["train.lr=0.001"])
    assert (c.train.epochs, c.train.lr, c.sim.speed_mps) == (5, 0.001, 2.5)
    for text, message in (
        ("base: c.yaml\n", "leads back to itself"),
        ("base: nowhere.yaml\n", "nowhere.yaml: config file not found"),
        ("base: 3\n", "field 'base' must name a config file"),
    ):
        (tmp_path / "a.yaml").write_text(text)
        with pytest.raises(ConfigError, match=message) as e:
            load_config(tmp_path / "c.yaml")
        assert "\n" not in str(e.value)
