#!/usr/bin/env bash
# The long AntMaze runs of shiro-hl-learned and hiro from a pinned copy of the code: the five-seed study
# (benchmarks/README.md, "AntMaze, five seeds per arm": seeds 1-4, 1.5M steps each) by default.
#
#   benchmarks/antmaze_seeds.sh start [COMMIT]   pin COMMIT (default 458342e) in a worktree with its own venv, start the lanes
#   benchmarks/antmaze_seeds.sh resume           start the lanes again after an interruption (same as start, no set-up)
#   benchmarks/antmaze_seeds.sh status           steps reached, latest checkpoint, whether each run is alive
#   benchmarks/antmaze_seeds.sh collect DEST     copy each run's config.json, progress.csv.gz, evaluations.npz to DEST
#
# One lane per arm, one process and one torch thread per core: a lane runs its seeds in order (1, 2, 3, 4),
# so both arms advance together. A lane skips finished runs (done.json), resumes an interrupted one from its
# latest complete checkpoint, and restarts from step 0 a run that died before its first checkpoint.
# BENCH (default: bench/ beside this checkout, outside its work tree) holds the worktree (CODE, default BENCH/seeds_code, venv in CODE/.venv), a copy of
# this script that the lanes run (so edits to the checkout never reach a running lane), the lanes' log
# (BENCH/lanes.log) and the runs (BENCH/runs/STUDY/ShiroAntMaze-v0/VARIANT/seed_N, the layout of
# `sb3-shiro ablate`). STUDY (default antmaze_seeds), SEEDS (default "1 2 3 4") and STEPS (default 1500000)
# choose the runs: the seed-0 runs of 2M steps were STUDY=antmaze_long SEEDS=0 STEPS=2000000 at 458342e.
set -euo pipefail
REPO=$(cd "$(dirname "$0")/.." && pwd)
BENCH=${BENCH:-$(dirname "$REPO")/bench}
CODE=${CODE:-$BENCH/seeds_code}
STUDY=${STUDY:-antmaze_seeds}
RUNS=$BENCH/runs/$STUDY/ShiroAntMaze-v0
VARIANTS=(shiro-hl-learned hiro)
SEEDS=(${SEEDS:-1 2 3 4})
STEPS=${STEPS:-1500000}

run_dir() { echo "$RUNS/$1/seed_$2"; }

has_checkpoint() { ls -1 "$1/checkpoints" 2>/dev/null | grep -q '^step_'; }

lane() {  # variant: its seeds one after the other, in the foreground
    local variant=$1 seed dir
    for seed in "${SEEDS[@]}"; do
        dir=$(run_dir "$variant" "$seed")
        if [ -e "$dir/done.json" ]; then continue; fi
        export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
        if [ -e "$dir/config.json" ] && has_checkpoint "$dir"; then
            echo "$(date -u +%FT%TZ) $STUDY $variant seed $seed: resume" >>"$BENCH/lanes.log"
            "$CODE/.venv/bin/sb3-shiro" train --resume "$dir" >>"$dir/stdout.log" 2>&1
        else
            if [ -e "$dir" ]; then  # died before its first checkpoint: nothing to resume, start clean
                mv "$dir" "$dir.lost_$(date -u +%Y%m%dT%H%M%SZ)"
                echo "$(date -u +%FT%TZ) $STUDY $variant seed $seed: no checkpoint, restarted from step 0" >>"$BENCH/lanes.log"
            fi
            mkdir -p "$dir"
            echo "$(date -u +%FT%TZ) $STUDY $variant seed $seed: start" >>"$BENCH/lanes.log"
            "$CODE/.venv/bin/sb3-shiro" train --env ShiroAntMaze-v0 --variant "$variant" --seed "$seed" \
                --timesteps "$STEPS" --threads 1 --checkpoint-every 25000 --eval-freq 50000 --eval-episodes 10 \
                --log-dir "$dir" >>"$dir/stdout.log" 2>&1
        fi
        if [ ! -e "$dir/done.json" ]; then
            echo "$(date -u +%FT%TZ) $STUDY $variant seed $seed: stopped without done.json, lane ends" >>"$BENCH/lanes.log"
            return 1
        fi
        echo "$(date -u +%FT%TZ) $STUDY $variant seed $seed: done" >>"$BENCH/lanes.log"
    done
}

