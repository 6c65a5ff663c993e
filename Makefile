# Two commands for a fresh machine: `make quickstart` and `make test`.
# Both create .venv when it is missing and install the project into it.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.nrns-installed
PIP := $(BIN)/python -m pip --disable-pip-version-check -q

.PHONY: install quickstart test bench clean

install: $(STAMP)

# torch comes first, through pip (which finds the pinned pair where the machine keeps it); the
# rest through uv, which downloads in parallel: about half pip's time here. uv keeps the
# installed torch, as constraints.txt pins it.
$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(PIP) install -c constraints.txt torch==2.14.1 torchvision==0.29.1
	$(PIP) install uv==0.13.15
	$(BIN)/uv pip install -q --python $(BIN)/python -c constraints.txt --compile-bytecode -e ".[test]"
	touch $(STAMP)

# The main job, small enough for a laptop (about five minutes here): preview the world,
# generate passive videos, build their graphs, train G_D and G_T briefly, make test
# episodes, evaluate the all-oracle and the learned agent with recordings. Rerunning
# resumes the data and evaluation steps and trains again.
QS := runs/quickstart
GRAPHS := graphs/random-0-96x128
TRAIN_DATA = --data.init_args.train_graphs $(QS)/videos/$(GRAPHS) --data.init_args.val_graphs $(QS)/videos_val/$(GRAPHS) --data.init_args.samples_per_scene 250 --trainer.max_epochs 3 --trainer.enable_progress_bar false

quickstart: install
	$(BIN)/nrns sim preview --config conf/sim/apartment.yaml --seed 0 --out $(QS)/apartment
	$(BIN)/nrns sim preview --config conf/sim/home.yaml --seed 0 --out $(QS)/home
	$(BIN)/nrns data videos --config conf/data/apartment_videos.yaml --videos.scenes 4 --videos.videos_per_scene 4 --out $(QS)/videos
	$(BIN)/nrns data videos --config conf/data/apartment_videos.yaml --videos.split val --videos.scenes 2 --videos.videos_per_scene 4 --out $(QS)/videos_val
	$(BIN)/nrns data graphs --dataset $(QS)/videos
	$(BIN)/nrns data graphs --dataset $(QS)/videos_val
	$(BIN)/nrns train fit --config conf/train/distance.yaml --trainer.default_root_dir $(QS)/train/distance $(TRAIN_DATA)
	$(BIN)/nrns train fit --config conf/train/target.yaml --trainer.default_root_dir $(QS)/train/target $(TRAIN_DATA)
	$(BIN)/nrns eval episodes --config conf/eval/apartment_episodes.yaml --episodes.scenes 3 --episodes.per_setting 2 --out $(QS)/episodes
	$(BIN)/nrns eval run --config conf/eval/oracle.yaml --evaluation.episodes $(QS)/episodes/episodes.json.gz --out $(QS)/eval/oracle
	$(BIN)/nrns eval run --config conf/eval/nrns.yaml --evaluation.episodes $(QS)/episodes/episodes.json.gz --evaluation.max_steps 200 \
		--agent.distance.checkpoint $(QS)/train/distance/checkpoints/network.pt --agent.target.checkpoint $(QS)/train/target/checkpoints/network.pt \
		--out $(QS)/eval/nrns --record all
	$(BIN)/python tools/render_recording.py $$(ls $(QS)/eval/nrns/recordings/*.rrd | head -n 1) --out $(QS)/recording.png
	@echo "Previews in $(QS)/apartment and $(QS)/home; results in $(QS)/eval/*/results.md; recordings in $(QS)/eval/*/recordings/ (open with $(BIN)/rerun FILE.rrd), one drawn in $(QS)/recording.png."
	@echo "The learned agent here is trained for seconds on 16 videos; docs/learning.md and docs/evaluation.md give the full-size runs."

test: install
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/python -m pytest -q --durations=15

bench: install
	$(BIN)/python tools/bench_sim.py
	$(BIN)/python tools/bench_data.py
	$(BIN)/python tools/bench_train.py
	$(BIN)/python tools/bench_eval.py
	$(BIN)/python tools/bench_tracking.py

clean:
	rm -rf $(VENV) runs
