"""Config validation: every bad value is refused with one ConfigError line that names its key(s).

The rules live in tables in socialfg/config.py (_POSITIVE, _UNIT_INTERVAL, _ORDERED, ...); these
tests walk every key of the default config, so a new key is covered without a new test.
"""
import dataclasses
import math
import re
from pathlib import Path

import pytest

import socialfg.config as config
from socialfg.config import (METHOD_NAMES, Config, GraphConfig, OfflineConfig, check_config, load_config,
                             merge_config)
from socialfg.errors import ConfigError

CONFIGS = sorted((Path(__file__).resolve().parents[1] / "configs").glob("*.toml"))


def _leaves() -> list[tuple[str, object]]:
    """(dotted key, default) of every key of the default config."""
    out = []
    cfg = Config()
    for f in dataclasses.fields(cfg):
        sub = getattr(cfg, f.name)
        if dataclasses.is_dataclass(sub):
            out += [(f"{f.name}.{g.name}", getattr(sub, g.name)) for g in dataclasses.fields(sub)]
        else:
            out.append((f.name, sub))
    return out


LEAVES = dict(_leaves())
FLOAT_KEYS = [k for k, v in LEAVES.items() if isinstance(v, float)]
NUMERIC_KEYS = [k for k, v in LEAVES.items() if isinstance(v, (int, float)) and not isinstance(v, bool)]
FINITE_KEYS = [k for k in FLOAT_KEYS if k not in config._MAY_BE_INFINITE]


def refused(overrides=None, path=None, keys=()) -> str:
    """The one-line message of the ConfigError that load_config raises; each of ``keys`` quoted in it."""
    with pytest.raises(ConfigError) as ei:
        load_config(path, overrides)
    msg = str(ei.value)
    assert "\n" not in msg, msg
    for k in keys:
        assert f"'{k}'" in msg, msg
    return msg


def toml_text(key: str, value: str) -> str:
    section, _, name = key.rpartition(".")
    return f"[{section}]\n{name} = {value}\n" if section else f"{name} = {value}\n"


# -- the defaults and the shipped files ------------------------------------------------------------


def test_defaults_pass_check_config():
    cfg = Config()
    assert check_config(cfg) is cfg


@pytest.mark.parametrize("path", CONFIGS, ids=[p.name for p in CONFIGS])
def test_shipped_configs_load(path):
    assert isinstance(load_config(path), Config)


def test_rule_tables_name_real_keys():
    """A typo in a table would silently leave a key at the default rule."""
    numeric = set(NUMERIC_KEYS)
    for table in (config._POSITIVE, config._UNIT_INTERVAL, config._AT_LEAST, config._AT_MOST, config._BELOW,
                  config._MAY_BE_NEGATIVE, config._MAY_BE_INFINITE):
        assert set(table) <= numeric, set(table) - numeric
    assert all(isinstance(LEAVES[k], str) for k in config._CHOICES)
    assert all(isinstance(LEAVES[k], tuple) for k in config._NAME_CHOICES)
    for lo, hi, _ in config._ORDERED:
        assert lo in numeric and hi in numeric
    for key, value, needed, _ in config._NEEDS_POSITIVE:
        assert value in config._CHOICES[key] and needed in numeric


# -- rule 1: finite floats -------------------------------------------------------------------------


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf], ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize("key", FINITE_KEYS)
def test_non_finite_override_is_refused(key, value):
    assert "finite" in refused({key: value}, keys=[key])


@pytest.mark.parametrize("value", ["nan", "inf"])
@pytest.mark.parametrize("key", FINITE_KEYS)
def test_non_finite_toml_is_refused(tmp_path, key, value):
    p = tmp_path / "c.toml"
    p.write_text(toml_text(key, value))
    msg = refused(path=p, keys=[key])
    assert "finite" in msg and str(p) in msg


def test_too_large_int_for_a_float_is_refused():
    assert "finite" in refused({"sensing.fov_deg": 10**400}, keys=["sensing.fov_deg"])


# -- rule 2: ranges --------------------------------------------------------------------------------


