#!/usr/bin/env bash
# Long Ant runs from a pinned copy of the code, in lanes: one process and one torch thread per lane (per core).
#
#   benchmarks/long_runs.sh PLAN start [COMMIT]   pin COMMIT (default: the plan's) in a worktree with its own venv, start the lanes
#   benchmarks/long_runs.sh PLAN resume           start the lanes again after an interruption (same as start, no set-up)
#   benchmarks/long_runs.sh PLAN status           steps reached, latest checkpoint, whether each run is alive
#   benchmarks/long_runs.sh PLAN collect DEST     copy each run's config.json, done.json, progress.csv.gz, evaluations.npz to DEST/STUDY/...
#
# A plan is a list of lanes; a lane runs its runs in order, each given as STUDY:ENV:VARIANT:SEED:STEPS:
#   antmaze_seeds  the five-seed AntMaze study (seeds 1-4 of shiro-hl-learned and hiro, 1.5M; pinned at 458342e)
#   push_fall      AntPush, then AntFall (hiro / shiro-hl-learned, seed 0, 3M), then the AntMaze ablation
#                  (shiro-bl-learned / shiro-hl, seed 0, 1.5M) (docs/results/push_fall/PROTOCOL.md)
#   grid           ENV (default ShiroAntMaze-v0), one lane per arm of ARMS, its SEEDS in order, STEPS each, under STUDY
# LANES="RUN RUN ...;RUN ..." gives the lanes of any plan by hand (one ';' between lanes).
#
# A lane skips runs finished at their STEPS (done.json), resumes an interrupted one from its latest complete
# checkpoint, continues a finished one whose STEPS is now larger (its final checkpoint, --timesteps STEPS: a longer
# budget for the same runs; a pin from cbfbc76 on, whose `train --resume` takes --timesteps, where an older one
# leaves the run short and the lane stops; one with no checkpoint stops the lane, never redone), and restarts
# from step 0 a run that died before its first checkpoint (its folder set aside as .lost_TIME).
# BENCH (default: bench/ beside this checkout, outside its work tree) holds the worktree (CODE, default
# BENCH/PLAN_code, venv in CODE/.venv; antmaze_seeds: BENCH/seeds_code), a copy of this script that the lanes run
# (so edits to the checkout never reach a running lane), the lanes' log (BENCH/lanes.log) and the runs
# (BENCH/runs/STUDY/ENV/VARIANT/seed_N, the layout of `sb3-shiro ablate`).
set -euo pipefail
REPO=$(cd "$(dirname "$0")/.." && pwd)
BENCH=${BENCH:-$(dirname "$REPO")/bench}
PLAN=${1:-}
ACTION=${2:-}

usage() { sed -n '2,/^[^#]/{/^#/p}' "$0"; exit 2; }  # the header above, whatever its length

grid_lanes() {  # STUDY ENV STEPS "ARMS" "SEEDS": one lane per arm, its seeds in order
    local arm seed lane
    LANES_OF=()
    for arm in $4; do
        lane=""
        for seed in $5; do lane+="$1:$2:$arm:$seed:$3 "; done
        LANES_OF+=("$lane")
    done
}

plan_lanes() {  # fills LANES_OF (one string of runs per lane) and PIN (the plan's default commit)
    PIN=HEAD
    case $PLAN in
    antmaze_seeds)
        PIN=458342e
        grid_lanes antmaze_seeds ShiroAntMaze-v0 1500000 "shiro-hl-learned hiro" "1 2 3 4" ;;
    push_fall)
        LANES_OF=(
            "push_fall:ShiroAntPush-v0:hiro:0:3000000 push_fall:ShiroAntFall-v0:hiro:0:3000000 antmaze_ablation:ShiroAntMaze-v0:shiro-bl-learned:0:1500000"
            "push_fall:ShiroAntPush-v0:shiro-hl-learned:0:3000000 push_fall:ShiroAntFall-v0:shiro-hl-learned:0:3000000 antmaze_ablation:ShiroAntMaze-v0:shiro-hl:0:1500000"
        ) ;;
    grid)
        grid_lanes "${STUDY:?grid needs STUDY}" "${ENV:-ShiroAntMaze-v0}" "${STEPS:?grid needs STEPS}" "${ARMS:?grid needs ARMS}" "${SEEDS:-0}" ;;
    *)
        usage ;;
    esac
}
plan_lanes
if [ -n "${LANES:-}" ]; then IFS=';' read -r -a LANES_OF <<<"$LANES"; fi
case $PLAN in antmaze_seeds) CODE=${CODE:-$BENCH/seeds_code} ;; *) CODE=${CODE:-$BENCH/${PLAN}_code} ;; esac

