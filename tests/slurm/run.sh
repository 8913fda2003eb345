#!/usr/bin/env bash
# Integration test of `crossanchor slurm` on a real, one-node Slurm cluster.
#
# It installs Debian's slurm-wlm and munge when they are missing, brings up munged, slurmctld
# and slurmd with their configuration, keys, sockets, state, spool and logs in a temporary
# folder (node on loopback, the machine's CPUs, ports away from the defaults), and then:
#   1. runs sweeps/smoke.toml as a 4-task array plus its merge job (`submit.sh --wait`), and
#      checks the merged tables equal those of one local `crossanchor sweep` of the same spec;
#   2. deletes the parts of shard 2, checks that `crossanchor merge` reports shard 2 missing,
#      resubmits only that task (`sbatch --wait --array=2 DIR/sweep.sbatch`), merges and
#      compares again;
#   3. does the same with 6 shards in a 4-task array (--max-array-size 4), where array task 1
#      runs shards 1 and 5;
#   4. runs the map sweeps/smoke-map.toml as a job chain (each round a 2-task array, then a
#      merge-and-plan job that submits the next round; `submit.sh --wait`), and checks its
#      tables equal those of one local `crossanchor sweep` of the same map;
#   5. extends that finished map (`crossanchor slurm ... --set map.max_replicates=16 --extend`),
#      runs the chain on (`submit.sh --wait`), and checks its tables equal those of the local map
#      extended by `crossanchor sweep ... --extend`, its earlier rounds untouched.
# The daemons it started are stopped by PID on exit, also on failure. It builds nothing: the
# binary is $CROSSANCHOR_BIN, or $CARGO_TARGET_DIR/release/crossanchor (default target/).
# If the packages cannot be installed it says so loudly and fails when $CI is set (and exits 0
# with SKIPPED otherwise).
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT=$PWD
export PATH="$PATH:/usr/sbin:/sbin"
# Never talk to another Slurm: drop whatever this shell inherited.
for v in $(compgen -e | grep '^SLURM_' || true); do unset "$v"; done

say() { printf '[slurm-test] %s\n' "$*" >&2; }
fail() {
  printf '[slurm-test] FAILED: %s\n' "$*" >&2
  exit 1
}
loud() {
  printf '\n%s\n' "################################################################################" >&2
  printf '[slurm-test] %s\n' "$@" >&2
  printf '%s\n\n' "################################################################################" >&2
}
now() { date +%s.%N; }
since() { awk -v a="$1" -v b="$(now)" 'BEGIN { printf "%.1f", b - a }'; }

BIN_SRC=${CROSSANCHOR_BIN:-${CARGO_TARGET_DIR:-$ROOT/target}/release/crossanchor}
[ -x "$BIN_SRC" ] || fail "no crossanchor binary at $BIN_SRC: build it first (cargo build --release) or set CROSSANCHOR_BIN"

# --- packages -------------------------------------------------------------------------------
missing_tools() {
  local c
  for c in sinfo sbatch squeue scancel slurmctld slurmd munged mungekey; do
    command -v "$c" >/dev/null 2>&1 || return 0
  done
  return 1
}
if missing_tools; then
  say "installing slurm-wlm and munge with apt-get"
  t0=$(now)
  export DEBIAN_FRONTEND=noninteractive
  if ! apt-get install -y -q slurm-wlm munge >&2; then
    apt-get update -q >&2 || true
    apt-get install -y -q slurm-wlm munge >&2 || true
  fi
  if missing_tools; then
    if [ -n "${CI:-}" ]; then
      loud "apt-get could not install slurm-wlm and munge: the Slurm test CANNOT RUN." "CI is set, so this is a failure."
      exit 1
    fi
    loud "apt-get could not install slurm-wlm and munge: Slurm test SKIPPED (not run)." "Set CI=1 to make this a failure."
    exit 0
  fi
  say "apt-get install took $(since "$t0") s"
fi

