# The two commands a newcomer needs: `make run` (the main job on the built-in default) and
# `make test` (every test). `run` and `bench` build in release mode; `test` and `clients` in the
# `checked` profile (release, with our crates' debug assertions and overflow checks). Set
# CARGO_TARGET_DIR to reuse a build directory outside the checkout.

SHELL := /bin/bash
CARGO ?= cargo
ARGS ?=

.PHONY: python-check map-clients run test bench bench-long lint fmt clean clients golden foxglove-schemas fuzz fuzz-build viewer-shots live-check disk-check kill-check shots slurm-check same-bytes resume-check

# The paper's experiment in its conditions (the ideal sensor, the real week), over three seeds
# (what fits in about three minutes here), and the claims judged over them.
SEEDS ?= 1..3
run:
	$(CARGO) run --release --locked --bin twin -- run --seeds $(SEEDS) $(ARGS)

# Every test, our crates with debug assertions and overflow checks (the `checked` profile).
test:
	$(CARGO) test --profile checked --locked --workspace

# Real third-party clients read our files as users would: the official `mcap` Python package
# opens a run's MCAP log with CRC validation, and the official `rerun-sdk` (the version of the
# crate) verifies its Rerun recording (a venv in .venv, made on first use).
clients:
	$(CARGO) run --profile checked --locked --bin twin -- run --config recordings/small.toml --out target-clients/run
	test -x .venv/bin/python || python3 -m venv .venv
	.venv/bin/pip install --quiet --disable-pip-version-check mcap==1.6.0 rerun-sdk==0.36.3 jsonschema==4.23.0 pillow==12.0.0
	.venv/bin/python tests/clients/check_mcap.py target-clients/run
	.venv/bin/python tests/clients/check_foxglove.py target-clients/run viewers/schemas
	.venv/bin/python tests/clients/check_rrd.py target-clients/run/run.rrd
	$(MAKE) map-clients
	$(MAKE) viewer-shots
	$(MAKE) live-check

# The 5-day ST map at Friday 15:00 exported as OctoMap's .bt and .ot and as PCD and PLY, read by
# OctoMap's Python binding, Debian's octomap-tools (bt2vrml, convert_octree) and Open3D, each
# finding the same occupied cells (.ci/run installs octomap-tools and Open3D's libusb).
map-clients:
	$(CARGO) run --profile checked --locked --bin twin -- run --seed 1 --logs mcap --out target-clients/week
	mkdir -p target-clients/export
	for f in bt ot pcd ply; do \
		$(CARGO) run --quiet --profile checked --locked --bin twin -- map export target-clients/week/map_st.t4d \
			--at "fri 15:00" --format $$f --out target-clients/export/map.$$f || exit 1; \
	done > target-clients/export/export.txt
	cat target-clients/export/export.txt
	test -x .venv/bin/python || python3 -m venv .venv
	.venv/bin/pip install --quiet --disable-pip-version-check octomap-python==1.10.0.0 open3d-cpu==0.20.0
	.venv/bin/python tests/clients/check_map_export.py target-clients/export
	$(MAKE) python-check

# The Python package: `pip install ./python` in a fresh venv (maturin builds the PyO3 module),
# its pytest on the 5-day run of map-clients and the vendored database, then the README's example.
python-check:
	rm -rf target-clients/venv-py && python3 -m venv target-clients/venv-py
	target-clients/venv-py/bin/pip install --quiet --disable-pip-version-check ./python pytest==9.0.3
	target-clients/venv-py/bin/python -m pytest -q python/tests
	python3 tests/clients/readme_python.py README.md target-clients/week > target-clients/readme_example.py
	target-clients/venv-py/bin/python target-clients/readme_example.py

# The Rerun web viewer (rerun-sdk's) opens the small run's recording in headless Chromium (Debian's
# `chromium`, driven by npm's puppeteer-core) at three moments; the screenshots are checked for
# what a person would see, then kept in target-clients/shots/ (`make shots` copies them into
# recordings/small/ for the README).
PUPPETEER ?= 25.16.0
viewer-shots:
	mkdir -p target-clients/node target-clients/shots
	test -d target-clients/node/node_modules/puppeteer-core || (cd target-clients/node && npm install --silent --no-save puppeteer-core@$(PUPPETEER))
	tests/clients/viewer_shots.sh target-clients/run/run.rrd target-clients/shots target-clients/node
	.venv/bin/python tests/clients/check_viewer.py target-clients/shots/morning.png target-clients/shots/afternoon.png target-clients/shots/end.png

