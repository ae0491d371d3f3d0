# vil: every target works as the first command on a fresh clone.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
# inside `make reproduce` (VIL_FORKSERVER set by tools/forkserver.py): every stage through
# the fork server, which imports the libraries once; else a fresh process per stage
VIL    := $(if $(VIL_FORKSERVER),$(BIN)/python -S -E tools/forkserver.py vil $(BIN)/vil,$(BIN)/vil)
export PYTHONHASHSEED := 0
export MPLBACKEND := Agg
# Every stage is a fresh interpreter: let the first one that imports a module cache its
# bytecode for the others (an environment that forbids it recompiles vilcli in each stage).
export PYTHONDONTWRITEBYTECODE :=
# Independent stages run side by side (JOBS=1: one at a time); each stage's output is
# printed in one piece when it ends, so the log reads as in a sequential run.
JOBS ?= 2
ifeq ($(MAKELEVEL),0)
MAKEFLAGS += --jobs=$(JOBS) --output-sync=target
endif

.PHONY: install lock test test-kernels lint format bench reproduce reproduce-outputs beyond video \
	goldens clean \
	FORCE

install: $(STAMP)

# The exact versions CI tested: requirements.lock (pip-compile, with hashes), then vilcli itself.
$(STAMP): pyproject.toml requirements.lock
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet --require-hashes -r requirements.lock
	$(BIN)/python -m pip install --quiet --no-deps -e .
	touch $@

# Refresh requirements.lock from pyproject.toml's ranges (newest versions from PyPI; review
# the diff, run `make test`, commit). pip-tools runs in its own venv; local pip indexes and
# wheel folders are ignored so that the lock holds PyPI's files and hashes only.
LOCKVENV := .venv-lock
lock:
	test -x $(LOCKVENV)/bin/python || $(PYTHON) -m venv $(LOCKVENV)
	$(LOCKVENV)/bin/python -m pip install --quiet --upgrade pip pip-tools
	env -u PIP_FIND_LINKS PIP_CONFIG_FILE=/dev/null $(LOCKVENV)/bin/pip-compile --quiet \
		--strip-extras --extra dev --extra lasa --generate-hashes --allow-unsafe \
		--no-emit-index-url --no-emit-find-links -o requirements.lock pyproject.toml

test: $(STAMP)
	$(BIN)/python -m pytest -q

# The regression suite (refits of both paper pipelines) under other OpenBLAS kernel
# families than this CPU's: the learned models must not depend on the BLAS kernel.
KERNELS ?= Haswell Nehalem
test-kernels: $(STAMP)
	for k in $(KERNELS); do \
		echo "OPENBLAS_CORETYPE=$$k"; \
		OPENBLAS_CORETYPE=$$k $(BIN)/python -m pytest -q -p no:cacheprovider tests/regression \
			|| exit 1; \
	done

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

bench: $(STAMP)
	$(VIL) bench all

clean:
	rm -rf out bench-out

# --------------------------------------------------------------------------- reproduce
# The paper's two experiments, stage by stage. Every stage is a file target that depends
# on its inputs and on its own section of the pipeline file (out/*/params/STAGE.yaml,
# rewritten only when that section changes), so a second `make reproduce` does nothing
# and editing one stage's parameters reruns only what depends on it.
C  := out/constraints
P  := out/point-to-point
PC := pipelines/paper-constraints.yaml
PP := pipelines/paper-point-to-point.yaml
SCEN := examples/scenarios
# the code is an input of every stage too: a change to vilcli reruns the experiments
CODE := $(shell find vilcli -name '*.py' -o -name '*.xml') pyproject.toml

REPORT := out/REPORT.md out/REPORT.html out/REPORT-arm.png
# The stages run in a sub-make beside a fork server (tools/forkserver.py): a stage's process
# is forked from one that imported numpy, typer, vilcli, scipy, matplotlib, numba and
# mujoco once, where a fresh one spends 0.5-3 s on them (the same outputs, byte for byte).
# FORKSERVER=0: a fresh process per stage. Not for `make -n` (it would run the sub-make).
FORKSERVER ?= 1
DRYRUN := $(findstring n,$(firstword -$(MAKEFLAGS)))
SERVE = $(if $(or $(DRYRUN),$(VIL_FORKSERVER),$(filter 0,$(FORKSERVER))),,\
	$(BIN)/python tools/forkserver.py run --)
