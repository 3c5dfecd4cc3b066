# hapticli: set-up, demo, tests and studies. Every target installs what it needs into $(VENV).
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
OUT    ?= out
DEPTH  ?= 0.08   # the simulated objects' depth across the planar arm's plane (it cannot see it)

.PHONY: demo test bench accuracy peers explore bench-hardware paper sample-data clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $@

# the numba kernels, compiled once at install (a one-contact session recorded and detected calls every one
# of them) and cached by numba in __pycache__/, so that the demo does not spend its first minute compiling
KERNEL_SOURCES := $(shell grep -rl --include='*.py' 'from numba import' hapticli)
$(VENV)/.kernels: $(VENV)/.installed $(KERNEL_SOURCES)
	$(BIN)/hapticli record --sim stairs --contacts 1 --force -o $(VENV)/kernels.mcap
	$(BIN)/hapticli detect $(VENV)/kernels.mcap -o $(VENV)/kernels.ply
	touch $@

## demo: the simulated pipeline end to end (record, detect, reconstruct with and without normals, evaluate)
## into $(OUT)/, then a one-screen summary whose commands work as printed (from this directory)
demo: $(VENV)/.kernels
	@mkdir -p $(OUT)
	$(BIN)/hapticli record --sim stairs --seed 0 --force -o $(OUT)/stairs.mcap
	$(BIN)/hapticli detect $(OUT)/stairs.mcap -o $(OUT)/stairs_contacts.ply --plot $(OUT)/stairs_signals.png
	$(BIN)/hapticli reconstruct $(OUT)/stairs_contacts.ply -o $(OUT)/stairs.stl --depth $(DEPTH) --support-plane z=0 \
		--contour $(OUT)/stairs_contour.png --reference $(OUT)/stairs.mcap
	$(BIN)/hapticli reconstruct $(OUT)/stairs_contacts.ply -o $(OUT)/stairs_no_normals.stl --no-normals \
		--depth $(DEPTH) --support-plane z=0 --contour $(OUT)/stairs_no_normals_contour.png --reference $(OUT)/stairs.mcap
	$(BIN)/hapticli evaluate $(OUT)/stairs.stl $(OUT)/stairs.mcap --tau 2mm --plot $(OUT)/stairs_overlay.png \
		> $(OUT)/stairs_evaluation.txt
	$(BIN)/hapticli evaluate $(OUT)/stairs_no_normals.stl $(OUT)/stairs.mcap --tau 2mm \
		--plot $(OUT)/stairs_no_normals_overlay.png > $(OUT)/stairs_no_normals_evaluation.txt
	@echo
	@echo "The demo's outputs are in $(OUT)/ (a simulated session of the 'stairs' object, 15 touches):"
	@echo "  stairs.mcap                  the session (Foxglove opens it)"
	@echo "  stairs_contacts.ply          the 15 detected contacts; stairs_signals.png: the detector's channels"
	@echo "  stairs.stl                   the GPIS mesh with normals; stairs_contour.png: its profile over the true one"
	@echo "  stairs_no_normals.stl        positions only (the paper's baseline); stairs_no_normals_contour.png"
	@echo "  *_evaluation.txt, *_overlay.png   both meshes scored against the true shape"
	@awk '/^profile y=0 Chamfer-L1/ { mm[FILENAME] = $$4 * 1000 } END { \
		printf "profile Chamfer-L1 in the arm'"'"'s plane: %.2f mm with normals, %.2f mm without\n", \
		mm["$(OUT)/stairs_evaluation.txt"], mm["$(OUT)/stairs_no_normals_evaluation.txt"] }' \
		$(OUT)/stairs_evaluation.txt $(OUT)/stairs_no_normals_evaluation.txt
	@echo
	@echo "Next (the commands are in $(BIN)/; or run 'source $(BIN)/activate' once and drop the '$(BIN)/'):"
	@echo "  $(BIN)/hapticli info $(OUT)/stairs.mcap"
	@echo "  $(BIN)/hapticli evaluate $(OUT)/stairs.stl $(OUT)/stairs.mcap --json"
	@echo "  $(BIN)/hapticli record --sim halfpipe -o $(OUT)/halfpipe.mcap"
	@echo "  $(BIN)/hapticli --help"

