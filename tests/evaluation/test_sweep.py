"""``socialfg sweep``: a spec's cells each get a folder, one combined table, and a rerun recomputes
nothing; bad specs are one-line errors."""
from __future__ import annotations

import json
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from socialfg.errors import ConfigError
from socialfg.evaluation import runner
from socialfg.evaluation.sweep import cell_name, load_spec, markdown_table, run_sweep

ROOT = Path(__file__).resolve().parents[2]
HERMES = ROOT / "data/raw/HERMES/Corridor-1D/uo-050-180-180.txt"



def _spec(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "spec.toml"
    p.write_text(text)
    return p


@pytest.mark.slow
def test_sweep_cells_table_and_resume(tmp_path, monkeypatch, tiny_sweep_spec):
    spec = load_spec(tiny_sweep_spec(tmp_path / "spec.toml"))
    assert [cell_name(*c) for c in spec.cells()] == ["uo-050__geometric__seed0", "uo-050__geometric__seed1"]
    out = tmp_path / "out"
    rows, written = run_sweep(spec, out=out)
    assert {p.name for p in written} == {"sweep.json", "sweep.parquet", "sweep.md"}
    table = pq.read_table(out / "sweep.parquet").to_pylist()
    assert [(r["seed"], r["method"]) for r in table] == [(0, "vanilla"), (0, "ties"), (1, "vanilla"), (1, "ties")]
    for r in table:
        s = json.loads((out / r["cell"] / "summary.json").read_text())
        assert s["seed"] == r["seed"] and s["methods"][r["method"]]["mse"] == r["mse"]
        assert s["config"]["detection"]["detector"] == "geometric"
    assert [r["mse_vs_vanilla"] for r in table if r["method"] == "vanilla"] == [1.0, 1.0]
    assert "| uo-050 | geometric | 0 | ties |" in (out / "sweep.md").read_text()
    # A rerun computes no robot again and writes the same table.
    monkeypatch.setattr(runner, "evaluate_robot", lambda *a, **k: pytest.fail("recomputed a finished robot"))
    again, _ = run_sweep(spec, out=out)
    assert json.dumps(again) == json.dumps(rows)  # as text: NaN equals NaN


@pytest.mark.parametrize("text,needle", [
    ("[sweep]\nrobots = 1\n", "datasets"),
    (f'datasets = ["{HERMES}"]\n[sweep]\nrobot = 1\n', "robot"),
    ('datasets = ["nothere.txt"]\n', "no such file"),
    (f'datasets = ["{HERMES}"]\n[sweep]\nseeds = [-1]\n', "seeds"),
    (f'datasets = ["{HERMES}"]\n[[configs]]\nname = "x"\nset = {{ "imputation.hypotheses" = -2 }}\n',
     "imputation.hypotheses"),
    (f'datasets = ["{HERMES}", "{HERMES}"]\n', "share the folder"),
    ("datasets = [\n", "invalid TOML"),
], ids=["no-datasets", "unknown-key", "missing-file", "negative-seed", "bad-override", "duplicate-cells", "toml"])
def test_bad_specs_are_one_line(tmp_path, text, needle):
    with pytest.raises(ConfigError) as info:
        load_spec(_spec(tmp_path, text))
    assert needle in str(info.value) and "\n" not in str(info.value)


def test_markdown_table_formats_missing_values():
    md = markdown_table([{"dataset": "d", "config": "c", "seed": 0, "method": "ties", "robots": 1, "frames": 2,
                          "mse": 0.5, "mse_vs_vanilla": None, "hidden_recall": 0.25, "hidden_precision": None,
                          "n_virtual_mean": 1.0}])
    assert md.splitlines()[2] == "| d | c | 0 | ties | 1 | 2 | 0.5 | - | 0.25 | - | 1 |"