run_dir() { local study env variant seed steps; IFS=: read -r study env variant seed steps <<<"$1"; echo "$BENCH/runs/$study/$env/$variant/seed_$seed"; }

# a process on the run folder: the folder ends its command line (a start's --log-dir DIR) or is followed by more
# arguments (a resume's --resume DIR --timesteps STEPS); seed_1 does not match seed_10, and the folder's name is
# matched as it is written (a variant's + or . is not a pattern)
run_alive() { pgrep -f -- "$(printf '%s' "$1" | sed 's/[][\\.*^$+?(){}|]/\\&/g')( |\$)" >/dev/null; }

has_checkpoint() { ls -1 "$1/checkpoints" 2>/dev/null | grep -q '^step_'; }

done_steps() {  # the steps a finished run's done.json records (nothing for a run not finished)
    [ -e "$1/done.json" ] || return 0
    python3 -c 'import json, sys; print(int(json.load(open(sys.argv[1]))["timesteps"]))' "$1/done.json"
}

all_runs() { local lane run; for lane in "${LANES_OF[@]}"; do for run in $lane; do echo "$run"; done; done; }

lane() {  # the runs of lane $1, one after the other, in the foreground
    local run study env variant seed steps dir finished
    for run in ${LANES_OF[$1]}; do
        IFS=: read -r study env variant seed steps <<<"$run"
        dir=$(run_dir "$run")
        finished=$(done_steps "$dir")
        if [ -n "$finished" ] && [ "$finished" -ge "$steps" ]; then continue; fi
        if [ -n "$finished" ] && ! has_checkpoint "$dir"; then  # finished, nothing to continue from: never redo it
            echo "$(date -u +%FT%TZ) $study $env $variant seed $seed: finished at $finished steps without a checkpoint, cannot continue to $steps, lane ends" >>"$BENCH/lanes.log"
            return 1
        fi
        export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
        if [ -e "$dir/config.json" ] && has_checkpoint "$dir"; then
            if [ -n "$finished" ]; then
                echo "$(date -u +%FT%TZ) $study $env $variant seed $seed: continue from $finished to $steps steps" >>"$BENCH/lanes.log"
            else
                echo "$(date -u +%FT%TZ) $study $env $variant seed $seed: resume" >>"$BENCH/lanes.log"
            fi
            "$CODE/.venv/bin/sb3-shiro" train --resume "$dir" --timesteps "$steps" >>"$dir/stdout.log" 2>&1 || true
        else
            if [ -e "$dir" ]; then  # died before its first checkpoint: nothing to resume, start clean
                mv "$dir" "$dir.lost_$(date -u +%Y%m%dT%H%M%SZ)"
                echo "$(date -u +%FT%TZ) $study $env $variant seed $seed: no checkpoint, restarted from step 0" >>"$BENCH/lanes.log"
            fi
            mkdir -p "$dir"
            echo "$(date -u +%FT%TZ) $study $env $variant seed $seed: start ($(git -C "$CODE" rev-parse --short HEAD))" >>"$BENCH/lanes.log"
            "$CODE/.venv/bin/sb3-shiro" train --env "$env" --variant "$variant" --seed "$seed" \
                --timesteps "$steps" --threads 1 --checkpoint-every 25000 --eval-freq 50000 --eval-episodes 10 \
                --log-dir "$dir" >>"$dir/stdout.log" 2>&1 || true
        fi
        finished=$(done_steps "$dir")
        if [ -z "$finished" ] || [ "$finished" -lt "$steps" ]; then
            echo "$(date -u +%FT%TZ) $study $env $variant seed $seed: stopped short of $steps steps, lane ends" >>"$BENCH/lanes.log"
            return 1
        fi
        echo "$(date -u +%FT%TZ) $study $env $variant seed $seed: done" >>"$BENCH/lanes.log"
    done
}

