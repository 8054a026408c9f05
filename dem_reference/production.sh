#!/usr/bin/env bash
# Production LIGGGHTS packings for the reference data: N grains (default 10000), one rank each, one
# run at a time. P_wall = 55.5 Pa runs all four stages; 13.9, 27.8, 111.1 and 222.2 Pa are
# independent compressions of its relaxed state (end of stage 3), as in the paper.
# Each run resumes from its newest checkpoint if its directory exists, so re-running this script
# after a kill continues where it stopped. Start it detached, e.g.
#   DEM_RUNS=../dem_runs setsid nohup dem_reference/production.sh >> ../dem_runs/production.log 2>&1 < /dev/null &
# The code is snapshot once into $ROOT/code from git HEAD (commit in $ROOT/code/COMMIT; later
# edits do not reach running runs; remove that folder to take new code); every run also keeps its
# own copy of the deck. INSERT_RANKS: ranks of stages 1-3 (default auto, see --insert-ranks).
# BOUNDARY: walls, periodic (compress_periodic.in) or periodic_tilt (LAMMPS, the tilt deck); unset: a new run has walls, a resumed run
# (or a --from run) keeps its own.
set -u
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
ROOT="${DEM_RUNS:-$HERE/../dem_runs}"   # default: a folder beside the checkout
N="${N:-10000}"
RANKS="${RANKS:-1}"
INSERT_RANKS="${INSERT_RANKS:-auto}"   # ranks of stages 1-3 (auto: RANKS, 1 if insertion fails)
BOUNDARY="${BOUNDARY:-}"
NICE="${NICE:-10}"
PY="${PYTHON:-python3}"
PRESSURES_FROM_RELAXED="${PRESSURES:-13.9 27.8 111.1 222.2}"
mkdir -p "$ROOT"
if [ ! -d "$ROOT/code/dem_reference" ]; then
    # the committed code (git HEAD), both packages whole: `import dem_reference` imports
    # ensembles.stats, and a partial copy falls back to the live tree (the editable install),
    # which other work may be editing
    mkdir -p "$ROOT/code"
    if git -C "$HERE" rev-parse HEAD > /dev/null 2>&1; then
        git -C "$HERE" archive HEAD dem_reference ensembles | tar -x -C "$ROOT/code"
        git -C "$HERE" rev-parse HEAD > "$ROOT/code/COMMIT"
    else
        cp -r "$HERE/dem_reference" "$HERE/ensembles" "$ROOT/code/"
    fi
    find "$ROOT/code" -name __pycache__ -prune -exec rm -rf {} +
fi
export PYTHONPATH="$ROOT/code"
# nice alone does not reach across sessions: with the kernel's autogroup scheduling a detached
# (setsid) job is its own group and gets an equal share against the interactive session (two runs
# took two thirds of the 2 cores from a 2-worker benchmark here). Lower the whole group instead.
if [ -w /proc/self/autogroup ]; then echo "${AUTOGROUP_NICE:-19}" > /proc/self/autogroup 2>/dev/null || true; fi
echo "[$(date -Is)] production start: N=$N boundary=${BOUNDARY:-default} ranks=$RANKS insert_ranks=$INSERT_RANKS pid=$$ code=$ROOT/code"

one() {  # one pressure; extra arguments go to the runner
    local P="$1"; shift
    echo "[$(date -Is)] P=$P start"
    "$PY" -m dem_reference run --grains "$N" --pressure "$P" --out "$ROOT/P$P" --ranks "$RANKS" \
        ${BOUNDARY:+--boundary "$BOUNDARY"} --insert-ranks "$INSERT_RANKS" --nice "$NICE" --progress plain "$@"
    local rc=$?
    echo "[$(date -Is)] P=$P end rc=$rc"
    return $rc
}

one 55.5
rc=$?
if [ "$rc" -eq 1 ]; then    # deck not converged or a quality gate missed: its relaxed state is there
    echo "[$(date -Is)] P=55.5 ended with status 1 (run.json says which gate or state); the others start from its relaxed state all the same"
elif [ "$rc" -ne 0 ]; then
    echo "[$(date -Is)] P=55.5 failed (rc=$rc): stopping (the others need its relaxed state)"; exit 1
fi
for P in $PRESSURES_FROM_RELAXED; do
    one "$P" --from "$ROOT/P55.5" || echo "[$(date -Is)] P=$P failed, going on"
done
echo "[$(date -Is)] production done"
