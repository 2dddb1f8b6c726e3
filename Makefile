# Fresh machine with only python3: `make run` and `make test` create .venv and install everything
# (warp-lang, numpy, h5py, xarray, netCDF4, mpi4py, and the mpich wheel that provides mpiexec).
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
PYTEST_ARGS ?=

.PHONY: install run test lint bench-cpu clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e ".[dev]"
	@touch $(STAMP)

install: $(STAMP)

run: $(STAMP)
	$(BIN)/scourhpc run dambreak2d --device cpu --out runs/dambreak2d --overwrite --no-progress
	@echo "outputs: runs/dambreak2d/ (gauges.nc, particles/particles.xdmf, run.json)"
	$(BIN)/scourhpc plot runs/dambreak2d

test: $(STAMP)
	$(BIN)/python -m pytest $(PYTEST_ARGS)

lint: $(STAMP)
	$(BIN)/ruff check scourhpc tests workflows postproc

bench-cpu: $(STAMP)
	$(BIN)/python workflows/bench/bench_cpu.py

clean:
	rm -rf $(VENV) runs .pytest_cache
