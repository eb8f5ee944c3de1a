# The two commands of the README: `make run` (the main job) and `make test` (every test).
# CI runs .ci/run, which calls `make test`.

CARGO ?= cargo
OUT ?= results
STEERLAB = $(CARGO) run --release --locked -q -p steerlab --

.PHONY: run test build bench clean

## Simulate both traffic sides, prepare the left-hand recording, inspect the results.
run:
	$(STEERLAB) synth --domain right-hand --frames 2000 --fps 10 --seed 1 --out $(OUT)/sim/us.steer
	$(STEERLAB) synth --domain left-hand --frames 2000 --fps 26 --seed 2 --out $(OUT)/sim/au
	$(STEERLAB) prepare --input $(OUT)/sim/au --select 500 --block-s 10 --out $(OUT)/au.steer
	$(STEERLAB) inspect $(OUT)/sim/us.steer
	$(STEERLAB) inspect $(OUT)/sim/us.steer --mirrored --preview $(OUT)/sim/us.mirrored.preview.png
	$(STEERLAB) inspect $(OUT)/au.steer

## Every test: unit, integration, CLI and doc tests.
test:
	$(CARGO) test --locked --workspace --all-targets
	$(CARGO) test --locked --workspace --doc

build:
	$(CARGO) build --release --locked -p steerlab

## Criterion benchmarks (simulator, .steer reading, preprocessing).
bench:
	$(CARGO) bench --locked --workspace

clean:
	rm -rf $(OUT)
