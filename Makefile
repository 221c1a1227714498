# Every target builds its own environment from nothing, so a fresh clone needs only python3.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test lint bench report docs clean

$(STAMP): pyproject.toml
	test -d $(VENV) || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip
	$(BIN)/python -m pip install -e '.[dev]'
	touch $(STAMP)

# Training ends on validation roads; the benchmark it prints last, on the evaluation roads, is
# train.py evaluate's, on a fresh folder each time so that a second run does not meet the first.
run: $(STAMP)
	dir=$$($(BIN)/python -c 'from agents.runs import fresh_run_dir; print(fresh_run_dir("results/ppo-seed0"))') && \
	$(BIN)/python train.py --run-dir $$dir && \
	$(BIN)/python train.py evaluate --model $$dir --out $$dir

test: $(STAMP)
	$(BIN)/python -m ruff check .
	$(BIN)/python -m ruff format --check .
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/python -m benchmarks.env_speed
	$(BIN)/python -m benchmarks.bouc_wen_speed

report: $(STAMP)
	$(BIN)/python train.py report

# the documentation site, into site/; any warning (broken link or anchor, docstring) fails it
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/python -m mkdocs build --strict

clean:
	rm -rf $(VENV) results build site *.egg-info
