# exocompat: two commands on a fresh machine, `make demo` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
EXO    := $(VENV)/bin/exocompat
STAMP  := $(VENV)/.installed
DEMO_STUDY := data/synthetic/paper-cohort
DEMO_OUT   := reports/demo
SWING_STUDY := data/synthetic/armswing-bench
SWING_OUT   := reports/demo-armswing

.PHONY: install demo test test-fast test-browser lint bench clean

install: $(STAMP)

# Pinned install: every package version comes from constraints.txt, so CI and a new machine match.
# The development install includes the acquisition extras whose tests run without hardware
# (bts needs the vendor's .NET SDK and is left out).
$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -c constraints.txt -e '.[dev,ndi,lsl,c3d,xdf,viewer,view-test,parquet,export-test,dask]'
	touch $(STAMP)

# The main job on a generated cohort: the 8-subject paper cohort (Pan et al. 2023), then the arm-swing
# bench (Bloom et al.). `exocompat run` exits 1 when trials were excluded; the paper cohort has none.
demo: install
	$(EXO) synth --cohort paper-cohort --subjects 8 --seed 1 --out $(DEMO_STUDY) --force
	$(EXO) run $(DEMO_STUDY) --out $(DEMO_OUT)
	$(EXO) synth --cohort armswing-bench --seed 1 --out $(SWING_STUDY) --force
	$(EXO) run $(SWING_STUDY) --out $(SWING_OUT) --quiet

# Test files are shared out over two processes (pytest-xdist; a file's tests stay in one process,
# so its module fixtures are built once; the cohorts and runs that several files read are built
# once per run, tests/conftest.py). 780 CPU-s in all (945 before the shared fixtures).
test: install
	$(PY) -m pytest -q -n 2 --dist loadfile --no-loadscope-reorder

# Unit and stage tests only: no generated cohorts, study runs or real-time recordings (-m slow).
# Over two processes as well: about 95 CPU-s, 48-57 s on this idle 2-core machine.
test-fast: install
	$(PY) -m pytest -q -n 2 --dist loadfile --no-loadscope-reorder -m "not slow"

# The report's headless-browser test: installs Debian's chromium (needs root), then runs it.
test-browser: install
	command -v chromium >/dev/null 2>&1 || (apt-get update -qq && apt-get install -y -qq --no-install-recommends chromium)
	$(PY) -m pytest -q -m browser

lint: install
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

bench: install
	@for b in bench/*.py; do echo "== $$b"; $(PY) $$b || exit 1; done

clean:
	rm -rf $(VENV) $(DEMO_STUDY) $(DEMO_OUT) $(SWING_STUDY) $(SWING_OUT) .pytest_cache .ruff_cache
