"""Every stage imports without pulling in matplotlib or torch (GUI and deep learning stay at the edges)."""
import subprocess
import sys


def test_core_stages_do_not_import_matplotlib_or_torch():
    code = (
        "import sys\n"
        "import socialfg, socialfg.types, socialfg.config, socialfg.data, socialfg.sensing, "
        "socialfg.detection, socialfg.tracking, socialfg.evaluation.perception, socialfg.ties, socialfg.ties.lookup, socialfg.imputation, socialfg.graph, "
        "socialfg.evaluation.runner, socialfg.evaluation.bench, socialfg.cli, socialfg.factors\n"
        "bad = [m for m in ('matplotlib', 'torch') if m in sys.modules]\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_robot_side_never_imports_the_evaluation():
    """The robot side (what a real robot runs, and the bag reader feeding it) never sees the
    evaluation stage, where the ground truth is scored: not directly, not through another module."""
    code = (
        "import sys\n"
        "import socialfg.pipeline, socialfg.pipeline.robot, socialfg.pipeline.frame, socialfg.pipeline.recording, "
        "socialfg.pipeline.smoother, socialfg.io.bags, socialfg.io.writers, socialfg.detection, socialfg.tracking, "
        "socialfg.ties, socialfg.imputation, socialfg.graph.tracker, socialfg.graph.hypotheses\n"
        "print(','.join(sorted(m for m in sys.modules if m.startswith(('socialfg.evaluation', 'socialfg.simulation', "
        "'socialfg.learning')))))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_cli_only_parses_and_calls_the_api():
    """cli.py imports no pipeline stage: its commands call socialfg.api / socialfg.api_scenes (and the
    library entry points of bench, training and experiments)."""
    import ast
    from pathlib import Path

    tree = ast.parse((Path(__file__).resolve().parents[1] / "socialfg" / "cli.py").read_text())
    mods = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    mods |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    allowed = {"socialfg", "socialfg.api", "socialfg.api_scenes", "socialfg.config", "socialfg.errors", "socialfg.data",
               "socialfg.evaluation.bench", "socialfg.detection.training"}
    assert {m for m in mods if m.startswith("socialfg")} <= allowed, mods