# --- the cluster ----------------------------------------------------------------------------
T=$(mktemp -d "${TMPDIR:-/tmp}/crossanchor-slurm.XXXXXX")
PIDS=()
ok=0
cleanup() {
  local rc=$?
  set +e
  if [ -n "${SLURM_CONF:-}" ] && [ -f "$SLURM_CONF" ] && [ "${#PIDS[@]}" -gt 0 ]; then
    timeout 10 scancel --full --user="$(id -un)" >/dev/null 2>&1
    sleep 1
  fi
  local p i
  for p in "${PIDS[@]}"; do kill "$p" 2>/dev/null; done
  for p in "${PIDS[@]}"; do
    for i in $(seq 50); do kill -0 "$p" 2>/dev/null || break; sleep 0.1; done
    kill -9 "$p" 2>/dev/null
  done
  if [ "$ok" = 1 ]; then
    rm -rf "$T"
  else
    say "exit status $rc; logs kept in $T"
    for f in "$T"/log/*.log "$T"/cluster*/logs/*.out; do
      [ -f "$f" ] || continue
      printf -- '--- %s (last 20 lines)\n' "$f" >&2
      tail -n 20 "$f" >&2
    done
  fi
}
trap cleanup EXIT

mkdir -p "$T/munge" "$T/state" "$T/spool" "$T/log" "$T/bin"
# The binary under test, copied so that a rebuild elsewhere cannot change it mid-test.
BIN=$T/bin/crossanchor
cp "$BIN_SRC" "$BIN"

port_free() { ! (exec 3<>"/dev/tcp/127.0.0.1/$1") 2>/dev/null; }
base=$((20000 + RANDOM % 20000))
while ! port_free "$base" || ! port_free $((base + 1)); do base=$((base + 2)); done
HOST=$(hostname -s)

t_up=$(now)
mungekey --create --keyfile="$T/munge/munge.key"
munged --force --foreground --key-file="$T/munge/munge.key" --socket="$T/munge/munge.socket" \
  --pid-file="$T/munge/munged.pid" --seed-file="$T/munge/munged.seed" --log-file="$T/log/munged.log" \
  >"$T/log/munged.out" 2>&1 &
PIDS+=($!)
for i in $(seq 100); do [ -S "$T/munge/munge.socket" ] && break; sleep 0.1; done
[ -S "$T/munge/munge.socket" ] || fail "munged did not create its socket"

cat >"$T/slurm.conf" <<EOF
ClusterName=crossanchor-test
SlurmctldHost=$HOST(127.0.0.1)
SlurmctldPort=$base
SlurmdPort=$((base + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$T/munge/munge.socket
StateSaveLocation=$T/state
SlurmdSpoolDir=$T/spool
SlurmctldPidFile=$T/slurmctld.pid
SlurmdPidFile=$T/slurmd.pid
SlurmctldLogFile=$T/log/slurmctld.log
SlurmdLogFile=$T/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
MailProg=/bin/true
ReturnToService=2
NodeName=$HOST NodeAddr=127.0.0.1 CPUs=$(nproc) RealMemory=1024 State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
EOF
export SLURM_CONF=$T/slurm.conf
slurmctld -D -i -f "$SLURM_CONF" >"$T/log/slurmctld.out" 2>&1 &
PIDS+=($!)
slurmd -D -f "$SLURM_CONF" -N "$HOST" >"$T/log/slurmd.out" 2>&1 &
PIDS+=($!)
idle=0
for i in $(seq 120); do
  if sinfo -h -N -o '%T' 2>/dev/null | grep -qx idle; then
    idle=1
    break
  fi
  sleep 0.5
done
[ "$idle" = 1 ] || fail "the node did not come up idle: $(sinfo -N 2>&1 | tr '\n' ' ')"
say "cluster up (node $HOST, $(nproc) CPUs, ports $base/$((base + 1))) in $(since "$t_up") s"

# --- helpers --------------------------------------------------------------------------------
TABLES=(runs points curves curve_summary snapshots bindings)
# The writer is deterministic (the metadata holds only spec hash, engine, commit and RNG), so
# equal tables are equal files.
compare() {
  local t
  for t in "${TABLES[@]}"; do
    [ -f "$2/$t.parquet" ] || fail "$2/$t.parquet is missing"
    cmp -s "$1/$t.parquet" "$2/$t.parquet" || fail "$t.parquet differs between $1 and $2"
  done
  say "tables equal: ${TABLES[*]}"
}
wait_sbatch() { timeout 600 sbatch --wait "$@"; }
chunks_of_shard() { # DIR K N: the chunk folders of shard K of N
  local d
  for d in "$1"/parts/c*; do
    local c=$((10#${d##*/c}))
    [ $((c % $3)) = "$2" ] && echo "$d"
  done
  return 0
}
# Deletes shard K of N's parts, checks merge reports it with the sbatch command for array task
# TASK, resubmits only that task and merges again.
recover() { # DIR K N TASK
  local dir=$1 k=$2 n=$3 task=$4 out
  mapfile -t gone < <(chunks_of_shard "$dir" "$k" "$n")
  [ "${#gone[@]}" -gt 0 ] || fail "shard $k/$n owns no chunk to delete"
  rm -rf "${gone[@]}"
  say "deleted ${#gone[@]} chunk folders of shard $k/$n: ${gone[*]##*/}"
  if out=$("$BIN" merge "$dir" 2>&1); then fail "merge succeeded with shard $k missing: $out"; fi
  say "merge: $out"
  grep -q "missing shards $k of $n" <<<"$out" || fail "merge did not name shard $k of $n as missing"
  grep -qF "sbatch --array=$task $dir/sweep.sbatch" <<<"$out" || fail "merge did not print \`sbatch --array=$task $dir/sweep.sbatch\`"
  touch "$T/before-rerun"
  sleep 1
  local t0
  t0=$(now)
  wait_sbatch --array="$task" "$dir/sweep.sbatch" >/dev/null || fail "resubmitted task $task failed"
  say "sbatch --wait --array=$task took $(since "$t0") s"
  local redone
  redone=$(find "$dir/parts" -mindepth 1 -maxdepth 1 -newer "$T/before-rerun" -printf '%f\n' | sort | tr '\n' ' ')
  local want
  want=$(printf '%s\n' "${gone[@]##*/}" | sort | tr '\n' ' ')
  [ "$redone" = "$want" ] || fail "task $task rewrote chunks [$redone], expected exactly [$want]"
  "$BIN" merge "$dir" || fail "merge after the rerun failed"
}

