"""What a user gets when a run is killed, run twice at once, or pointed at a bad place: a resumed run
equal to an uninterrupted one, a lock, one-line errors with exit code 2 before any computing, and
output folders that hold only what the last run wrote."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from socialfg.io.outdir import OutputLock

HERMES = "data/raw/HERMES/Corridor-1D/uo-050-180-180.txt"
FAST = ["--robots", "3", "--max-frames", "3", "--hypotheses", "2", "--seed", "2", "--detector", "geometric"]
TIMING_KEYS = {"timing_ms", "wall_time_s", "timing"}


def run_cli(*args, cwd, **kw):
    return subprocess.run([sys.executable, "-m", "socialfg.cli", *args], capture_output=True, text=True, cwd=cwd,
                          **kw)


def _summary(out: Path) -> dict:
    def strip(d):
        if isinstance(d, dict):
            return {k: strip(v) for k, v in d.items() if k not in TIMING_KEYS}
        return [strip(v) for v in d] if isinstance(d, list) else d
    return json.dumps(strip(json.loads((out / "summary.json").read_text())), sort_keys=True)  # NaN == NaN as text


def _default_sigint() -> None:
    """In the child: SIGINT back to its default. A shell's background job (CI runners) starts with
    SIGINT ignored, which Python keeps, and the run would finish instead of being interrupted."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _one_line_error(r, *needles):
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr
    lines = [ln for ln in r.stderr.strip().splitlines() if ln.startswith("socialfg:")]
    assert len(lines) == 1 and lines[0].startswith("socialfg: error:"), r.stderr
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT], ids=["SIGKILL", "SIGINT"])
def test_a_killed_run_resumes_to_the_uninterrupted_summary(tmp_path, repo_root, sig):
    whole = tmp_path / "whole"
    r = run_cli("-q", "evaluate", "--data", HERMES, *FAST, "--no-figures", "--out", str(whole), cwd=repo_root)
    assert r.returncode == 0, r.stderr
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "socialfg.cli", "-q", "evaluate", "--data", HERMES, *FAST,
                             "--no-figures", "--out", str(out)], cwd=repo_root, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, preexec_fn=_default_sigint)
    deadline = time.time() + 600
    while time.time() < deadline and not list((out / "cache").glob("robot_*.json")):
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(0.05)
    proc.send_signal(sig)
    proc.wait(timeout=60)
    assert not (out / "summary.json").exists()  # killed before the end
    done = len(list((out / "cache").glob("robot_*.json")))
    assert 1 <= done < 3
    r = run_cli("-q", "evaluate", "--data", HERMES, *FAST, "--no-figures", "--out", str(out), cwd=repo_root)
    assert r.returncode == 0, r.stderr
    assert _summary(out) == _summary(whole)
    assert not list(out.rglob("*.tmp*"))  # no temporary file left behind


def test_a_second_run_on_the_same_out_refuses(tmp_path, repo_root):
    out = tmp_path / "busy"
    out.mkdir()
    with OutputLock(out):
        r = run_cli("evaluate", "--data", HERMES, *FAST, "--out", str(out), cwd=repo_root)
    _one_line_error(r, "another socialfg run", str(os.getpid()))
    assert not (out / "summary.json").exists()


def test_the_lock_goes_with_a_killed_holder(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from socialfg.io.outdir import OutputLock;"
                               f"l = OutputLock({str(out)!r}).__enter__(); print('held', flush=True); time.sleep(60)"],
                              stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "held"
    from socialfg.errors import InputError

    with pytest.raises(InputError, match=str(holder.pid)):
        OutputLock(out).__enter__()
    holder.kill()
    holder.wait()
    with OutputLock(out):
        pass


@pytest.mark.parametrize("case", ["file", "unwritable"])
def test_bad_out_fails_before_computing(tmp_path, repo_root, case):
    if case == "file":
        out = tmp_path / "a_file"
        out.write_text("x")
        needle = "existing file"
    else:
        parent = tmp_path / "ro"
        parent.mkdir()
        parent.chmod(0o500)
        out = parent / "o"
        if os.geteuid() == 0:  # root writes anywhere but in /proc
            out = Path("/proc/socialfg-test/o")
        needle = "cannot create"
    t0 = time.time()
    r = run_cli("evaluate", "--data", HERMES, "--out", str(out), cwd=repo_root)
    _one_line_error(r, "--out", needle)
    assert time.time() - t0 < 30  # no model was learned first