start_lanes() {
    # a new file, not the old one rewritten: a running lane's bash still reads the copy it started from
    cp "$0" "$BENCH/antmaze_seeds.sh.new" && mv "$BENCH/antmaze_seeds.sh.new" "$BENCH/antmaze_seeds.sh"
    local v
    for v in "${VARIANTS[@]}"; do
        # a lane of this arm and study, or any process on one of its run folders (one writer per run)
        if pgrep -f -- "antmaze_seeds.sh lane $v $STUDY" >/dev/null || pgrep -f -- "$RUNS/$v/" >/dev/null; then
            echo "$v: already running"; continue
        fi
        BENCH=$BENCH CODE=$CODE STUDY=$STUDY SEEDS="${SEEDS[*]}" STEPS=$STEPS \
            nohup bash "$BENCH/antmaze_seeds.sh" lane "$v" "$STUDY" >>"$BENCH/lanes.log" 2>&1 &
        echo "$v: lane pid $!"
    done
}

case "${1:-}" in
start)
    commit=${2:-458342e}
    mkdir -p "$BENCH"
    [ -d "$CODE" ] || git -C "$REPO" worktree add --detach "$CODE" "$commit"
    git -C "$CODE" checkout -q --detach "$commit"
    if [ ! -x "$CODE/.venv/bin/sb3-shiro" ]; then
        python3 -m venv "$CODE/.venv"
        "$CODE/.venv/bin/pip" install -q -c "$CODE/constraints.txt" torch==2.13.0
        "$CODE/.venv/bin/pip" install -q -c "$CODE/constraints.txt" -e "$CODE"
    fi
    start_lanes
    ;;
resume)
    [ -x "$CODE/.venv/bin/sb3-shiro" ] || { echo "no pinned code under $CODE: use start"; exit 1; }
    start_lanes
    ;;
lane)
    lane "${2:?lane needs a variant}"  # (the study after it only names the lane for pgrep)
    ;;
status)
    for v in "${VARIANTS[@]}"; do
        for seed in "${SEEDS[@]}"; do
            dir=$(run_dir "$v" "$seed")
            [ -e "$dir/config.json" ] || { echo "$v seed $seed: not started"; continue; }
            if [ -e "$dir/done.json" ]; then state=finished
            elif pgrep -f -- "$dir" >/dev/null; then state=running
            else state=stopped; fi
            ckpt=$(ls -1 "$dir/checkpoints" 2>/dev/null | grep '^step_' | sort -t_ -k2 -n | tail -1 || true)
            steps=$(python3 - "$dir/progress.csv" <<'PY' 2>/dev/null || true
import csv, sys
rows = [r for r in csv.DictReader(open(sys.argv[1])) if r.get("time/total_timesteps")]
print(f"{rows[-1]['time/total_timesteps']} steps, {rows[-1]['time/fps']} steps/s" if rows else "no log yet")
PY
)
            echo "$v seed $seed: $state, ${steps:-no log yet}, latest checkpoint ${ckpt:-none}"
        done
    done
    ;;
collect)
    dest=${2:?collect needs a destination folder}
    for v in "${VARIANTS[@]}"; do
        for seed in "${SEEDS[@]}"; do
            dir=$(run_dir "$v" "$seed")
            [ -e "$dir/config.json" ] || continue
            mkdir -p "$dest/$v/seed_$seed"
            cp "$dir/config.json" "$dest/$v/seed_$seed/"
            [ -e "$dir/evaluations.npz" ] && cp "$dir/evaluations.npz" "$dest/$v/seed_$seed/"
            [ -e "$dir/done.json" ] && cp "$dir/done.json" "$dest/$v/seed_$seed/"
            gzip -9 -n -c "$dir/progress.csv" >"$dest/$v/seed_$seed/progress.csv.gz"
        done
    done
    ;;
*)
    sed -n 2,18p "$0"; exit 2
    ;;
esac