## test: install with the test extras, lint, then run the whole suite
test: $(VENV)/.installed
	$(BIN)/ruff check hapticli tests benchmarks
	$(BIN)/ruff format --check hapticli tests benchmarks
	$(BIN)/python -m pytest -q

## bench: reconstruction cost and accuracy from 15 to 20,000 contacts (a table on stdout and in docs/benchmarks.md)
bench: $(VENV)/.installed
	@mkdir -p $(OUT)
	$(BIN)/python benchmarks/reconstruct.py > $(OUT)/reconstruct.md
	$(BIN)/python benchmarks/doc_tables.py docs/benchmarks.md reconstruct < $(OUT)/reconstruct.md

## accuracy: the GPIS accuracy table (Chamfer-L1 with and without normals), also into docs/accuracy.md
accuracy: $(VENV)/.installed
	@mkdir -p $(OUT)
	$(BIN)/python benchmarks/accuracy.py > $(OUT)/accuracy.md
	$(BIN)/python benchmarks/doc_tables.py docs/accuracy.md accuracy < $(OUT)/accuracy.md

## peers: hapticli against Open3D Poisson, the Carr RBF and GPyTorch, side by side, also into docs/peers.md
## (an hour or more on 2 cores)
$(VENV)/.peers: pyproject.toml $(VENV)/.installed
	$(BIN)/python -m pip install --quiet -e '.[test,peers]'
	touch $@

peers: $(VENV)/.peers
	@mkdir -p $(OUT)
	nice $(BIN)/python benchmarks/peers.py --json $(OUT)/peers.json > $(OUT)/peers.md
	$(BIN)/python benchmarks/doc_tables.py docs/peers.md peers < $(OUT)/peers.md
	nice $(BIN)/python benchmarks/peers_command.py > $(OUT)/peers_command.md
	$(BIN)/python benchmarks/doc_tables.py docs/peers.md peers-command < $(OUT)/peers_command.md

## explore: `record --explore` against the mesh-aware spread plan and a blind grid (issue 13): the table and
## the checks into docs/exploration.md, the figure docs/exploration.png (about 40 min on 2 cores; --quick: a few)
explore: $(VENV)/.installed
	@mkdir -p $(OUT)
	$(BIN)/python benchmarks/exploration.py --json $(OUT)/exploration.json --png docs/exploration.png \
		> $(OUT)/exploration.md
	$(BIN)/python benchmarks/doc_tables.py docs/exploration.md exploration < $(OUT)/exploration.md

## bench-hardware: frame rate, lost frames and TPDO rates of the emulated sensor and drives (60 s)
bench-hardware: $(VENV)/.installed
	$(BIN)/python benchmarks/hardware_rates.py --seconds 60

## paper: the paper's study (studies/paper.toml) on a local Dask cluster; writes $(OUT)/paper/, the table in docs/paper.md
paper: $(VENV)/.installed
	$(BIN)/hapticli study studies/paper.toml -o $(OUT)/paper
	$(BIN)/python benchmarks/paper.py $(OUT)/paper --doc docs/paper.md

## sample-data: regenerate sample_data/ (default simulated sessions, their contacts and reference meshes)
sample-data: $(VENV)/.installed
	for obj in stairs halfpipe; do \
		$(BIN)/hapticli record --sim $$obj --seed 0 --force -o sample_data/$$obj.mcap && \
		$(BIN)/hapticli detect sample_data/$$obj.mcap -o sample_data/$${obj}_contacts.ply && \
		$(BIN)/hapticli info sample_data/$$obj.mcap --reference sample_data/$$obj.stl > /dev/null || exit 1; \
	done

clean:
	rm -rf $(OUT) .pytest_cache
