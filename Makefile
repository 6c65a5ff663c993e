# Two commands for a fresh machine: `make quickstart` and `make test`.
# Both create .venv when it is missing and install the project into it.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.nrns-installed
PIP := $(BIN)/python -m pip --disable-pip-version-check -q

.PHONY: install quickstart test bench clean

install: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(PIP) install -c constraints.txt torch==2.14.1 torchvision==0.29.1
	$(PIP) install -c constraints.txt -e ".[test]"
	touch $(STAMP)

quickstart: install
	$(BIN)/nrns sim preview --config conf/sim/apartment.yaml --seed 0 --out runs/quickstart/apartment
	$(BIN)/nrns sim preview --config conf/sim/home.yaml --seed 0 --out runs/quickstart/home
	@echo "Preview images are in runs/quickstart/"

test: install
	$(BIN)/python -m pytest -q

bench: install
	$(BIN)/python tools/bench_sim.py
	$(BIN)/python tools/bench_data.py
	$(BIN)/python tools/bench_train.py
	$(BIN)/python tools/bench_eval.py

clean:
	rm -rf $(VENV) runs
