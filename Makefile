# fogen — see README.md. Every target sets up its own virtualenv (.venv).

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
EXAMPLES := examples/paper_second_order.yaml examples/chua_hartley.yaml examples/paper_second_order_sampled.yaml

.PHONY: demo test regen bench paper clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev,bench,sweep]'
	touch $(STAMP)

## demo: build and verify the paper's second-order example
demo: $(STAMP)
	$(BIN)/fogen build examples/paper_second_order.yaml
	$(BIN)/fogen verify examples/paper_second_order.yaml
	$(BIN)/fogen simulate examples/paper_second_order_tracking.yaml -o out/demo

## test: the whole test suite
test: $(STAMP)
	$(BIN)/python -m pytest -q

## regen: refresh the golden generated/ folders on purpose
regen: $(STAMP)
	for spec in $(EXAMPLES); do $(BIN)/fogen build --force $$spec || exit 1; done

## paper: the paper's simulation study, figures and claims table into docs/paper/
paper: $(STAMP)
	$(BIN)/fogen paper

## bench: benchmarks (timing lives here, never in tests)
bench: $(STAMP)
	$(BIN)/python benchmarks/bench_codegen.py

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
