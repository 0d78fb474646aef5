# trajgen — every target creates .venv (pinned versions) when it is missing.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed

.PHONY: demo test bench lint venv clean samples mutation

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/trajgen run cells/pa10_roughing.yaml cad_samples/reference_last/roughing.csv --out out/demo
	$(BIN)/trajgen run cells/abb_finishing.yaml cad_samples/reference_last/cream.csv --tool brush --out out/demo_finishing

test: $(STAMP)
	$(BIN)/ruff check trajgen tests bench scripts examples
	$(BIN)/python -m pytest --durations=25

bench: $(STAMP)
	$(BIN)/python bench/run_all.py

lint: $(STAMP)
	$(BIN)/ruff check trajgen tests bench scripts examples

# mutation testing of trajgen verify's checks ([tool.mutmut] in pyproject.toml; docs/verify.md):
# mutants/ is mutmut's working folder, bench/results/mutation.json the figures and the survivors
mutation: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[dev,mutation]'
	start=$$(date +%s); $(BIN)/mutmut run --max-children $(or $(JOBS),2) && \
	  $(BIN)/python bench/mutation_report.py --wall-s $$(( $$(date +%s) - start ))

samples: $(STAMP)
	$(BIN)/python scripts/make_cad_samples.py

clean:
	rm -rf out .pytest_cache
