# hapticli: set-up, demo, tests and studies. Every target installs what it needs into $(VENV).
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
OUT    ?= out

.PHONY: demo test lint bench paper sample-data clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $@

## demo: the simulated pipeline end to end; outputs in $(OUT)/
demo: $(VENV)/.installed
	@mkdir -p $(OUT)
	$(BIN)/hapticli reconstruct sample_data/stairs_contacts.ply -o $(OUT)/stairs.stl --contour $(OUT)/stairs_contour.png
	@echo "demo outputs in $(OUT)/: stairs.stl (reconstructed mesh), stairs_contour.png (contour, contacts, normals)"

## test: install with the test extras, lint, then run the whole suite
test: $(VENV)/.installed
	$(BIN)/ruff check hapticli tests benchmarks
	$(BIN)/python -m pytest -q

bench: $(VENV)/.installed
	$(BIN)/python benchmarks/reconstruct.py

clean:
	rm -rf $(OUT) .pytest_cache