start_lanes() {
    # a new file, not the old one rewritten: a running lane's bash still reads the copy it started from
    cp "$0" "$BENCH/long_runs.sh.new" && mv "$BENCH/long_runs.sh.new" "$BENCH/long_runs.sh"
    local i run busy
    for i in "${!LANES_OF[@]}"; do
        busy=""
        # a lane of this plan, or any process on one of its run folders (one writer per run)
        pgrep -f -- "long_runs.sh $PLAN lane $i\$" >/dev/null && busy="lane running"
        for run in ${LANES_OF[$i]}; do run_alive "$(run_dir "$run")" && busy="a process on $(run_dir "$run")"; done
        if [ -n "$busy" ]; then echo "lane $i: already running ($busy)"; continue; fi
        # setsid: the lane is its own session, so the scheduler's autogroups share the cores between it and other work
        BENCH=$BENCH CODE=$CODE LANES="$(IFS=';'; echo "${LANES_OF[*]}")" \
            setsid nohup bash "$BENCH/long_runs.sh" "$PLAN" lane "$i" >>"$BENCH/lanes.log" 2>&1 </dev/null &
        echo "lane $i: pid $!"
    done
}

case $ACTION in
start)
    commit=${3:-$PIN}
    mkdir -p "$BENCH"
    [ -d "$CODE" ] || git -C "$REPO" worktree add --detach "$CODE" "$commit"
    git -C "$CODE" checkout -q --detach "$commit"
    if [ ! -x "$CODE/.venv/bin/sb3-shiro" ]; then
        python3 -m venv "$CODE/.venv"
        "$CODE/.venv/bin/pip" install -q -c "$CODE/constraints.txt" torch==2.13.0
        "$CODE/.venv/bin/pip" install -q -c "$CODE/constraints.txt" -e "$CODE"
        "$CODE/.venv/bin/pip" freeze --exclude-editable >"$CODE/packages.txt"
    fi
    start_lanes
    ;;
resume)
    [ -x "$CODE/.venv/bin/sb3-shiro" ] || { echo "no pinned code under $CODE: use start"; exit 1; }
    start_lanes
    ;;
lane)
    lane "${3:?lane needs its index}"
    ;;
status)
    while read -r run; do
        IFS=: read -r study env variant seed budget <<<"$run"
        dir=$(run_dir "$run")
        [ -e "$dir/config.json" ] || { echo "$run: not started"; continue; }
        finished=$(done_steps "$dir")
        if [ -n "$finished" ] && [ "$finished" -ge "$budget" ]; then state=finished
        elif run_alive "$dir"; then state=running
        elif [ -n "$finished" ]; then state="finished at $finished, short of $budget (its lane continues it)"
        else state=stopped; fi
        ckpt=$(ls -1 "$dir/checkpoints" 2>/dev/null | grep '^step_' | sort -t_ -k2 -n | tail -1 || true)
        steps=$(python3 - "$dir/progress.csv" <<'PY' 2>/dev/null || true
import csv, sys
rows = [r for r in csv.DictReader(open(sys.argv[1])) if r.get("time/total_timesteps")]
print(f"{rows[-1]['time/total_timesteps']} steps, {rows[-1]['time/fps']} steps/s" if rows else "no log yet")
PY
)
        echo "$run: $state, ${steps:-no log yet}, latest checkpoint ${ckpt:-none}"
    done < <(all_runs)
    ;;
collect)
    dest=${3:?collect needs a destination folder}
    while read -r run; do
        IFS=: read -r study env variant seed steps <<<"$run"
        dir=$(run_dir "$run")
        [ -e "$dir/config.json" ] || continue
        # the five-seed study's layout (DEST = its folder) is kept; other plans: DEST/STUDY/ENV/VARIANT/seed_N
        if [ "$PLAN" = antmaze_seeds ]; then out=$dest/$variant/seed_$seed; else out=$dest/$study/$env/$variant/seed_$seed; fi
        mkdir -p "$out"
        cp "$dir/config.json" "$out/"
        [ -e "$dir/evaluations.npz" ] && cp "$dir/evaluations.npz" "$out/"
        [ -e "$dir/done.json" ] && cp "$dir/done.json" "$out/"
        [ -e "$dir/progress.csv" ] && gzip -9 -n -c "$dir/progress.csv" >"$out/progress.csv.gz"
    done < <(all_runs)
    ;;
*)
    usage
    ;;
esac
