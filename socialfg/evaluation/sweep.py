"""``socialfg sweep SPEC.toml``: datasets x configs x seeds in one command.

Each cell (dataset, config, seed) is an ordinary ``evaluate`` run into ``OUT/<dataset>__<config>__seed<k>/``
(its robots on the sweep's backend, resumable from its own ``cache/``); at the end one combined
table, ``OUT/sweep.parquet`` and ``OUT/sweep.md`` (a row per cell and method), and the resolved
spec, ``OUT/sweep.json``. A rerun of a finished or interrupted sweep recomputes only what is missing
or stale (:mod:`.cache`).

The spec (TOML)::

    [sweep]
    methods = ["vanilla", "ties"]   # default: each config's evaluation.methods
    robots = 3                      # robots drawn per cell (seeded)
    max_frames = 20                 # evaluation.max_frames of every cell (optional)
    seeds = [0, 1]
    workers = 2                     # local processes (optional; the CLI's --workers wins)

    [[datasets]]                    # or: datasets = ["path", ...]
    path = "data/raw/HERMES/Corridor-1D/uo-180-180-180.txt"   # relative to the spec's folder
    name = "uo-180"                 # optional (default: the file's stem)
    format = "auto"                 # optional, as --format
    homography = ""                 # optional, as --homography

    [[configs]]                     # optional (default: one config, the defaults)
    name = "h5"
    file = "configs/paper.toml"     # optional, relative to the spec's folder
    set = { "imputation.hypotheses" = 5 }   # optional dotted overrides
"""
from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from socialfg.errors import ConfigError

SPEC_KEYS = {"sweep", "datasets", "configs"}
SWEEP_KEYS = {"methods", "robots", "max_frames", "seeds", "workers"}
DATASET_KEYS = {"path", "name", "format", "homography"}
CONFIG_KEYS = {"name", "file", "set"}
TABLE_METRICS = ("mse", "mse_unseen", "cross_entropy", "hidden_recall", "hidden_precision", "n_virtual_mean")


@dataclass(frozen=True)
class DatasetSpec:
    path: Path
    name: str
    format: str = "auto"
    homography: Path | None = None


@dataclass(frozen=True)
class ConfigSpec:
    name: str
    file: Path | None = None
    overrides: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class SweepSpec:
    """A parsed ``SPEC.toml`` (module docstring)."""

    datasets: tuple[DatasetSpec, ...]
    configs: tuple[ConfigSpec, ...]
    seeds: tuple[int, ...] = (0,)
    methods: tuple[str, ...] | None = None
    robots: int | None = None
    max_frames: int | None = None
    workers: int = 1

    def cells(self) -> list[tuple[DatasetSpec, ConfigSpec, int]]:
        return [(d, c, s) for d in self.datasets for c in self.configs for s in self.seeds]


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", text).strip("-") or "x"


def cell_name(d: DatasetSpec, c: ConfigSpec, seed: int) -> str:
    """The folder name of a cell: ``<dataset>__<config>__seed<k>``."""
    return f"{_slug(d.name)}__{_slug(c.name)}__seed{seed}"


def _unknown(where: str, data: dict, allowed: set[str]) -> None:
    extra = sorted(set(data) - allowed)
    if extra:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(extra)}; valid: {', '.join(sorted(allowed))}")


