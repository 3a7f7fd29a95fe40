#!/usr/bin/env bash
# The long AntMaze runs (SHIRO HL-learned and HIRO, seed 0, 2M steps each) from a pinned copy of the code.
#
#   benchmarks/antmaze_long.sh start COMMIT   pin COMMIT in a git worktree with its own venv, start both runs
#   benchmarks/antmaze_long.sh resume         resume both runs from their latest complete checkpoints
#   benchmarks/antmaze_long.sh status         steps reached, last evaluation, whether each run is alive
#
# Each run is one process with one torch thread (one per core); commits made to this checkout later
# never change a run halfway, and config.json records the commit it runs. BENCH (default /work/bench)
# holds the worktree (BENCH/code), its venv (BENCH/code/.venv) and the runs (BENCH/runs/antmaze_long).
set -euo pipefail
BENCH=${BENCH:-/work/bench}
CODE=$BENCH/code
RUNS=$BENCH/runs/antmaze_long
VARIANTS=(shiro-hl-learned hiro)
STEPS=${STEPS:-2000000}
REPO=$(cd "$(dirname "$0")/.." && pwd)

launch() {  # variant, extra args...
    local variant=$1; shift
    local dir=$RUNS/ShiroAntMaze-v0/$variant/seed_0
    mkdir -p "$dir"
    OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 nohup "$CODE/.venv/bin/sb3-shiro" train "$@" \
        >>"$dir/stdout.log" 2>&1 &
    echo "$variant: pid $! -> $dir"
}

case "${1:-}" in
start)
    commit=${2:?"start needs the commit to pin"}
    mkdir -p "$BENCH"
    [ -d "$CODE" ] || git -C "$REPO" worktree add --detach "$CODE" "$commit"
    git -C "$CODE" checkout -q --detach "$commit"
    if [ ! -x "$CODE/.venv/bin/sb3-shiro" ]; then
        python3 -m venv "$CODE/.venv"
        "$CODE/.venv/bin/pip" install -q -c "$CODE/constraints.txt" torch==2.13.0
        "$CODE/.venv/bin/pip" install -q -c "$CODE/constraints.txt" -e "$CODE"
    fi
    for v in "${VARIANTS[@]}"; do
        dir=$RUNS/ShiroAntMaze-v0/$v/seed_0
        if [ -e "$dir/config.json" ]; then echo "$dir exists: use resume"; exit 1; fi
        launch "$v" --env ShiroAntMaze-v0 --variant "$v" --seed 0 --timesteps "$STEPS" --threads 1 \
            --checkpoint-every 25000 --eval-freq 50000 --eval-episodes 10 --log-dir "$dir"
    done
    ;;
resume)
    for v in "${VARIANTS[@]}"; do
        dir=$RUNS/ShiroAntMaze-v0/$v/seed_0
        if [ -e "$dir/done.json" ]; then echo "$v: finished"; continue; fi
        launch "$v" --resume "$dir"
    done
    ;;
status)
    for v in "${VARIANTS[@]}"; do
        dir=$RUNS/ShiroAntMaze-v0/$v/seed_0
        alive=$(pgrep -f -- "$dir" >/dev/null && echo running || echo stopped)
        ckpt=$(ls -1 "$dir/checkpoints" 2>/dev/null | grep '^step_' | sort -t_ -k2 -n | tail -1 || true)
        steps=$(python3 - "$dir/progress.csv" <<'PY' 2>/dev/null || true
import csv, sys
rows = [r for r in csv.DictReader(open(sys.argv[1])) if r.get("time/total_timesteps")]
print(f"{rows[-1]['time/total_timesteps']} steps, {rows[-1]['time/fps']} steps/s" if rows else "no log yet")
PY
)
        echo "$v: $alive, ${steps:-no log yet}, latest checkpoint ${ckpt:-none}"
    done
    ;;
*)
    sed -n 2,10p "$0"; exit 2
    ;;
esac
