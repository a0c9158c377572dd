# fogen — see README.md. Every target sets up its own virtualenv (.venv).

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
EXAMPLES := examples/paper_second_order.yaml examples/chua_hartley.yaml examples/paper_second_order_sampled.yaml

.PHONY: demo test regen bench paper paper-deployable clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev,bench,sweep]'
	touch $(STAMP)

## demo: build and verify the paper's Example 1 (tracking) and its `sampled` preset, simulate both as they
## ship (sampled mode), one comparison line each and an overlay plot of u (out/demo/demo_u_overlay.png)
demo: $(STAMP)
	$(BIN)/python scripts/demo.py -o out/demo

## test: the whole test suite
test: $(STAMP)
	$(BIN)/python -m pytest -q

## regen: refresh the golden generated/ folders on purpose
regen: $(STAMP)
	for spec in $(EXAMPLES); do $(BIN)/fogen build --force $$spec || exit 1; done

## paper: the paper's simulation study, figures and claims table into docs/paper/ (a few minutes)
paper: $(STAMP)
	$(BIN)/fogen paper

## paper-deployable: the long runs of the deployable table (600 s) and the 1e4 s goals into docs/paper/deployable/
paper-deployable: $(STAMP)
	$(BIN)/fogen paper --deployable

## bench: run the benchmarks into docs/benchmarks.md (timing lives there, never in tests)
bench: $(STAMP)
	$(BIN)/python benchmarks/report.py

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