# A live run watched in the Rerun web viewer (`rerun --serve-web`, in headless Chromium) as
# `twin run --connect` streams to it; what a receiving viewer (`rerun --save`) got compared with
# run.rrd; `twin run --serve`'s own web viewer opened at the address it prints.
live-check:
	$(CARGO) build --profile checked --locked --bin twin
	mkdir -p target-clients/node
	test -d target-clients/node/node_modules/puppeteer-core || (cd target-clients/node && npm install --silent --no-save puppeteer-core@$(PUPPETEER))
	test -x .venv/bin/rerun || (python3 -m venv .venv && .venv/bin/pip install --quiet --disable-pip-version-check rerun-sdk==0.36.3 pillow==12.0.0)
	tests/clients/live_viewer.sh $${CARGO_TARGET_DIR:-target}/checked/twin recordings/small.toml target-clients/live target-clients/node

# A disk that fills while a run writes (a small tmpfs of its own, at several sizes): a one-line
# error naming the file, then `--resume` once space is back gives the uninterrupted run's folder.
# Needs root to mount (skipped without, failing under CI=true).
disk-check:
	$(CARGO) build --profile checked --locked --bin twin
	tests/disk_full.sh $${CARGO_TARGET_DIR:-target}/checked/twin recordings/small.toml 3 target-clients/disk $$(test -x .venv/bin/rerun && echo .venv/bin/rerun)

# A 5-day run stopped at KILLS seeded random moments (SIGTERM and SIGKILL in turn) and resumed
# each time to the uninterrupted run's folder; then two SIGTERMs in a row.
KILLS ?= 6
kill-check:
	$(CARGO) build --profile checked --locked --bin twin
	tests/kill_anywhere.sh $${CARGO_TARGET_DIR:-target}/checked/twin recordings/small.toml 5 $(KILLS) 1 target-clients/kill $$(test -x .venv/bin/rerun && echo .venv/bin/rerun)

shots: viewer-shots
	for n in morning afternoon end; do .venv/bin/python -c "import sys; from PIL import Image; Image.open(sys.argv[1]).convert('RGB').quantize(128).save(sys.argv[2], optimize=True)" target-clients/shots/$$n.png recordings/small/rerun-$$n.png; done

# Regenerate the golden recording on purpose (after a change of behaviour), then commit it.
golden:
	$(CARGO) run --release --locked --bin twin -- run --config recordings/small.toml --out target-golden/small
	cp target-golden/small/run.mcap recordings/small/run.mcap

# Foxglove's official JSON schemas, vendored in viewers/schemas/ (npm @foxglove/schemas, MIT).
FOXGLOVE_SCHEMAS ?= 2.1.0
foxglove-schemas:
	rm -rf target-schemas && mkdir -p target-schemas
	cd target-schemas && npm install --silent --no-save @foxglove/schemas@$(FOXGLOVE_SCHEMAS)
	cd target-schemas && node -e 'const j = require("@foxglove/schemas/jsonschema"); const fs = require("fs"); for (const n of ["PoseInFrame", "FrameTransform", "VoxelGrid", "Grid", "PointCloud", "Log"]) fs.writeFileSync("../viewers/schemas/foxglove." + n + ".json", JSON.stringify(j[n], null, 2) + "\n");'

