# hapticli: set-up, demo, tests and studies. Every target installs what it needs into $(VENV).
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
OUT    ?= out

.PHONY: demo test bench accuracy bench-hardware paper sample-data clean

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

## bench: reconstruction cost and accuracy from 15 to 20,000 contacts (a table on stdout)
bench: $(VENV)/.installed
	$(BIN)/python benchmarks/reconstruct.py

## accuracy: the GPIS accuracy table of the README (Chamfer-L1 with and without normals)
accuracy: $(VENV)/.installed
	$(BIN)/python benchmarks/accuracy.py

## bench-hardware: frame rate, lost frames and TPDO rates of the emulated sensor and drives (60 s)
bench-hardware: $(VENV)/.installed
	$(BIN)/python benchmarks/hardware_rates.py --seconds 60

clean:
	rm -rf $(OUT) .pytest_cache
