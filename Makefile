# Every target builds its own environment from nothing, so a fresh clone needs only python3.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

# Python caches the bytecode of what it imports (torch's thousands of modules) even where
# the environment sets PYTHONDONTWRITEBYTECODE (some containers do): without the
# cache every process compiles torch, SB3 and scipy from source again, about 5 s each, and the
# test suite starts dozens of processes. The caches go into .venv and the ignored __pycache__/.
unexport PYTHONDONTWRITEBYTECODE
# One BLAS/OpenMP thread per process: pytest runs one worker per core, and a multi-threaded
# BLAS (numpy's and scipy's OpenBLAS wake their threads for some small linear algebra, then
# spin) or torch's OpenMP pool in each worker only takes the other worker's core. The
# trainings set one torch thread themselves; a value already in the environment wins.
export OMP_NUM_THREADS ?= 1
export OPENBLAS_NUM_THREADS ?= 1
export MKL_NUM_THREADS ?= 1

.PHONY: run test test-oldest test-slow test-all bench report docs clean

$(STAMP): pyproject.toml
	test -d $(VENV) || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip
	# no .pyc precompilation of the ~150 packages (torch alone is thousands of files): it halves
	# the install, and Python compiles what it imports on first use
	$(BIN)/python -m pip install --no-compile -e '.[dev]'
	# numba's cache of the physics kernels, compiled once here (about a minute of CPU) rather
	# than inside the first training's clock or in every pytest worker at once
	$(BIN)/python -m agents.cli.warmup
	touch $(STAMP)

# Training ends on validation roads; the benchmark it prints last, on the evaluation roads, is
# train.py evaluate's, of the policy the run kept (best/: its best validation evaluation), on a
# fresh folder each time so that a second run does not meet the first.
run: $(STAMP)
	dir=$$($(BIN)/python -c 'from agents.training.runs import fresh_run_dir; print(fresh_run_dir("results/ppo-seed0"))') && \
	$(BIN)/python train.py --run-dir $$dir && \
	$(BIN)/python train.py evaluate --model $$dir/best --out $$dir

# one pytest worker per CPU; a file's tests stay on one worker (they share module fixtures)
PYTEST := $(BIN)/python -m pytest -n auto --dist loadfile

# lint, then the fast tier (everything not marked slow)
test: $(STAMP)
	$(BIN)/python -m ruff check .
	$(BIN)/python -m ruff format --check .
	$(PYTEST)

# The oldest supported versions (tests/oldest-constraints.txt, pinned exactly) in a venv of
# their own, with the package installed without extras (no torch), then the torch-free core
# tests. An explicit list of the test files whose imports need only the runtime dependencies
# (and hypothesis), rather than a marker on every other file: most other files import torch,
# stable-baselines3 or the training code at module level, so a marker could not keep them
# from failing at collection; a new torch-free test file is added here by hand. Inside these
# files the tests that need the training extras carry the `train` marker and are left out.
# numba's cache goes into .venv-oldest: one cache file per function holds one numba version's
# code, so sharing mr_suspension_env/__pycache__ with .venv would recompile the core (about a
# minute) at every switch between `make test` and `make test-oldest`.
VENV_OLDEST := .venv-oldest
BIN_OLDEST := $(VENV_OLDEST)/bin
STAMP_OLDEST := $(VENV_OLDEST)/.installed
CORE_TESTS := $(addprefix tests/test_,$(addsuffix .py,analysis bouc_wen bouc_wen_env core env \
	fuzz full_car_env full_car_physics metrics model mr_damper params preview \
	reference_trajectories rendering road sensors stationary vector_env))

$(STAMP_OLDEST): pyproject.toml tests/oldest-constraints.txt
	test -d $(VENV_OLDEST) || $(PY) -m venv $(VENV_OLDEST)
	$(BIN_OLDEST)/python -m pip install --upgrade pip
	$(BIN_OLDEST)/python -m pip install --no-compile -c tests/oldest-constraints.txt -e . \
		pytest pytest-xdist hypothesis
	touch $(STAMP_OLDEST)

test-oldest: $(STAMP_OLDEST)
	$(BIN_OLDEST)/python -c 'import gymnasium, llvmlite, numba, numpy, scipy; \
		print(*(f"{m.__name__} {m.__version__}" for m in (numba, llvmlite, numpy, scipy, gymnasium)))'
	NUMBA_CACHE_DIR=$(VENV_OLDEST)/numba-cache $(BIN_OLDEST)/python -m pytest -n auto \
		--dist loadfile -m 'not slow and not train' $(CORE_TESTS)

# the slow tier: trainings in subprocesses, PostgreSQL (when MR_TEST_POSTGRES_URL or the
# server binaries are there), the headline numbers recomputed, and the fuzzing at full budget
test-slow: $(STAMP)
	$(PYTEST) -m slow
	MR_FUZZ_SCALE=1 $(PYTEST) tests/test_fuzz.py

# the full suite
test-all: test test-slow

bench: $(STAMP)
	$(BIN)/python -m benchmarks.env_speed
	$(BIN)/python -m benchmarks.bouc_wen_speed
	$(BIN)/python -m benchmarks.full_car_speed

report: $(STAMP)
	$(BIN)/python train.py report

# the documentation site, into site/; any warning (broken link or anchor, docstring) fails it
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/python -m mkdocs build --strict

clean:
	rm -rf $(VENV) $(VENV_OLDEST) results build site *.egg-info