@pytest.mark.parametrize("args,needle", [
    (["evaluate", "--data", HERMES, "--seed", "-1", "--out", "{tmp}/o"], "seed"),
    (["occlusion", "--data", HERMES, "--robots", "-1"], "--robots"),
    (["evaluate", "--data", HERMES, "--methods", "vanilla,magic", "--out", "{tmp}/o"], "magic"),
    (["evaluate", "--data", HERMES, "--workers", "0", "--out", "{tmp}/o"], "--workers"),
    (["evaluate", "--data", HERMES, "--backend", "dask", "--out", "{tmp}/o"], "--scheduler"),
], ids=["seed", "occlusion-robots", "method", "workers", "dask-without-scheduler"])
def test_user_mistakes_are_one_line(tmp_path, repo_root, args, needle):
    r = run_cli(*[a.replace("{tmp}", str(tmp_path)) for a in args], cwd=repo_root)
    _one_line_error(r, needle)


@pytest.mark.parametrize("content", [b"", b"PK\x03\x04truncated", b"just some text\n"], ids=["empty", "truncated", "text"])
def test_a_bad_ties_file_is_one_line(tmp_path, repo_root, content):
    bad = tmp_path / "model.npz"
    bad.write_bytes(content)
    r = run_cli("evaluate", "--data", HERMES, "--ties", str(bad), "--out", str(tmp_path / "o"), cwd=repo_root)
    line = _one_line_error(r, "model.npz")
    assert "allow_pickle" not in line


