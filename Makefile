# The user's interface: make build | test | demo | bench | data | fuzz | format.
# Every target installs what is missing (scripts/install-deps.sh) and configures build/.
SHELL := /bin/bash
JOBS ?= $(shell nproc)
SHARED ?= ../shared
DATA := data/mocap
BIN := build/bin
CMAKE_FLAGS ?=
# The trainer (libtorch) is built and tested by default; NO_TORCH=1 leaves it out on purpose
# (install-deps.sh --no-torch, -DAP_WITH_TORCH=OFF). Said on every configure, so a cached
# OFF from an earlier NO_TORCH build cannot drop the trainer silently.
NO_TORCH ?=
ifeq ($(NO_TORCH),1)
DEPS_FLAGS := --no-torch
TORCH_FLAGS := -DAP_WITH_TORCH=OFF
else
DEPS_FLAGS :=
TORCH_FLAGS := -DAP_WITH_TORCH=ON
endif

.PHONY: model model-unaugmented model-canonical model-augmented model-4input prepared-4 results prepared prepared-amass all deps build build-asan build-fuzz web-runtime web data test test-fast test-asan fuzz fuzz-long format format-check demo bench clean

all: build

deps:
	@bash scripts/install-deps.sh $(DEPS_FLAGS)

build: deps
	@cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release $(TORCH_FLAGS) $(CMAKE_FLAGS) >/dev/null
	@cmake --build build -j $(JOBS)

# The runtime in WebAssembly (web/wasm/CMakeLists.txt, docs/runtime.md): build-web/avatarposer.mjs
# and avatarposer.wasm, with Debian's emscripten. NODE_PATH lets its tools find Debian's acorn
# from NodeSource's node; EM_CACHE stays unset (the package's frozen system-library cache).
WEB_BUILD := build-web
WEB_ENV := env -u EM_CACHE NODE_PATH=/usr/share/nodejs
web-runtime: deps
	@$(WEB_ENV) emcmake cmake -S web/wasm -B $(WEB_BUILD) -G Ninja -DCMAKE_BUILD_TYPE=Release \
	  >/dev/null 2> >(grep -v "^configure: " >&2)
	@$(WEB_ENV) cmake --build $(WEB_BUILD) -j $(JOBS)

# The WebXR page (web/, docs/webxr.md) beside the runtime in build-web/: xr.js and its chunks
# (three.js, IWER and its dev UI from viewer/package-lock.json), index.html and the shipped model.
web: web-runtime
	@bash web/build.sh $(WEB_BUILD) >/dev/null

# Core and runtime tests under AddressSanitizer and UndefinedBehaviorSanitizer.
build-asan: deps
	@cmake -S . -B build-asan -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DAP_SANITIZE=ON >/dev/null
	@cmake --build build-asan -j $(JOBS)

build-fuzz: deps
	@cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DAP_FUZZ=ON -DAP_WITH_TORCH=OFF \
	  -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ >/dev/null
	@cmake --build build-fuzz -j $(JOBS)