# Coverage-guided fuzzing (cargo-fuzz, libFuzzer, AddressSanitizer, debug assertions) of every
# reader of untrusted bytes: one target per kind of `twin::inputs`, each for FUZZ_SECONDS, its
# corpus seeded with the files of fuzz/seeds.txt and fuzz/seeds/<kind>/ and kept in FUZZ_DIR
# between runs. A crash stops with its input in fuzz/artifacts/<kind>/: add it to
# fuzz/regressions/<kind>/ once fixed. Each target starts with every file there (and so fails
# again if one crashes it, in the fuzz build: sanitizer, debug assertions, checksums not
# checked); tests/inputs.rs runs them in the test build too.
FUZZ_SECONDS ?= 30
FUZZ_KINDS ?= mcap_log sweep_data event_json ros2_bag ros2_cdr map_file config world_file activity fremen_series
FUZZ_DIR ?= $(abspath $(if $(CARGO_TARGET_DIR),$(CARGO_TARGET_DIR)/fuzz,fuzz/target))
FUZZ = cd fuzz && RUSTC_BOOTSTRAP=1 CARGO_TARGET_DIR=$(FUZZ_DIR)/build cargo fuzz
fuzz-build:
	command -v cargo-fuzz >/dev/null || $(CARGO) install --locked cargo-fuzz --version 0.13.2
	$(FUZZ) build --debug-assertions
fuzz: fuzz-build
	@set -o pipefail; for k in $(FUZZ_KINDS); do \
	  mkdir -p $(FUZZ_DIR)/corpus/$$k fuzz/artifacts/$$k && \
	  if [ -d fuzz/seeds/$$k ]; then cp fuzz/seeds/$$k/* $(FUZZ_DIR)/corpus/$$k/; fi && \
	  { grep "^$$k " fuzz/seeds.txt || true; } | while read -r _ f; do cp "$$f" $(FUZZ_DIR)/corpus/$$k/; done && \
	  echo "== fuzz $$k for $(FUZZ_SECONDS) s" && \
	  regressions=$$(test -d fuzz/regressions/$$k && echo $(CURDIR)/fuzz/regressions/$$k || true) && \
	  ($(FUZZ) run --debug-assertions $$k $(FUZZ_DIR)/corpus/$$k $$regressions -- -max_total_time=$(FUZZ_SECONDS) \
	    -timeout=20 -rss_limit_mb=4096 -print_final_stats=1 -artifact_prefix=artifacts/$$k/ 2>&1 \
	    | grep -E "^(#[0-9]+[[:space:]]+(INITED|DONE)|stat::|==[0-9]+==|SUMMARY|thread .* panicked|Test unit written)") || exit 1; \
	done

TARGET := $(or $(CARGO_TARGET_DIR),target)

# A one-node Slurm cluster on this machine (tests/slurm/cluster.sh: Debian's slurm-wlm and munge,
# installed if missing), the small campaign through Slurm and through the local engine, the two
# folders compared byte for byte (the .rrd by content, with the venv's `rerun`: after `make clients`).
slurm-check:
	$(CARGO) build --profile checked --locked --bin twin
	tests/slurm/campaign.sh $(TARGET)/checked/twin .venv/bin/rerun

# A run killed (SIGKILL) in its second day and resumed gives the uninterrupted run's folder (the
# .rrd by content, with the venv's `rerun`: after `make clients`).
resume-check:
	$(CARGO) build --profile checked --locked --bin twin
	tests/resume.sh $(TARGET)/checked/twin .venv/bin/rerun

# The golden bytes from builds for the baseline x86-64 and for this processor (target-cpu=native),
# without Rerun, each in its own folder of the target directory.
same-bytes:
	tests/same_bytes_isa.sh $(abspath $(TARGET))

bench:
	$(CARGO) run --release --locked --bin twin -- bench $(ARGS)

# Whole runs timed as a user runs them (about 8 minutes here): the real week, 20 days and a year
# of generated life; `make bench-long ARGS="--before OLD_TWIN"` times an earlier build's week too.
bench-long:
	$(CARGO) run --release --locked --bin twin -- bench --long 20,365 $(ARGS)

lint:
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --release --locked --workspace --all-targets -- -D warnings
	RUSTDOCFLAGS="-D warnings" $(CARGO) doc --release --locked --no-deps --workspace
	$(CARGO) fmt --manifest-path python/Cargo.toml -- --check
	$(CARGO) clippy --release --locked --manifest-path python/Cargo.toml -- -D warnings

fmt:
	$(CARGO) fmt --all
	$(CARGO) fmt --manifest-path python/Cargo.toml

clean:
	$(CARGO) clean