def test_a_corrupted_cache_entry_is_a_miss(tmp_path, repo_root):
    out = tmp_path / "o"
    args = ["-q", "evaluate", "--data", HERMES, *FAST, "--robots", "1", "--methods", "vanilla", "--no-figures",
            "--out", str(out)]
    assert run_cli(*args, cwd=repo_root).returncode == 0
    first = _summary(out)
    for f in (out / "cache").glob("robot_*"):
        f.write_bytes(f.read_bytes()[: len(f.read_bytes()) // 2])
    r = run_cli(*args, cwd=repo_root)
    assert r.returncode == 0, r.stderr
    assert "unreadable" in r.stderr
    assert _summary(out) == first


@pytest.mark.slow
def test_a_rerun_lists_and_keeps_only_what_it_wrote(tmp_path, repo_root):
    out = tmp_path / "o"
    base = ["-q", "evaluate", "--data", HERMES, "--max-frames", "2", "--hypotheses", "2", "--seed", "2",
            "--detector", "geometric", "--methods", "vanilla,ties", "--out", str(out)]
    r = run_cli(*base, "--robots", "2", cwd=repo_root)
    assert r.returncode == 0, r.stderr
    assert (out / "report.png").exists() and "report.png" in r.stdout
    first_robots = json.loads((out / "summary.json").read_text())["robots"]
    r = run_cli(*base, "--robot-ids", str(first_robots[0]), "--no-figures", cwd=repo_root)
    assert r.returncode == 0, r.stderr
    assert not (out / "report.png").exists() and not (out / "mse_per_robot.png").exists()
    assert "report.png" not in r.stdout
    assert sorted(p.name for p in (out / "tracks").glob("*.txt")) == [f"robot_{first_robots[0]}.txt"]
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["methods"] == ["vanilla", "ties"] == cfg["config"]["evaluation"]["methods"]
    # every robot from the cache, figures asked for: the report is drawn again from the cached frame
    r = run_cli(*base, "--robots", "2", cwd=repo_root)
    assert r.returncode == 0, r.stderr
    assert (out / "report.png").exists() and "report.png" in r.stdout


@pytest.mark.slow
def test_config_json_records_the_ties_model(tmp_path, repo_root):
    model = repo_root / "socialfg/models/default.npz"
    out = tmp_path / "o"
    r = run_cli("-q", "evaluate", "--data", HERMES, *FAST, "--robots", "1", "--ties", str(model), "--no-figures",
                "--out", str(out), cwd=repo_root)
    assert r.returncode == 0, r.stderr
    rec = json.loads((out / "config.json").read_text())["model"]
    assert rec["path"] == str(model.resolve()) and len(rec["sha256_16"]) == 16
    assert rec["theta_bins"] > 0 and "calibration" in rec and "provenance" in rec
    # the pooled default model carries no walkable prior: the run takes the data's own
    assert rec["walkable"] == "the data's training part (the model has none)"


def test_a_given_model_without_a_walkable_prior_gets_the_scenes_own(repo_root):
    """``--ties`` with a pooled model: its walkable prior comes from the data's training part (without
    one, Alg. 1 filled every hypothesis to max_virtual behind the corridor's walls); a model that
    has one keeps it, and no model stays no model."""
    from dataclasses import replace

    from socialfg import api
    from socialfg.api_scenes import with_own_walkable
    from socialfg.config import load_config
    from socialfg.data import load_scene, training_part

    cfg = load_config(None)
    scene = load_scene(repo_root / HERMES, cfg=cfg.data)
    pooled = api.load_model()
    assert pooled.walkable is None
    own = with_own_walkable(pooled, scene, cfg=cfg)
    assert own.walkable is not None and own.ties is pooled.ties and own.calibration == pooled.calibration
    # walkable where the training part walked, not 3 m beyond the corridor's walls
    train = training_part(scene.trajectories, cfg.data)
    assert own.walkable.lookup(train.pos[::50]).all()
    xs = np.linspace(train.pos[:, 0].min(), train.pos[:, 0].max(), 9)
    for y in (train.pos[:, 1].min() - 3.0, train.pos[:, 1].max() + 3.0):
        assert not own.walkable.lookup(np.column_stack([xs, np.full_like(xs, y)])).any()
    assert with_own_walkable(own, scene, cfg=cfg) is own
    assert with_own_walkable(None, scene, cfg=cfg) is None
    off = replace(cfg, imputation=replace(cfg.imputation, use_walkable=False))
    assert with_own_walkable(pooled, scene, cfg=off) is pooled


def test_a_csv_with_a_byte_order_mark_and_crlf_loads(tmp_path):
    from socialfg.data import load_csv

    rows = "".join(f"{f},{i},{0.5 * f + i},{1.0 * i}\r\n" for f in range(10) for i in range(3))
    plain = tmp_path / "plain.csv"
    plain.write_text("frame_id,agent_id,pos_x,pos_y\n" + rows.replace("\r\n", "\n"))
    bom = tmp_path / "bom.csv"
    bom.write_bytes(b"\xef\xbb\xbf" + ("frame_id,agent_id,pos_x,pos_y\r\n" + rows).encode())
    a, b = load_csv(plain), load_csv(bom)
    assert len(a) == len(b) == 30
    for k in ("frame", "agent_id", "pos", "vel"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))


def test_quiet_and_verbose_work_after_the_command(tmp_path, repo_root):
    r = run_cli("occlusion", "--data", HERMES, "--robots", "1", "--frame-stride", "50", "-q", cwd=repo_root)
    assert r.returncode == 0, r.stderr
    r = run_cli("occlusion", "-v", "--data", HERMES, "--robots", "1", "--frame-stride", "50", cwd=repo_root)
    assert r.returncode == 0 and "INFO" in r.stderr, r.stderr


@pytest.mark.parametrize("args,needle", [
    (["--max-frames", "-1"], "--max-frames"),
    (["--robot-ids", "195,195"], "more than once"),
    (["--methods", ""], "--methods"),
    (["--methods", " , "], "--methods"),
], ids=["max-frames", "robot-twice", "no-methods", "blank-methods"])
def test_smaller_option_mistakes(tmp_path, repo_root, args, needle):
    r = run_cli("evaluate", "--data", HERMES, *args, "--out", str(tmp_path / "o"), cwd=repo_root)
    _one_line_error(r, needle)
    assert not (tmp_path / "o" / "summary.json").exists()


def test_a_symlink_loop_is_not_a_missing_file(tmp_path, repo_root):
    loop = tmp_path / "loop.txt"
    loop.symlink_to(loop)
    r = run_cli("evaluate", "--data", str(loop), "--out", str(tmp_path / "o"), cwd=repo_root)
    line = _one_line_error(r, "loop.txt", "symbolic link loop")
    assert "not found" not in line
    dangling = tmp_path / "dangling.txt"
    dangling.symlink_to(tmp_path / "gone.txt")
    _one_line_error(run_cli("ties", "--data", str(dangling), "--out", str(tmp_path / "o"), cwd=repo_root),
                    "dangling symbolic link")


@pytest.mark.slow
def test_a_killed_sweep_resumes_to_the_uninterrupted_table(tmp_path, repo_root, tiny_sweep_spec):
    spec = tiny_sweep_spec(tmp_path / "sweep.toml", robots=2, config="geo")
    whole = tmp_path / "whole"
    r = run_cli("-q", "sweep", str(spec), "--out", str(whole), cwd=repo_root)
    assert r.returncode == 0, r.stderr
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "socialfg.cli", "-q", "sweep", str(spec), "--out", str(out)],
                            cwd=repo_root, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 600
    while time.time() < deadline and not list(out.glob("*/cache/robot_*.json")):
        assert proc.poll() is None
        time.sleep(0.05)
    proc.kill()
    proc.wait(timeout=60)
    assert not (out / "sweep.parquet").exists()
    r = run_cli("-q", "sweep", str(spec), "--out", str(out), cwd=repo_root)
    assert r.returncode == 0, r.stderr
    assert (out / "sweep.md").read_text() == (whole / "sweep.md").read_text()
    for cell in ("uo-050__geo__seed0", "uo-050__geo__seed1"):
        assert _summary(out / cell) == _summary(whole / cell)


