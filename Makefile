# fogen — see README.md. Every target sets up its own virtualenv (.venv).

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
EXAMPLES := examples/paper_second_order.yaml examples/chua_hartley.yaml examples/paper_second_order_sampled.yaml

EXTRAS := dev,bench,sweep,fmu
LOCK := constraints.txt

.PHONY: demo test soak regen bench paper paper-deployable lock clean

# the environment of the tests: the locked versions of constraints.txt (`make lock` refreshes them)
$(STAMP): pyproject.toml $(LOCK)
	$(PYTHON) -m venv $(VENV)
	PIP_CONSTRAINT=$(abspath $(LOCK)) $(BIN)/pip install --quiet --upgrade pip
	PIP_CONSTRAINT=$(abspath $(LOCK)) $(BIN)/pip install --quiet -e '.[$(EXTRAS)]'
	touch $(STAMP)

## lock: resolve the newest versions pyproject.toml allows in a fresh virtualenv and pin them in constraints.txt
lock:
	rm -rf .lockenv
	$(PYTHON) -m venv .lockenv
	.lockenv/bin/pip install --quiet --upgrade pip
	.lockenv/bin/pip install --quiet -e '.[$(EXTRAS)]'
	{ echo "# The exact versions \`make test\` and CI install (pip -c constraints.txt). Refresh with \`make lock\`."; \
	  echo "# The wheel keeps the ranges of pyproject.toml; this file pins the test environment only."; \
	  .lockenv/bin/pip freeze --all --exclude-editable | sort -f; } > $(LOCK).tmp
	mv $(LOCK).tmp $(LOCK)
	rm -rf .lockenv

## demo: build and verify the paper's Example 1 (tracking) and its `sampled` preset, simulate both as they
## ship (sampled mode), one comparison line each and an overlay figure of u, x1 against r and z1
## (out/demo/demo_overlay.png)
demo: $(STAMP)
	$(BIN)/python scripts/demo.py -o out/demo

## test: the whole test suite, on TEST_WORKERS pytest-xdist workers (default 2; each test file on one
## worker, in its order: module fixtures are built once; 1 runs it in this process)
TEST_WORKERS ?= 2
test: $(STAMP)
	$(BIN)/python -m pytest -q $(if $(filter 1,$(TEST_WORKERS)),,-n $(TEST_WORKERS) --dist loadfile)

## soak: the long checks kept out of `make test` (CI runs them after it): 10^7 controller steps under
## ASan + UBSan in double and 10^6 in float, and 1.2e6 samples of the on-target differentiator
soak: $(STAMP)
	$(BIN)/python benchmarks/soak.py --precision double --steps 1e7
	$(BIN)/python benchmarks/soak.py --precision float --steps 1e6
	$(BIN)/python benchmarks/differentiator_long_run.py --samples 1200000

## regen: refresh the golden generated/ folders on purpose
regen: $(STAMP)
	for spec in $(EXAMPLES); do $(BIN)/fogen build --force $$spec || exit 1; done

## paper: the paper's simulation study, figures and claims table into docs/paper/, and the real-plant page
## docs/paper/real_plant.md (noise x actuator limit; a few minutes)
paper: $(STAMP)
	$(BIN)/fogen paper

## paper-deployable: the long runs of the deployable table (600 s) and the 1e4 s goals into docs/paper/deployable/
paper-deployable: $(STAMP)
	$(BIN)/fogen paper --deployable

## bench: run the benchmarks into docs/benchmarks.md (timing lives there, never in tests)
bench: $(STAMP)
	$(BIN)/python benchmarks/report.py

clean:
	rm -rf $(VENV) .lockenv build *.egg-info .pytest_cache