reproduce: | $(STAMP)
	+@$(SERVE) $(MAKE) --no-print-directory reproduce-outputs
reproduce-outputs: $(REPORT)

# An order-only hint for make -j2: the short stages beside the longest chain (fit ->
# stiffness -> simulate -> compare -> report), the rollouts, the metrics and the
# normalised stiffness, wait for the comparison of the runs. GNU make otherwise gives a
# free slot to the stages that have waited longest for one, ahead of the chain's next
# stage (measured: the comparison started 2.5-2.8 s late, behind five of them); after
# it they take 1 s before the report.
AFTER_CHAIN = | $(COMPARE_FIGS)

SECTIONS := ingest preprocess fit rollout evaluate stiffness
$(addprefix $(C)/params/,$(addsuffix .yaml,$(SECTIONS))) &: FORCE | $(STAMP)
	@$(BIN)/python tools/stamp.py $(PC) $(C)/params
$(addprefix $(P)/params/,$(addsuffix .yaml,$(SECTIONS) stiffness_normalised)) &: FORCE | $(STAMP)
	@$(BIN)/python tools/stamp.py $(PP) $(P)/params

# Every file a stage writes is a target of its rule (grouped targets, &:): the manifest,
# its payload, its side files (MCAP logs) and its figures. A stage writes them as one
# transaction with the manifest last, so a run killed part-way leaves a target missing
# (or older than an input) and the next make reruns that stage.
# the figure keys of `vil stiffness --figures` and their file names (vilcli.plots.stiffness)
FIG_fig1 := fig1-stiffness-curve
FIG_fig2a := fig2a-demos-gmm
FIG_fig2b := fig2b-motion-sigma
FIG_fig2c := fig2c-stiffness
FIG_fig3c := fig3c-sigma-eigenvalues
FIG_fig3d := fig3d-stiffness-eigenvalues
C_STIFF_FIGS := fig1 fig2a fig2b fig2c fig3c fig3d
P_STIFF_FIGS := fig2a fig2b fig2c fig3c
P_NORM_FIGS := fig3d
comma := ,
space := $(subst ,, )
# $(call artifact,DIR/NAME): NAME.yaml and NAME.npz;
# $(call stiff_figs,DIR,STEM,KEYS): the figure files of those keys
artifact = $(1).yaml $(1).npz
stiff_figs = $(foreach k,$(3),$(1)/plots/$(2)-$(FIG_$(k)).png)
COMPARE_FIGS := $(foreach f,error impulse stiffness path3d,$(P)/plots/compare-$(f).png)
STILL := $(P)/run-variable-still.png