@pytest.mark.slow
def test_evaluate_on_a_dask_scheduler_address_equals_the_serial_run(tmp_path, repo_root):
    distributed = pytest.importorskip("distributed")
    args = ["-q", "evaluate", "--data", HERMES, *FAST, "--methods", "vanilla,ties", "--no-figures"]
    assert run_cli(*args, "--out", str(tmp_path / "serial"), cwd=repo_root).returncode == 0
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        r = run_cli(*args, "--backend", "dask", "--scheduler", cluster.scheduler_address,
                    "--out", str(tmp_path / "dask"), cwd=repo_root)
    assert r.returncode == 0, r.stderr
    assert _summary(tmp_path / "dask") == _summary(tmp_path / "serial")


@pytest.mark.slow
def test_an_unreachable_scheduler_is_one_line_before_any_computing(tmp_path, repo_root):
    r = run_cli("evaluate", "--data", HERMES, "--backend", "dask", "--scheduler", "tcp://127.0.0.1:9",
                "--out", str(tmp_path / "o"), cwd=repo_root)
    _one_line_error(r, "--scheduler", "cannot reach")
    assert not (tmp_path / "o" / "cache").exists()


@pytest.mark.slow
def test_two_runs_started_together_on_one_out_never_mix(tmp_path, repo_root):
    out = tmp_path / "o"
    cmd = [sys.executable, "-m", "socialfg.cli", "-q", "evaluate", "--data", HERMES, *FAST, "--no-figures",
           "--out", str(out)]
    procs = [subprocess.Popen(cmd, cwd=repo_root, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(3)]
    results = [(p.wait(timeout=600), p.stderr.read()) for p in procs]
    codes = sorted(rc for rc, _ in results)
    assert codes[0] == 0 and all(rc in (0, 2) for rc in codes), results
    for rc, err in results:
        if rc == 2:
            assert "another socialfg run" in err and "Traceback" not in err
    whole = tmp_path / "whole"
    assert run_cli(*cmd[3:-1], str(whole), cwd=repo_root).returncode == 0
    assert _summary(out) == _summary(whole)  # the files left are one run's, whole
    assert not list(out.rglob("*.tmp*"))
