#!/usr/bin/env bash
# Install LeRobot's ACT beside gelloforce for `benchmarks/act_speed.py --against lerobot`.
# lerobot 0.4.4 (the newest for this Python) pins torch < 2.11: it goes in --no-deps, over
# the project's torch, and the `lerobot-bench` extra brings what its ACT module imports.
# Usage: bash benchmarks/install_lerobot.sh [path/to/python]   (default: .venv/bin/python)
set -euo pipefail
PY="${1:-.venv/bin/python}"
"$PY" -m pip install -q -e ".[lerobot-bench]"
"$PY" -m pip install -q --no-deps "lerobot==0.4.4"
"$PY" -c "import lerobot.policies.act.modeling_act; print('LeRobot ACT importable')"