# --- 1. the sweep as a job array ------------------------------------------------------------
if out=$("$BIN" sweep sweeps/smoke.toml --out "$T/outside" --shard auto 2>&1); then fail "--shard auto ran outside Slurm"; fi
grep -q 'only works inside a Slurm array job' <<<"$out" || fail "--shard auto outside Slurm: unclear error: $out"
t0=$(now)
"$BIN" sweep sweeps/smoke.toml --out "$T/local" --quiet
say "local sweep took $(since "$t0") s"

C=$T/cluster
cmd=$("$BIN" slurm sweeps/smoke.toml --tasks 4 --out "$C" --time 10)
say "slurm printed: $cmd"
for f in sweep.sbatch merge.sbatch submit.sh spec.toml manifest.toml; do [ -f "$C/$f" ] || fail "$C/$f was not written"; done
grep -q -- '--array=0-3' "$C/sweep.sbatch" || fail "sweep.sbatch is not a 0-3 array"
t0=$(now)
"$C/submit.sh" --wait >&2 || fail "submit.sh --wait failed"
say "submit.sh --wait (4-task array, then the merge job) took $(since "$t0") s"
ls "$C"/logs/*_{0,1,2,3}.out >/dev/null || fail "missing array task logs in $C/logs"
ls "$C"/logs/merge_*.out >/dev/null || fail "missing merge job log in $C/logs"
compare "$T/local" "$C"

# --- 2. recovery of one shard ---------------------------------------------------------------
recover "$C" 2 4 2
compare "$T/local" "$C"

# --- 3. more shards than array tasks ----------------------------------------------------------
C6=$T/cluster6
"$BIN" slurm sweeps/smoke.toml --tasks 6 --max-array-size 4 --out "$C6" >/dev/null
grep -q -- '--array=0-3$' "$C6/sweep.sbatch" || fail "6 tasks with --max-array-size 4 should be a 0-3 array"
t0=$(now)
"$C6/submit.sh" --wait >&2 || fail "submit.sh --wait failed for 6 shards in 4 tasks"
say "6 shards in a 4-task array took $(since "$t0") s"
grep -q 'shard 5/6' "$C6"/logs/*_1.out || fail "array task 1 did not run shard 5/6"
compare "$T/local" "$C6"
recover "$C6" 5 6 1
compare "$T/local" "$C6"

# --- 4. a map as a job chain ------------------------------------------------------------------
MAP_TABLES=(runs points map boundary)
wait_chain() { # DIR WHAT: runs the map chain in DIR to its end; WHAT names it
  local t0
  t0=$(now)
  timeout 300 "$1/submit.sh" --wait >&2 || fail "$2 failed: $(cat "$1/chain.failed" 2>/dev/null)"
  say "$2 (submit.sh --wait) took $(since "$t0") s"
  [ -f "$1/chain.done" ] || fail "$2 ended without $1/chain.done"
}
same_map_tables() { # DIR WHAT: DIR's map tables are those of $T/map-local
  local t
  for t in "${MAP_TABLES[@]}"; do
    [ -f "$1/$t.parquet" ] || fail "$1/$t.parquet is missing"
    cmp -s "$T/map-local/$t.parquet" "$1/$t.parquet" || fail "$t.parquet differs between $2"
  done
}
t0=$(now)
"$BIN" sweep sweeps/smoke-map.toml --out "$T/map-local" --quiet
say "local map took $(since "$t0") s"
CM=$T/cluster-map
"$BIN" slurm sweeps/smoke-map.toml --tasks 2 --out "$CM" --time 10 >/dev/null
for f in round.sbatch plan.sbatch submit.sh spec.toml manifest.toml; do [ -f "$CM/$f" ] || fail "$CM/$f was not written"; done
wait_chain "$CM" "the map chain"
rounds=$(grep -c '^round ' "$CM/chain.jobs")
want=$(grep -c '^number = ' "$T/map-local/manifest.toml")
[ "$rounds" = "$want" ] || fail "the chain ran $rounds rounds, the local map $want"
[ "$rounds" -ge 2 ] || fail "the smoke map should take several rounds, it took $rounds"
ls "$CM"/logs/round-000_*_1.out >/dev/null || fail "missing round 0's array task logs in $CM/logs"
same_map_tables "$CM" "the local map and the chain"
say "map tables equal over $rounds rounds: ${MAP_TABLES[*]}"

# --- 5. a map extended on the cluster -----------------------------------------------------------
GROW=(--set map.max_replicates=16)
"$BIN" sweep sweeps/smoke-map.toml --out "$T/map-local" --quiet "${GROW[@]}" --extend
snap() { (cd "$1/rounds" && find . -type f -print0 | sort -z | xargs -0 sha256sum); }
snap "$CM" >"$T/rounds-before"
"$BIN" slurm sweeps/smoke-map.toml --tasks 2 --out "$CM" --time 10 "${GROW[@]}" --extend >/dev/null
[ ! -f "$CM/chain.done" ] || fail "slurm --extend left the earlier chain's chain.done (submit.sh would do nothing)"
grep -q '^\[\[extended\]\]' "$CM/manifest.toml" || fail "slurm --extend did not record the extension in $CM/manifest.toml"
wait_chain "$CM" "the extended map's chain"
grown=$(grep -c '^number = ' "$CM/manifest.toml")
want=$(grep -c '^number = ' "$T/map-local/manifest.toml")
[ "$grown" = "$want" ] || fail "the extended chain has $grown rounds, the local extension $want"
[ "$grown" -gt "$rounds" ] || fail "the extension ran no round ($grown rounds, $rounds before)"
snap "$CM" | grep -Fxf - "$T/rounds-before" | cmp -s - "$T/rounds-before" || fail "an earlier round's file changed in the extension"
same_map_tables "$CM" "the local extension and the chain's"
say "extended map tables equal over $grown rounds ($rounds before): ${MAP_TABLES[*]}"

ok=1
echo "slurm: 5 passed, 0 failed"
