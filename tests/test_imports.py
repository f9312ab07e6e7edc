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