def _int(where: str, value: Any, *, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ConfigError(f"{where}: expected an integer >= {minimum}, found {value!r}")
    return value


def load_spec(path: str | Path) -> SweepSpec:
    """Read and check a sweep spec; relative paths are relative to the spec's folder.

    Raises:
        ConfigError: unreadable TOML, unknown key, wrong type, duplicate cell names, a missing file.
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the sweep spec ({exc.strerror})") from exc
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: invalid TOML ({exc})") from exc
    _unknown(str(path), data, SPEC_KEYS)
    base = path.resolve().parent
    sweep = data.get("sweep", {})
    if not isinstance(sweep, dict):
        raise ConfigError(f"{path}: [sweep] must be a table")
    _unknown(f"{path} [sweep]", sweep, SWEEP_KEYS)
    raw_sets = data.get("datasets")
    if not raw_sets or not isinstance(raw_sets, list):
        raise ConfigError(f"{path}: 'datasets' must list at least one dataset (a path or a [[datasets]] table)")
    datasets = []
    for k, item in enumerate(raw_sets):
        where = f"{path} datasets[{k}]"
        item = {"path": item} if isinstance(item, str) else item
        if not isinstance(item, dict) or "path" not in item:
            raise ConfigError(f"{where}: expected a path or a table with 'path'")
        _unknown(where, item, DATASET_KEYS)
        p = base / item["path"]
        if not p.exists():
            raise ConfigError(f"{where}: no such file {p}")
        hom = base / item["homography"] if item.get("homography") else None
        datasets.append(DatasetSpec(p, str(item.get("name") or p.stem), str(item.get("format", "auto")), hom))
    configs = []
    for k, item in enumerate(data.get("configs", [{"name": "default"}])):
        where = f"{path} configs[{k}]"
        if not isinstance(item, dict) or "name" not in item:
            raise ConfigError(f"{where}: expected a table with 'name'")
        _unknown(where, item, CONFIG_KEYS)
        f = base / item["file"] if item.get("file") else None
        if f is not None and not f.is_file():
            raise ConfigError(f"{where}: no such config file {f}")
        overrides = item.get("set", {})
        if not isinstance(overrides, dict):
            raise ConfigError(f"{where}: 'set' must be a table of dotted keys")
        configs.append(ConfigSpec(str(item["name"]), f, dict(overrides)))
    seeds = sweep.get("seeds", [0])
    if not isinstance(seeds, list) or not seeds:
        raise ConfigError(f"{path} [sweep] seeds: expected a list of integers >= 0, found {seeds!r}")
    seeds = tuple(_int(f"{path} [sweep] seeds", s, minimum=0) for s in seeds)
    methods = sweep.get("methods")
    if methods is not None and (not isinstance(methods, list) or not all(isinstance(m, str) for m in methods)):
        raise ConfigError(f"{path} [sweep] methods: expected a list of method names, found {methods!r}")
    spec = SweepSpec(
        tuple(datasets), tuple(configs), seeds, tuple(methods) if methods is not None else None,
        _int(f"{path} [sweep] robots", sweep["robots"], minimum=1) if "robots" in sweep else None,
        _int(f"{path} [sweep] max_frames", sweep["max_frames"], minimum=0) if "max_frames" in sweep else None,
        _int(f"{path} [sweep] workers", sweep.get("workers", 1), minimum=1))
    names = [cell_name(*c) for c in spec.cells()]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise ConfigError(f"{path}: two cells share the folder name {dupes[0]} (give datasets/configs distinct names)")
    for c in spec.configs:  # every config resolves now, not after hours of the cells before it
        _cell_config(c, 0, spec)
    return spec


def _cell_config(c: ConfigSpec, seed: int, spec: SweepSpec):
    from socialfg.config import load_config

    over = dict(c.overrides, seed=seed)
    if spec.max_frames is not None:
        over["evaluation.max_frames"] = spec.max_frames
    try:
        return load_config(c.file, over)
    except ConfigError as exc:
        raise ConfigError(f"sweep config {c.name!r}: {exc}") from exc


def run_sweep(spec: SweepSpec, *, out: str | Path, backend=None, progress=None,
              on_cell=None) -> tuple[list[dict[str, Any]], list[Path]]:
    """Run every cell of ``spec`` into ``out`` (module docstring); returns the combined rows and the
    files written. ``on_cell(name, summary)`` is called after each cell."""
    from socialfg.api_scenes import evaluate_dataset
    from socialfg.data import load_scene
    from socialfg.evaluation.executor import Backend
    from socialfg.evaluation.io import write_rows_parquet
    from socialfg.io.outdir import OutputLock, prepare_out
    from socialfg.io.writers import write_json, write_text
    from socialfg.pipeline.recording import _no_progress

    out = prepare_out(out)
    backend = backend or Backend.of(spec.workers)
    progress = progress or _no_progress
    rows: list[dict[str, Any]] = []
    written: list[Path] = []
    with OutputLock(out):
        write_json(out / "sweep.json", {"datasets": [vars(d) for d in spec.datasets],
                                        "configs": [vars(c) for c in spec.configs], "seeds": list(spec.seeds),
                                        "methods": spec.methods, "robots": spec.robots,
                                        "max_frames": spec.max_frames})
        written.append(out / "sweep.json")
        loaded, scene = None, None  # cells come dataset by dataset, config by config: one scene held
        for d, c, seed in spec.cells():
            cfg = _cell_config(c, seed, spec)
            if loaded != (d.path, c.name):  # a config may change how the data loads (data.*)
                loaded, scene = (d.path, c.name), load_scene(d.path, format=d.format, homography=d.homography,
                                                             cfg=cfg.data)
            name = cell_name(d, c, seed)
            summary, _ = evaluate_dataset(scene, cfg=cfg, out=out / name, methods=spec.methods,
                                          n_robots=spec.robots, progress=progress, figures=False, backend=backend)
            rows.extend(cell_rows(name, d, c, seed, summary))
            if on_cell is not None:
                on_cell(name, summary)
        written.append(write_rows_parquet(out / "sweep.parquet", rows))
        written.append(write_text(out / "sweep.md", markdown_table(rows)))
    return rows, written


def cell_rows(name: str, d: DatasetSpec, c: ConfigSpec, seed: int, summary: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per method of a cell's summary, with MSE relative to ``vanilla`` when it ran."""
    van = summary["methods"].get("vanilla", {}).get("mse")
    out = []
    for meth, v in summary["methods"].items():
        row = {"cell": name, "dataset": d.name, "config": c.name, "seed": seed, "method": meth,
               "robots": len(summary["robots"]), "frames": summary["n_frames"],
               **{k: v.get(k) for k in TABLE_METRICS},
               "mse_vs_vanilla": v["mse"] / van if van else None}
        out.append(row)
    return out


def markdown_table(rows: list[dict[str, Any]]) -> str:
    """The combined table as Markdown (one row per cell and method)."""
    cols = ["dataset", "config", "seed", "method", "robots", "frames", "mse", "mse_vs_vanilla", "hidden_recall",
            "hidden_precision", "n_virtual_mean"]
    fmt = lambda v: "-" if v is None else f"{v:.4g}" if isinstance(v, float) else str(v)  # noqa: E731
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(fmt(r.get(k)) for k in cols) + " |" for r in rows]
    return "\n".join(lines) + "\n"
