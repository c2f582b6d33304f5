# The two commands a newcomer needs: `make run` (the main job on the built-in default) and
# `make test` (every test). Everything builds in release mode, so run, test and bench share one
# build. Set CARGO_TARGET_DIR to reuse a build directory outside the checkout.

CARGO ?= cargo
ARGS ?=

.PHONY: run test bench lint fmt clean

run:
	$(CARGO) run --release --locked --bin twin -- run $(ARGS)

test:
	$(CARGO) test --release --locked --workspace

bench:
	$(CARGO) run --release --locked --bin twin -- bench $(ARGS)

lint:
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --release --locked --workspace --all-targets -- -D warnings

fmt:
	$(CARGO) fmt --all

clean:
	$(CARGO) clean
