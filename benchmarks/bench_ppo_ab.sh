#!/bin/bash
# PPO throughput before/after: an older checkout's batched engine against this tree's batched and
# kernel paths, with stock SB3 on EvoGym's own env (evogym_sb3_peer.py) in every round.
#
#   benchmarks/bench_ppo_ab.sh OLD_TREE EVOGYM_PYTHON [OUT_DIR] [ROUNDS]
#
# OLD_TREE: a `git worktree` of the older commit (run with PYTHONPATH set to it, from its own
# folder, with this tree's venv); EVOGYM_PYTHON: a Python 3.10 venv with evogym 2.0 and SB3.
# Rounds alternate old and new; each writes ab_old_R.json / ab_new_R.json (bench_ppo.py's --json).
set -euo pipefail
old=$(cd "$1" && pwd); evo=$2; out=${3:-ab-out}; rounds=${4:-2}
here=$(cd "$(dirname "$0")/.." && pwd); py="$here/.venv/bin/python"
mkdir -p "$out"; out=$(cd "$out" && pwd)
for r in $(seq 1 "$rounds"); do
  (cd "$old" && PYTHONPATH="$old" "$py" benchmarks/bench_ppo.py --paths batched --bodies 1 12 64 --updates 5 \
     --repeat 1 --seed "$r" --json "$out/ab_old_$r.json") | tail -5
  (cd "$here" && "$py" benchmarks/bench_ppo.py --paths batched kernel --bodies 1 12 64 --updates 5 --repeat 1 \
     --seed "$r" --evogym-python "$evo" --json "$out/ab_new_$r.json") | tail -8
done
