# sigqd: make test | make reproduce [PROFILE=quick] [SCHEDULER=tcp://HOST:8786] | make bench | make lab
PROFILE ?= paper
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip
STAMP := $(VENV)/.installed
export NUMBA_CACHE_DIR := $(CURDIR)/.numba_cache
export PYTHONPATH := $(CURDIR)
export MPLBACKEND := Agg

.PHONY: venv test reproduce bench lab clean

venv: $(STAMP)

# Rebuilt whenever environment.txt changes: torch first (the CPU build), then the
# rest, then iisignature, whose setup.py needs numpy already installed.
$(STAMP): environment.txt
	@command -v $(PYTHON) >/dev/null || { echo "error: $(PYTHON) not found; run with PYTHON=/path/to/python3.11"; exit 1; }
	rm -rf $(VENV)
	$(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q $$(grep -E '^(torch|setuptools|wheel)==' environment.txt)
	grep -vE '^(iisignature)==' environment.txt > $(VENV)/requirements-main.txt
	$(PIP) install -q -r $(VENV)/requirements-main.txt
	$(PIP) install -q --no-build-isolation $$(grep -E '^iisignature==' environment.txt)
	echo "$(CURDIR)" > $$($(PY) -c "import sysconfig; print(sysconfig.get_paths()['purelib'])")/sigqd.pth
	$(PY) -m ipykernel install --sys-prefix --name sigqd --display-name "Python (sigqd)" >/dev/null
	touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q tests

reproduce: $(STAMP)
	$(PY) -m sigqd_utils.pipeline --profile $(PROFILE) $(if $(SCHEDULER),--scheduler $(SCHEDULER))

bench: $(STAMP)
	$(PY) benchmarks/engine.py
	$(PY) benchmarks/step_profile.py
	$(PY) benchmarks/signature.py
	$(PY) benchmarks/robustness.py --profile $(PROFILE)
	$(PY) benchmarks/rl.py --profile $(PROFILE)
	$(PY) benchmarks/study.py --profile $(PROFILE)

lab: $(STAMP)
	$(VENV)/bin/jupyter lab notebooks

clean:
	rm -rf $(VENV) .numba_cache