@pytest.mark.parametrize("key", NUMERIC_KEYS)
def test_minus_five_is_refused_unless_allowed(key):
    if key in config._MAY_BE_NEGATIVE:
        load_config(None, {key: -5})
    else:
        refused({key: -5}, keys=[key])


def test_seed_minus_one():
    assert refused({"seed": -1}) == "config key 'seed': expected an integer >= 0, found -1"


def test_seed_minus_one_on_the_command_line(capsys, tmp_path):
    from socialfg.cli import main

    assert main(["evaluate", "--data", str(tmp_path / "none.txt"), "--seed", "-1", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "socialfg: error: config key 'seed': expected an integer >= 0, found -1"


@pytest.mark.parametrize("key,value,match", [
    ("imputation.max_virtual", -5, "expected an integer >= 0"),
    ("sensing.n_rays", 0, "expected an integer >= 1"),
    ("evaluation.robots", 0, "expected an integer >= 1"),
    ("tracking.meas_noise_std_m", 0.0, "expected > 0"),
    ("data.train_fraction", 1.0, r"in \(0, 1\)"),
    ("data.train_fraction", 0.0, r"in \(0, 1\)"),
    ("detection.score_threshold", 1.5, r"in \[0, 1\]"),
    ("sensing.fov_deg", 361.0, r"in \(0, 360\]"),
    ("ties.eps_theta_deg", 181.0, r"in \[0, 180\]"),
    ("pcf.relax_factor", 0.99, "expected >= 1"),
])
def test_range_bounds(key, value, match):
    msg = refused({key: value}, keys=[key])
    assert re.search(match, msg), msg


@pytest.mark.parametrize("key,value", [
    ("sensing.fov_deg", 360.0), ("imputation.max_virtual", 0), ("pcf.relax_factor", 1.0),
    ("data.validation_fraction", 0.0), ("sensing.range_min_m", 0.0), ("tracking.confirm_motion_m", 0.0),
    ("sensing.grazing_dropout_deg", 120.0), ("seed", 2**40),
])
def test_range_edges_that_are_allowed(key, value):
    load_config(None, {key: value})


def test_graph_and_offline_configs_built_in_code_are_checked():
    with pytest.raises(ConfigError, match=r"'graph\.motion_qc'.*finite"):
        GraphConfig(motion_qc=math.nan)
    with pytest.raises(ConfigError, match=r"'offline\.min_hits'.*>= 1"):
        OfflineConfig(min_hits=0)
    with pytest.raises(ConfigError, match=r"'offline\.flow_passes'.*>= 0"):
        OfflineConfig(flow_passes=-1)
    with pytest.raises(ConfigError, match=r"'graph\.backend'"):
        GraphConfig(backend="scipy")


# -- rule 3: cross-field checks --------------------------------------------------------------------


@pytest.mark.parametrize("overrides", [
    {"sensing.range_min_m": 9.0, "sensing.range_max_m": 8.0},
    {"sensing.range_min_m": 8.0, "sensing.range_max_m": 8.0},
    {"pcf.r_min_m": 6.0, "pcf.r_max_m": 5.0},
    {"data.validation_fraction": 0.7, "data.train_fraction": 0.7},
    {"data.validation_fraction": 0.8, "data.train_fraction": 0.6},
    {"tracking.birth_hits": 6, "tracking.birth_window": 5},
    {"ties.r_bin_m": 6.0, "ties.r_max_m": 5.0},
    {"evaluation.split": "validation", "data.validation_fraction": 0.0},
], ids=["range", "range-equal", "pcf", "validation-equal", "validation", "birth", "ties-bin", "split"])
def test_contradictory_pairs_name_both_keys_and_values(overrides):
    msg = refused(overrides, keys=overrides)
    assert msg.startswith("config keys ")
    for value in overrides.values():
        assert f"({value!r})" in msg, msg


def test_range_message():
    assert refused({"sensing.range_min_m": 9.0}) == (
        "config keys 'sensing.range_min_m' (9.0) and 'sensing.range_max_m' (8.0): range_min_m must be below range_max_m")


@pytest.mark.parametrize("overrides", [
    {"pcf.r_min_m": 5.0, "pcf.r_max_m": 5.0},  # one radius
    {"tracking.birth_hits": 5, "tracking.birth_window": 5},
    {"evaluation.split": "validation", "data.validation_fraction": 0.1},
    {"tracking.max_coast_in_view_s": 2.0},  # above tracking.max_coast_s: inactive, and the fg tracker coasts 3 s
])
def test_pairs_that_are_allowed(overrides):
    load_config(None, overrides)


def test_pairs_are_checked_after_file_and_overrides(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text("[sensing]\nrange_min_m = 9.0\n")
    refused(path=p, keys=["sensing.range_min_m", "sensing.range_max_m"])
    assert load_config(p, {"sensing.range_max_m": 10.0}).sensing.range_min_m == 9.0
    p.write_text("[sensing]\nrange_max_m = 20.0\nrange_min_m = 9.0\n")
    refused({"sensing.range_max_m": 5.0}, path=p, keys=["sensing.range_min_m", "sensing.range_max_m"])


def test_check_config_on_a_config_built_in_code():
    cfg = Config()
    bad = dataclasses.replace(cfg, sensing=dataclasses.replace(cfg.sensing, range_min_m=9.0))
    with pytest.raises(ConfigError, match="range_min_m must be below range_max_m"):
        check_config(bad)
    nan = dataclasses.replace(cfg, tracking=dataclasses.replace(cfg.tracking, accel_noise_std=math.nan))
    with pytest.raises(ConfigError, match=r"'tracking\.accel_noise_std'.*finite"):
        check_config(nan)
    with pytest.raises(ConfigError, match=r"'seed'"):
        check_config(dataclasses.replace(cfg, seed=-1))


def test_merge_config_checks_the_result():
    with pytest.raises(ConfigError, match="range_min_m must be below"):
        merge_config(Config(), {"sensing": {"range_min_m": 9.0}})
    assert merge_config(Config(), {"sensing": {"range_min_m": 1.0}}).sensing.range_min_m == 1.0


# -- rule 4: method names --------------------------------------------------------------------------


def test_method_names_match_the_runner():
    from socialfg.evaluation.runner import METHODS

    assert METHODS == METHOD_NAMES


def test_unknown_method_lists_the_valid_ones():
    msg = refused({"evaluation.methods": ["vanilla", "fgg"]}, keys=["evaluation.methods"])
    assert "'fgg'" in msg and all(m in msg for m in METHOD_NAMES)


@pytest.mark.parametrize("methods,match", [
    ([], "at least one"), ("", "at least one"), (["ties", "vanilla", "ties"], "'ties' more than once"),
])
def test_empty_or_repeated_methods_are_refused(methods, match):
    assert match in refused({"evaluation.methods": methods}, keys=["evaluation.methods"])


def test_valid_methods_and_free_text_labels_load():
    cfg = load_config(None, {"evaluation.methods": "vanilla,fg_offline", "data.sdd_labels": ["Biker", "Skater"]})
    assert cfg.evaluation.methods == ("vanilla", "fg_offline") and cfg.data.sdd_labels == ("Biker", "Skater")


# -- rule 5: the existing errors stay one line -----------------------------------------------------


@pytest.mark.parametrize("text,keys", [
    ("[ties]\nr_maxm = 3.0\n", ["ties.r_max_m"]),
    ('[ties]\n"r_max\\nm" = 3.0\n', []),
    ("[ties]\nr_max_m = 'far'\n", ["ties.r_max_m"]),
    ("[sensing]\nn_rays = 7.5\n", ["sensing.n_rays"]),
    ("[sensing]\nbody_model = 'blob'\n", ["sensing.body_model"]),
    ("sensing = 3\n", ["sensing"]),
    ("seed = [\n", []),
], ids=["unknown", "unknown-newline", "type", "int", "choice", "table", "toml"])
def test_file_errors_are_one_line(tmp_path, text, keys):
    p = tmp_path / "c.toml"
    p.write_text(text)
    assert str(p) in refused(path=p, keys=keys)


def test_override_key_with_value_and_sub_keys_is_refused():
    refused({"sensing": 1, "sensing.n_rays": 3})
