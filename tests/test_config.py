"""Config loading: defaults are the paper's values; bad keys, types and ranges are rejected."""
import pytest

from socialfg.config import Config, load_config, to_dict
from socialfg.errors import ConfigError, InputError


def test_defaults_are_the_papers_values():
    c = Config()
    assert (c.ties.r_max_m, c.ties.t_c_s, c.ties.eps_l_m, c.ties.eps_theta_deg) == (5.0, 1.0, 0.5, 45.0)
    assert (c.ties.r_bin_m, c.ties.theta_bin_deg, c.ties.padding) == (0.25, 10.0, 1.0)
    assert (c.communities.alpha, c.communities.beta) == (0.2, 0.1)
    assert (c.imputation.eps_s, c.imputation.r_s_m) == (0.5, 2.0)
    assert (c.sensing.n_rays, c.sensing.range_min_m, c.sensing.range_max_m, c.sensing.cells_per_m) == (720, 0.05, 8.0, 8.0)
    assert c.evaluation.kernel_sigma_m == 0.5
    assert c.data.train_fraction == 0.7


def test_default_toml_matches_defaults(repo_root):
    assert load_config(repo_root / "configs" / "default.toml") == Config()


def test_unknown_key_names_the_nearest(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text("[ties]\nr_maxm = 3.0\n")
    with pytest.raises(ConfigError, match=r"ties\.r_maxm.*ties\.r_max_m"):
        load_config(p)


@pytest.mark.parametrize("text,match", [
    ("[ties]\nr_max_m = 'far'\n", "expected a number"),
    ("[ties]\nr_max_m = -1.0\n", "expected > 0"),
    ("[imputation]\neps_s = 1.5\n", r"\[0, 1\]"),
    ("[sensing]\nbody_model = 'blob'\n", "expected one of"),
    ("[sensing]\nn_rays = 7.5\n", "expected an integer"),
    ("seed = [\n", "invalid TOML"),
], ids=["type", "positive", "unit-interval", "choice", "int", "toml"])
def test_bad_values_are_rejected(tmp_path, text, match):
    p = tmp_path / "c.toml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=match) as ei:
        load_config(p)
    assert isinstance(ei.value, InputError) and str(tmp_path) in str(ei.value)


def test_overrides_and_dict_roundtrip():
    c = load_config(None, {"seed": 7, "imputation.hypotheses": 3})
    assert c.seed == 7 and c.imputation.hypotheses == 3
    d = to_dict(c)
    assert d["imputation"]["hypotheses"] == 3 and isinstance(d["evaluation"]["methods"], list)


def test_default_toml_lists_every_key_at_its_default():
    """configs/default.toml is the reference of every key: none missing, none drifting from the code."""
    import dataclasses
    import tomllib
    from pathlib import Path

    from socialfg.config import Config

    path = Path(__file__).resolve().parents[1] / "configs" / "default.toml"
    toml = tomllib.loads(path.read_text())
    for f in dataclasses.fields(Config):
        sub = getattr(Config(), f.name)
        if not dataclasses.is_dataclass(sub):
            continue
        for g in dataclasses.fields(sub):
            assert g.name in toml.get(f.name, {}), f"configs/default.toml lacks {f.name}.{g.name}"
    assert dataclasses.asdict(load_config(path)) == dataclasses.asdict(Config())
