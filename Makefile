# Two commands do all the set-up on a fresh machine: `make report` and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
BENCH_STAMP := $(VENV)/.bench-installed
PROFILE ?= paper

.PHONY: report reproduce test smoke unit bench clean venv fuzz book

$(STAMP): requirements.txt pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -r requirements.txt
	$(BIN)/python -m pip install -q --no-deps -e .
	touch $(STAMP)

venv: $(STAMP)

# every model loaded from the store (reports/store/) or, when missing or stale, trained and stored; every notebook
# executed under the profile, then the book (reports/book/index.html). RETRAIN="vae inbetween_mix" (or all) trains
# those anew. The planned schedule is printed first.
RETRAIN ?=
report: $(STAMP)
	$(BIN)/python -m humangen.pipeline --profile $(PROFILE) $(if $(strip $(RETRAIN)),--retrain $(RETRAIN))

# every model retrained from the data and the whole report run again, then compared with what it replaced
# (reports/reproduction.json and .md)
reproduce: $(STAMP)
	$(BIN)/python -m humangen.pipeline --profile $(PROFILE) --reproduce

# the unit tests (their output in build/unit-tests.log, shown when they end) beside a papermill smoke run of the whole
# pipeline (which trains every smoke model into the smoke store, mostly on one core, and writes into its own folder),
# then the stored notebooks under nbval: they load those models and their evaluation rows from the store, so the
# notebooks' cold work is done once, not twice; a notebook per pytest-xdist worker, one thread each, as the smoke
# profile's notebook_cores
test: $(STAMP)
	@mkdir -p build
	$(BIN)/python -m pytest -q tests > build/unit-tests.log 2>&1 & unit=$$!; \
	  trap 'kill $$unit 2>/dev/null' INT TERM; \
	  $(MAKE) smoke SMOKE_OUT=build/smoke-test; smoke=$$?; wait $$unit; u=$$?; cat build/unit-tests.log; \
	  OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 \
	    $(BIN)/python -m pytest -q -n 2 --dist loadfile --nbval-lax notebooks/; nb=$$?; \
	  echo "unit tests exit $$u, smoke pipeline exit $$smoke, nbval exit $$nb"; \
	  test $$u -eq 0 && test $$smoke -eq 0 && test $$nb -eq 0

# the whole pipeline with seconds-long trainings, its book in build/smoke/book/
SMOKE_OUT ?= build/smoke
smoke: $(STAMP)
	$(BIN)/python -m humangen.pipeline --profile smoke --out $(SMOKE_OUT) --check

# rebuild only the book from an existing run: make book OUT=reports
OUT ?= build/smoke
book: $(STAMP)
	$(BIN)/python -m humangen.pipeline.book --out $(OUT)

unit: $(STAMP)
	$(BIN)/python -m pytest -q tests

# the trame player (viz.show) in a real JupyterLab with its default settings, played from headless Chromium (about
# 2 minutes): installs the player extra and playwright into the venv, not a browser (apt-get install chromium, or
# HUMANGEN_CHROMIUM=path); fails where a tool is missing, where `make test` skips it. Screenshots: PLAYER_SHOTS=dir
PLAYER_SHOTS ?=
.PHONY: test-player
test-player: $(STAMP)
	$(BIN)/python -m pip install -q "trame-pyvista[jupyter]>=0.3.6" playwright
	HUMANGEN_PLAYER_E2E=require $(if $(PLAYER_SHOTS),HUMANGEN_PLAYER_SHOTS=$(PLAYER_SHOTS)) \
	  $(BIN)/python -m pytest -q -s -rs tests/test_player_jupyterlab.py

# the readers' fuzz tests with a long budget (the unit tests run the same tests with 2,000 examples)
fuzz: $(STAMP)
	HUMANGEN_FUZZ_EXAMPLES=50000 $(BIN)/python -m pytest -q tests/test_fuzz.py

# the peer BVH readers bench_load.py compares against, pinned in benchmarks/requirements.txt (not humangen's)
$(BENCH_STAMP): $(STAMP) benchmarks/requirements.txt
	$(BIN)/python -m pip install -q --no-deps -r benchmarks/requirements.txt
	touch $(BENCH_STAMP)

bench: $(BENCH_STAMP)
	$(BIN)/python benchmarks/bench_load.py
	$(BIN)/python benchmarks/bench_train.py
	$(BIN)/python benchmarks/bench_denormal.py
	$(BIN)/python benchmarks/bench_inbetween_step.py
	$(BIN)/python benchmarks/bench_rowcache.py
	$(BIN)/python benchmarks/bench_matching.py
	$(BIN)/python benchmarks/bench_agreement.py

clean:
	rm -rf build
