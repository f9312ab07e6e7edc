# Set-up is part of every target: each creates .venv and installs socialfg (idempotent, stamp file).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.socialfg-installed

.PHONY: demo test test-fast bench figures detector clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	MPLBACKEND=Agg $(BIN)/socialfg demo --out out/demo
	MPLBACKEND=Agg $(BIN)/socialfg smooth --bag data/bags/uo-180_robot_176.bag --odom-topic /odom --out out/demo/bag

test: $(STAMP)
	MPLBACKEND=Agg $(BIN)/python -m pytest -q

test-fast: $(STAMP)
	MPLBACKEND=Agg $(BIN)/python -m pytest -q -m "not slow"

bench: $(STAMP)
	$(BIN)/socialfg bench --out results/bench.json --plot results/figures/bench_scaling.png --markdown results/speed.md

# Every paper figure (PNG + CSV under results/figures/); about 20 minutes (fig_mse is most of it).
figures: $(STAMP)
	MPLBACKEND=Agg $(BIN)/socialfg experiment all

# The real-scan detector (socialfg/detection/checkpoints/drspaam_real.pt): the shipped simulated-scan
# checkpoint fine-tuned on simulated scans with clutter and mixed pixels plus the training bags of
# data/real-scans/leg_tracker (positive_3, positive_6). About 5 minutes on one core.
DETECTOR_DATA := $(shell ls data/raw/HERMES/Corridor-1D/*.txt data/raw/HERMES/Corridor-2D/*.txt | tr '\n' ',')data/raw/ETH/seq_eth/obsmat.txt,data/raw/UCY/zara01/annotation.vsp
detector: $(STAMP)
	OMP_NUM_THREADS=1 $(BIN)/socialfg train-detector --data $(DETECTOR_DATA) --real data/real-scans/leg_tracker \
		--init socialfg/detection/checkpoints/drspaam_small.pt --scans 1500 --epochs 4 --seed 0 \
		--config configs/detector_real.toml --out socialfg/detection/checkpoints/drspaam_real.pt

clean:
	rm -rf out .pytest_cache
