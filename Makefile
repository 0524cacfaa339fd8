PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# Where `make demo` serves the mission live (Foxglove WebSocket); `make demo VIEW=8790` if taken.
VIEW ?= 8765

.PHONY: venv test test-fast lint demo clean

$(BIN)/python:
	$(PY) -m venv $(VENV)

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[test]'
	touch $(STAMP)

venv: $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check swarm schemas agents mcapio swarm_cli tests bench
	$(BIN)/mypy

# Everything: unit, integration (real processes), faults and the bench guards (~25 min).
test: lint
	$(BIN)/pytest -q --durations=25

# Lint and the unit tier only (the pure core, in process): a few minutes.
test-fast: lint
	$(BIN)/pytest -q -m unit

demo: $(STAMP)
	$(BIN)/swarm plan wbe --size 18x18 --cell 1 --lkp 9,9 --bearing 135 \
		--png recordings/fig3_wbe_maps.png --json > recordings/fig3_wbe_plan.json
	$(BIN)/swarm launch launch/paper_5uav.toml --time-scale 10 --view $(VIEW) --verify \
		--summary recordings/paper_5uav-summary.json
	@echo "wrote recordings/paper_5uav-summary.json, recordings/fig3_wbe_maps.png, recordings/fig3_wbe_plan.json"
	@echo "live view: it was served at ws://127.0.0.1:$(VIEW) while it ran (--view); watch one at 1x:"
	@echo "  $(BIN)/swarm launch launch/paper_5uav.toml --time-scale 1 --view $(VIEW)"
	@echo "  then Foxglove > Open connection > ws://localhost:$(VIEW), layout layouts/sar-swarm.foxglove.json"

clean:
	rm -rf $(VENV) build *.egg-info
