"""The bundled datasets used by the experiments (paths relative to the repository root)."""
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
RAW = REPO / "data" / "raw"

DATASETS = {
    "HERMES uo-050-180-180": RAW / "HERMES/Corridor-1D/uo-050-180-180.txt",
    "HERMES uo-180-180-180": RAW / "HERMES/Corridor-1D/uo-180-180-180.txt",
    "HERMES uo-300-300-300": RAW / "HERMES/Corridor-1D/uo-300-300-300.txt",
    "HERMES bo-360-050-050": RAW / "HERMES/Corridor-2D/bo-360-050-050.txt",
    "HERMES bo-360-075-075": RAW / "HERMES/Corridor-2D/bo-360-075-075.txt",
    "HERMES bo-360-090-090": RAW / "HERMES/Corridor-2D/bo-360-090-090.txt",
    "ETH seq_eth": RAW / "ETH/seq_eth/obsmat.txt",
    "ETH seq_hotel": RAW / "ETH/seq_hotel/obsmat.txt",
    "UCY zara01": RAW / "UCY/zara01/annotation.vsp",
    "UCY zara02": RAW / "UCY/zara02/annotation.vsp",
    "SDD hyang video7": RAW / "SDD/hyang/video7/annotations.txt",
}


def add_parallel_args(ap, *, tasks: str = "robots") -> None:
    """``--workers N`` / ``--scheduler ADDRESS``: the script's ``tasks`` (the robots of each
    evaluation, or fig_mse's datasets) run in parallel (results equal to a serial run,
    :mod:`socialfg.evaluation.executor`)."""
    ap.add_argument("--workers", type=int, default=1, help=f"{tasks} in a local pool of N processes")
    ap.add_argument("--scheduler", default=None, help=f"{tasks} on this dask.distributed scheduler (tcp://host:8786)")


def backend_of(args):
    from socialfg.evaluation.executor import Backend

    return Backend.of(args.workers, None, args.scheduler)