# Unpacks the packed mocap of ../shared/data once into the git-ignored data/mocap.
data: $(DATA)/.unpacked
$(DATA)/.unpacked: $(wildcard $(SHARED)/data/*.tar.xz)
	@test -x $(SHARED)/data/unpack.sh || { echo "make data: $(SHARED)/data/unpack.sh not found; set SHARED=path/to/shared" >&2; exit 1; }
	@bash $(SHARED)/data/unpack.sh $(DATA)
	@touch $@

# The prepared datasets of the protocols (PROTOCOLS.md): P1 train/test (Bandai Namco), P2 (the
# CMU subset; salsa's headers say 120 Hz, the takes are 60 Hz) and the two Debian CMU takes.
PREP := data/prepared
SPLITS := $(SHARED)/data/splits
prepared: $(PREP)/p1-train.apds $(PREP)/p1-test.apds $(PREP)/p2-cmu.apds $(PREP)/cmu-debian.apds
$(PREP)/p1-train.apds: | build data
	@mkdir -p $(PREP)
	$(BIN)/avatarposer prepare --root $(DATA)/bandai-namco --list $(SPLITS)/bandai-namco/train.txt --out $@
$(PREP)/p1-test.apds: | build data
	@mkdir -p $(PREP)
	$(BIN)/avatarposer prepare --root $(DATA)/bandai-namco --list $(SPLITS)/bandai-namco/test.txt --out $@
$(PREP)/p2-cmu.apds: | build data
	@mkdir -p $(PREP)
	$(BIN)/avatarposer prepare --root $(DATA)/cmu-subset --fps-override salsa/=60 --out $@
$(PREP)/cmu-debian.apds: | build data
	@mkdir -p $(PREP)
	$(BIN)/avatarposer prepare /usr/share/assimp/models/BVH/01_01.bvh /usr/share/assimp/models/BVH/01_03.bvh --out $@

# For users who own AMASS: AMASS-P1 and the 3-fold cross-dataset protocol (docs/protocols.md),
# `make prepared-amass AMASS=/path/to/amass` (the folder holding CMU/, BioMotionLab_NTroje/ or
# BMLrub/, MPI_HDM05/ or HDM05/); AMASS_FLAGS=--allow-missing skips missing files.
AMASS ?=
AMASS_FLAGS ?=
ifneq ($(filter prepared-amass,$(MAKECMDGOALS)),)
ifeq ($(AMASS),)
$(error make prepared-amass: set AMASS=/path/to/amass (the folder holding CMU/, BioMotionLab_NTroje/, MPI_HDM05/))
endif
endif
prepared-amass: | build
	$(BIN)/avatarposer prepare --amass-root $(AMASS) --splits $(SPLITS)/amass-protocol1 --out-dir $(PREP) $(AMASS_FLAGS)

test-fast: build web data
	@cd build && ctest --output-on-failure -j $(JOBS)

test-asan: build-asan data
	@cd build-asan && ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 ctest --output-on-failure -j $(JOBS)

# Each libFuzzer target runs a 15 s smoke pass over its seeds and corpus (scripts/fuzz.sh);
# fuzz-long runs each for FUZZ_SECONDS (docs/fuzzing.md), FUZZ_TARGETS="bvh apds" for some.
FUZZ_SECONDS ?= 600
FUZZ_TARGETS ?=
fuzz: build-fuzz
	@bash scripts/fuzz.sh 15

fuzz-long: build-fuzz
	@bash scripts/fuzz.sh $(FUZZ_SECONDS) $(FUZZ_TARGETS)

format-check: deps
	@files=$$(git ls-files '*.h' '*.cc' '*.cpp'); [ -z "$$files" ] || clang-format --dry-run -Werror $$files

format:
	@clang-format -i $$(git ls-files '*.h' '*.cc' '*.cpp')

test: format-check test-fast test-asan fuzz
	@echo "make test: all suites passed"

demo: build data
	@bash scripts/demo.sh

# The shipped weights from ../shared/data (models/README.md), in two parts. First the
# unaugmented model (models/avatarposer-unaugmented.safetensors, make model-unaugmented): the
# streaming variant, 8,000 iterations (learning rate halved at MODEL_LR_MILESTONES), then 2,000
# more with the head and wrist trackers twisted by up to MODEL_TWIST_DEG, turning at up to
# MODEL_TWIST_RATE_DPS (data.twist_deg, data.twist_rate_dps), a velocity loss of weight
# MODEL_W_VEL, and the weights averaged from MODEL_AVERAGE_FROM on (train.average_from); 2
# threads, about 1 hour 55 minutes on an idle 2-core machine; then its output filter is chosen on
# the validation takes (avatarposer smooth, 6 minutes). Resumes from runs/p1-model/checkpoint
# when interrupted (a finished first stage is then skipped). Then the default,
# models/avatarposer.safetensors (make model-augmented, below): that model fine-tuned with every
# augmentation for people and devices the takes never show.
MODEL_BASE_ITERATIONS ?= 8000
MODEL_ITERATIONS ?= 10000
MODEL_TWIST_DEG ?= 60
MODEL_TWIST_RATE_DPS ?= 120
MODEL_W_VEL ?= 1
MODEL_AVERAGE_FROM ?= 9000
MODEL_LR_MILESTONES ?= [6000,7200]
MODEL_UNAUGMENTED ?= models/avatarposer-unaugmented.safetensors
MODEL_TRAIN = build/bin/avatarposer train --config configs/avatarposer-streaming.json \
	  --set data.train=data/prepared/p1-train.apds\#train --set data.val=data/prepared/p1-train.apds\#val \
	  --set data.augment=true --set run.out_dir=runs/p1-model --set run.threads=2 \
	  --set train.batch=128 --set train.lr=3e-4 --set train.lr_step=1000000 \
	  --set 'train.lr_milestones=$(MODEL_LR_MILESTONES)' \
	  --set run.val_every=200 --set run.val_windows=512 --set run.checkpoint_every=100 --set run.log_every=20
model: model-unaugmented
	$(MAKE) model-augmented
model-unaugmented: build prepared
	$(MODEL_TRAIN) --set train.iterations=$(MODEL_BASE_ITERATIONS)
	$(MODEL_TRAIN) --set train.iterations=$(MODEL_ITERATIONS) --set data.twist_deg=$(MODEL_TWIST_DEG) \
	  --set data.twist_rate_dps=$(MODEL_TWIST_RATE_DPS) --set loss.w_vel=$(MODEL_W_VEL) \
	  --set train.average_from=$(MODEL_AVERAGE_FROM)
	build/bin/avatarposer export --checkpoint runs/p1-model/checkpoint --out $(MODEL_UNAUGMENTED) --fp16
	build/bin/avatarposer smooth --model $(MODEL_UNAUGMENTED) --data data/prepared/p1-train.apds\#val \
	  --out $(MODEL_UNAUGMENTED) --json models/validation/smoothing.json

# How the shipped unaugmented file was made instead (models/README.md): the rig-frame model
# (trained on the rig-frame retargeting, commit 3de3b03; MODEL_INIT) fine-tuned on the
# canonical-frame takes for 1,600 iterations with the stage-2 settings above (learning rate
# 1.5e-4 halved at 1,000, weights averaged from 1,000), then the output filter chosen again.
# About 72 minutes of training on this 2-core machine (0.37 iterations/s) plus the filter.
MODEL_INIT ?= runs/rig-frame-model.safetensors
$(MODEL_INIT):
	@mkdir -p $(dir $@) && git show 3de3b03:models/avatarposer.safetensors > $@
model-canonical: build prepared $(MODEL_INIT)
	$(subst runs/p1-model,runs/p1-canonical,$(MODEL_TRAIN)) --set train.lr=1.5e-4 \
	  --set 'train.lr_milestones=[1000]' --set train.iterations=1600 --set data.twist_deg=$(MODEL_TWIST_DEG) \
	  --set data.twist_rate_dps=$(MODEL_TWIST_RATE_DPS) --set loss.w_vel=$(MODEL_W_VEL) \
	  --set train.average_from=1000 --set train.init_from=$(MODEL_INIT)
	build/bin/avatarposer export --checkpoint runs/p1-canonical/checkpoint --out $(MODEL_UNAUGMENTED) --fp16
	build/bin/avatarposer smooth --model $(MODEL_UNAUGMENTED) --data data/prepared/p1-train.apds\#val \
	  --out $(MODEL_UNAUGMENTED) --json models/validation/smoothing.json --uniform

# The default, models/avatarposer.safetensors (models/README.md): the unaugmented model
# fine-tuned with every augmentation for people and devices the takes never show (mirroring,
# speed, stature and limb proportions, held offsets, noise, dropouts; docs/training.md), in two
# runs: 1,000 iterations (lr 1e-4 halved at 700, averaged from 600), then 1,500 more from its
# export (lr 5e-5 halved at 1,000, averaged from 500); then the output filter is chosen on
# validation. About 45 minutes here (0.9 iterations/s at one thread). It is the default because
# it is better on the cross-source validation takes (cmu-debian.apds; models/README.md,
# session 14).
AUGMENT_SETS = --set data.twist_deg=$(MODEL_TWIST_DEG) --set data.twist_rate_dps=$(MODEL_TWIST_RATE_DPS) \
	  --set loss.w_vel=$(MODEL_W_VEL) --set data.mirror=true \
	  --set data.speed_min=0.8 --set data.speed_max=1.25 --set data.stature_min_m=1.60 \
	  --set data.stature_max_m=1.85 --set data.limb_ratio=0.04 --set data.offset_cm=2 \
	  --set data.offset_deg=5 --set data.noise_cm=0.3 --set data.noise_deg=1 --set data.dropout=0.05 \
	  --set data.dropout_frames=30
model-augmented: build prepared
	$(subst runs/p1-model,runs/p1-augmented,$(MODEL_TRAIN)) $(AUGMENT_SETS) --set train.lr=1e-4 \
	  --set 'train.lr_milestones=[700]' --set train.iterations=1000 \
	  --set train.average_from=600 --set train.init_from=$(MODEL_UNAUGMENTED)
	build/bin/avatarposer export --checkpoint runs/p1-augmented/checkpoint --out runs/p1-augmented/stage1.safetensors --fp16
	$(subst runs/p1-model,runs/p1-augmented2,$(MODEL_TRAIN)) $(AUGMENT_SETS) --set train.lr=5e-5 \
	  --set 'train.lr_milestones=[1000]' --set train.iterations=1500 \
	  --set train.average_from=500 --set train.init_from=runs/p1-augmented/stage1.safetensors
	build/bin/avatarposer export --checkpoint runs/p1-augmented2/checkpoint --out models/avatarposer.safetensors --fp16
	build/bin/avatarposer smooth --model models/avatarposer.safetensors --data data/prepared/p1-train.apds\#val \
	  --out models/avatarposer.safetensors --json models/validation/smoothing-augmented.json --uniform

# The four-input variant (head, wrists and a pelvis tracker; models/avatarposer-4input.safetensors):
# the augmented three-input model widened to 72 inputs (zero pelvis columns, train.init_from) and
# fine-tuned 1,000 iterations on the four-tracker P1 takes with the stage-2 settings and every
# augmentation; about 20 minutes here, then its filter. cmu-debian-4.apds is its cross-source
# validation set (models/validation/4input-augmented-decision-rule.txt).
MODEL_AUGMENTED ?= models/avatarposer.safetensors
$(PREP)/p1-train-4.apds: | build data
	@mkdir -p $(PREP)
	$(BIN)/avatarposer prepare --root $(DATA)/bandai-namco --list $(SPLITS)/bandai-namco/train.txt --trackers 4 --out $@
$(PREP)/p1-test-4.apds: | build data
	@mkdir -p $(PREP)
	$(BIN)/avatarposer prepare --root $(DATA)/bandai-namco --list $(SPLITS)/bandai-namco/test.txt --trackers 4 --out $@
$(PREP)/p2-cmu-4.apds: | build data
	@mkdir -p $(PREP)
	$(BIN)/avatarposer prepare --root $(DATA)/cmu-subset --fps-override salsa/=60 --trackers 4 --out $@
$(PREP)/cmu-debian-4.apds: | build data
	@mkdir -p $(PREP)
	$(BIN)/avatarposer prepare /usr/share/assimp/models/BVH/01_01.bvh /usr/share/assimp/models/BVH/01_03.bvh --trackers 4 --out $@
prepared-4: $(PREP)/p1-train-4.apds $(PREP)/p1-test-4.apds $(PREP)/p2-cmu-4.apds $(PREP)/cmu-debian-4.apds
model-4input: build prepared-4
	$(subst p1-train.apds,p1-train-4.apds,$(subst runs/p1-model,runs/p1-4input,$(MODEL_TRAIN))) \
	  $(AUGMENT_SETS) --set model.input_dim=72 --set train.lr=1.5e-4 --set 'train.lr_milestones=[600]' \
	  --set train.iterations=1000 --set train.average_from=600 --set train.init_from=$(MODEL_AUGMENTED)
	build/bin/avatarposer export --checkpoint runs/p1-4input/checkpoint --out models/avatarposer-4input.safetensors --fp16
	build/bin/avatarposer smooth --model models/avatarposer-4input.safetensors --data $(PREP)/p1-train-4.apds\#val \
	  --out models/avatarposer-4input.safetensors --json models/validation/smoothing-4input.json --uniform

# docs/results.md: every method trained (same budget), evaluated on P1 and P2, reported.
results: build prepared
	bash scripts/results.sh

bench: build web data
	@bash scripts/bench.sh

clean:
	rm -rf build build-asan build-fuzz
