# Set-up is part of every target: each creates .venv and installs socialfg (idempotent, stamp file).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.socialfg-installed

.PHONY: demo test test-fast bench figures clean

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
	$(BIN)/socialfg bench

# Every paper figure (PNG + CSV under results/figures/); about 35 minutes (fig_mse is most of it).
figures: $(STAMP)
	MPLBACKEND=Agg $(BIN)/socialfg experiment all

clean:
	rm -rf out .pytest_cache