# -- Sec. 3.1, Fig. 2: task constraints (2-D)
$(call artifact,$(C)/demos) &: $(C)/params/ingest.yaml $(wildcard examples/constraints-2d/*.csv) \
		$(CODE) | $(STAMP)
	$(VIL) ingest -c $< -o $(C)/demos.yaml
$(call artifact,$(C)/train) &: $(C)/params/preprocess.yaml $(C)/demos.yaml
	$(VIL) preprocess $(C)/demos.yaml -c $< -o $(C)/train.yaml
$(call artifact,$(C)/model) $(C)/plots/model-field.png &: $(C)/params/fit.yaml $(C)/train.yaml
	$(VIL) fit $(C)/train.yaml -c $< -o $(C)/model.yaml --plots $(C)/plots
$(call artifact,$(C)/stiffness) $(call stiff_figs,$(C),stiffness,$(C_STIFF_FIGS)) &: \
		$(C)/params/stiffness.yaml \
		$(C)/model.yaml $(C)/train.yaml
	$(VIL) stiffness $(C)/model.yaml --demos $(C)/train.yaml -c $< -o $(C)/stiffness.yaml \
		--plots $(C)/plots
$(call artifact,$(C)/rollout) &: $(C)/params/rollout.yaml $(C)/model.yaml $(C)/train.yaml \
		$(AFTER_CHAIN)
	$(VIL) rollout $(C)/model.yaml --demos $(C)/train.yaml -c $< -o $(C)/rollout.yaml
$(call artifact,$(C)/metrics) &: $(C)/params/evaluate.yaml $(C)/model.yaml $(C)/train.yaml \
		$(AFTER_CHAIN)
	$(VIL) evaluate $(C)/model.yaml $(C)/train.yaml -c $< -o $(C)/metrics.yaml

# -- Sec. 3.2, Fig. 3-5: point-to-point (3-D) and the robot
$(call artifact,$(P)/demos) &: $(P)/params/ingest.yaml \
		$(wildcard examples/point-to-point-3d/mcap/*.mcap) $(CODE) | $(STAMP)
	$(VIL) ingest -c $< -o $(P)/demos.yaml
$(call artifact,$(P)/train) &: $(P)/params/preprocess.yaml $(P)/demos.yaml
	$(VIL) preprocess $(P)/demos.yaml -c $< -o $(P)/train.yaml
$(call artifact,$(P)/model) $(P)/plots/model-field.png &: $(P)/params/fit.yaml $(P)/train.yaml
	$(VIL) fit $(P)/train.yaml -c $< -o $(P)/model.yaml --plots $(P)/plots
# One figure, one file: Fig. 1 is the constraints experiment's (the same eq. 10-11
# parameters), Fig. 3d comes from the normalised stiffness, and the figures that do not
# depend on the stiffness parameters (2a, 2b, 3c) are drawn once, by the robot's.
# The robot's stiffness and its figures are two stages (the figures-only form of vil
# stiffness: no -o): the simulation needs the artifact only, and the figures (3 of the
# stage's 4 s) are then drawn beside it instead of before it.
$(call artifact,$(P)/stiffness) &: $(P)/params/stiffness.yaml $(P)/model.yaml $(P)/train.yaml
	$(VIL) stiffness $(P)/model.yaml --demos $(P)/train.yaml -c $< -o $(P)/stiffness.yaml
$(call stiff_figs,$(P),stiffness,$(P_STIFF_FIGS)) &: \
		$(P)/params/stiffness.yaml $(P)/model.yaml $(P)/train.yaml
	$(VIL) stiffness $(P)/model.yaml --demos $(P)/train.yaml -c $< --plots $(P)/plots \
		--figures $(subst $(space),$(comma),$(P_STIFF_FIGS))
$(call artifact,$(P)/stiffness-normalised) \
		$(call stiff_figs,$(P),stiffness-normalised,$(P_NORM_FIGS)) &: \
		$(P)/params/stiffness_normalised.yaml $(P)/model.yaml $(P)/train.yaml \
		$(AFTER_CHAIN)
	$(VIL) stiffness $(P)/model.yaml --demos $(P)/train.yaml -c $< \
		-o $(P)/stiffness-normalised.yaml --plots $(P)/plots --figures $(P_NORM_FIGS)
$(call artifact,$(P)/rollout) &: $(P)/params/rollout.yaml $(P)/model.yaml $(P)/train.yaml \
		$(AFTER_CHAIN)
	$(VIL) rollout $(P)/model.yaml --demos $(P)/train.yaml -c $< -o $(P)/rollout.yaml
$(call artifact,$(P)/metrics) &: $(P)/params/evaluate.yaml $(P)/model.yaml $(P)/train.yaml \
		$(AFTER_CHAIN)
	$(VIL) evaluate $(P)/model.yaml $(P)/train.yaml -c $< -o $(P)/metrics.yaml
# the run logs are stamped from a fixed start time, so the same run gives the same bytes
START_TIME := 2014-11-12T09:00:00Z
$(call artifact,$(P)/run-variable) $(P)/run-variable.mcap &: $(SCEN)/paper-variable.yaml \
		$(P)/model.yaml $(P)/stiffness.yaml
	$(VIL) simulate $(P)/model.yaml --stiffness $(P)/stiffness.yaml --scenario $< \
		-o $(P)/run-variable.yaml --mcap $(P)/run-variable.mcap --start-time $(START_TIME)
$(call artifact,$(P)/run-constant) $(P)/run-constant.mcap &: $(SCEN)/paper-constant.yaml \
		$(P)/model.yaml
	$(VIL) simulate $(P)/model.yaml --scenario $< -o $(P)/run-constant.yaml \
		--mcap $(P)/run-constant.mcap --start-time $(START_TIME)
$(COMPARE_FIGS) &: $(P)/run-constant.yaml $(P)/run-variable.yaml $(P)/train.yaml
	$(VIL) compare $(P)/run-constant.yaml $(P)/run-variable.yaml --demos $(P)/train.yaml \
		--plots $(P)/plots
# The report's picture of the arm, a stage of its own (about 1 s of offscreen rendering)
# so that it is drawn beside the comparison instead of after everything else; where no
# offscreen OpenGL exists it is a placeholder PNG that says so, as the report's own is.
# Beside the run, not in plots/ (the report lists every PNG there as a figure).
$(STILL): $(P)/run-variable.yaml
	$(VIL) still $< -o $@ --placeholder-ok

# In the order make starts them when a job slot is free: the longest chain first (the
# robot's: stiffness -> simulate -> compare), the short side stages last.
C_ALL := $(foreach a,demos train model stiffness rollout metrics,$(call artifact,$(C)/$(a))) \
	$(C)/plots/model-field.png $(call stiff_figs,$(C),stiffness,$(C_STIFF_FIGS))
P_ALL := $(foreach a,demos train model stiffness run-variable run-constant, \
		$(call artifact,$(P)/$(a))) \
	$(P)/run-variable.mcap $(P)/run-constant.mcap $(P)/plots/model-field.png \
	$(call stiff_figs,$(P),stiffness,$(P_STIFF_FIGS)) $(COMPARE_FIGS) $(STILL) \
	$(foreach a,stiffness-normalised rollout metrics,$(call artifact,$(P)/$(a))) \
	$(call stiff_figs,$(P),stiffness-normalised,$(P_NORM_FIGS))

# --------------------------------------------------------------------------- beyond
# Beyond the paper (issue 15): the constraints task lifted onto the arm
# (examples/constraints-3d), its K(x), K(t) and across-motion stiffness, the across
# stiffness of the point-to-point task, and the delay, passivity and variability studies
# as sweeps (examples/sweeps/beyond-*.yaml) on a Dask LocalCluster of BEYOND_WORKERS
# workers; then the report with its "Beyond the paper" section. `make beyond` runs all of
# make reproduce too (the report has both).
B  := out/beyond
BC := $(B)/constraints-3d
BP := $(B)/point-to-point
PB := pipelines/beyond-the-paper.yaml
SW := examples/sweeps
BEYOND_WORKERS ?= 2
B_SECTIONS := ingest preprocess fit stiffness stiffness_time stiffness_across stiffness_p2p_across
$(addprefix $(BC)/params/,$(addsuffix .yaml,$(B_SECTIONS))) &: FORCE | $(STAMP)
	@$(BIN)/python tools/stamp.py $(PB) $(BC)/params
$(call artifact,$(BC)/demos) &: $(BC)/params/ingest.yaml $(wildcard examples/constraints-3d/*.csv) \
		$(CODE) | $(STAMP)
	$(VIL) ingest -c $< -o $(BC)/demos.yaml
$(call artifact,$(BC)/train) &: $(BC)/params/preprocess.yaml $(BC)/demos.yaml
	$(VIL) preprocess $(BC)/demos.yaml -c $< -o $(BC)/train.yaml
$(call artifact,$(BC)/model) &: $(BC)/params/fit.yaml $(BC)/train.yaml
	$(VIL) fit $(BC)/train.yaml -c $< -o $(BC)/model.yaml
$(call artifact,$(BC)/stiffness) &: $(BC)/params/stiffness.yaml $(BC)/model.yaml $(BC)/train.yaml
	$(VIL) stiffness $(BC)/model.yaml --demos $(BC)/train.yaml -c $< -o $(BC)/stiffness.yaml
$(call artifact,$(BC)/stiffness-time) &: $(BC)/params/stiffness_time.yaml $(BC)/model.yaml \
		$(BC)/train.yaml
	$(VIL) stiffness $(BC)/model.yaml --demos $(BC)/train.yaml -c $< -o $(BC)/stiffness-time.yaml
$(call artifact,$(BC)/stiffness-across) &: $(BC)/params/stiffness_across.yaml $(BC)/model.yaml \
		$(BC)/train.yaml
	$(VIL) stiffness $(BC)/model.yaml --demos $(BC)/train.yaml -c $< \
		-o $(BC)/stiffness-across.yaml
$(call artifact,$(BP)/stiffness-across) &: $(BC)/params/stiffness_p2p_across.yaml \
		$(P)/model.yaml $(P)/train.yaml
	@mkdir -p $(BP)
	$(VIL) stiffness $(P)/model.yaml --demos $(P)/train.yaml -c $< -o $(BP)/stiffness-across.yaml
BC_MODEL := $(call artifact,$(BC)/model)
BC_STATE := $(call artifact,$(BC)/stiffness) $(call artifact,$(BC)/stiffness-time)
# $(call sweep,NAME,inputs): out/beyond/NAME.yaml from examples/sweeps/beyond-NAME.yaml
define sweep
$(call artifact,$(B)/$(1)) &: $(SW)/beyond-$(1).yaml examples/scenarios/beyond-$(1).yaml $(2)
	$$(VIL) sweep $$< -o $(B)/$(1).yaml --workers $(BEYOND_WORKERS)
endef
$(eval $(call sweep,delay,$(BC_MODEL) $(BC_STATE)))
$(eval $(call sweep,passivity,$(BC_MODEL) $(BC_STATE)))
$(eval $(call sweep,variability-constraints,$(BC_MODEL) $(call artifact,$(BC)/stiffness) \
	$(call artifact,$(BC)/stiffness-across)))
$(eval $(call sweep,variability-p2p,$(call artifact,$(P)/model) $(call artifact,$(P)/stiffness) \
	$(call artifact,$(BP)/stiffness-across)))
B_ALL := $(foreach s,delay passivity variability-constraints variability-p2p,$(call artifact,$(B)/$(s)))

# the report includes the beyond section whenever the studies are there; `make beyond` makes
# them prerequisites of the report (BEYOND=1), so the report follows them
beyond: | $(STAMP)
	$(MAKE) reproduce BEYOND=1

# the report, its HTML page and the still frame of the arm, written together
$(REPORT) &: $(P_ALL) $(C_ALL) $(if $(BEYOND),$(B_ALL))
	$(VIL) report --constraints $(C) --point-to-point $(P) --still $(STILL) \
		$(if $(wildcard $(B)/delay.yaml),--beyond $(B)) -o out/REPORT.md

# The paper's variable-stiffness run as an MP4 (H.264, 1280x720 at 30 fps; a few minutes:
# every frame is rendered offscreen). Not part of reproduce: the report needs one frame only.
VIDEO := $(P)/run-variable.mp4
video: $(VIDEO)
$(VIDEO): $(SCEN)/paper-variable.yaml $(P)/model.yaml $(P)/stiffness.yaml
	$(VIL) simulate $(P)/model.yaml --stiffness $(P)/stiffness.yaml --scenario $< \
		-o $(P)/video-run.yaml --video $@

# Regenerate the regression goldens from the current code (review the diff, then commit).
goldens: $(STAMP)
	$(BIN)/python -m tests.regression.make_goldens
