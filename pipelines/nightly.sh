#!/usr/bin/env bash
# Nightly regression run: rerun the study into a dated (or given) output folder, check that
# every stage is up to date, and compare the key results against a stored baseline within
# tolerances.  Everything is logged to a file; the exit code says what happened.
#
# Usage: pipelines/nightly.sh [-m MANIFEST] [-b BASELINE] [-o OUTPUT] [-l LOG]
#                             [-t TOLERANCES] [--datasets] [--report] [--force]
#                             [--update-baseline] [-q]
#   -m, --manifest     manifest, or built-in 'paper' / 'quick'        [$HYDROCLI_MANIFEST, paper]
#   -r, --root         root of the dated output folders        [$NIGHTLY_ROOT, results/nightly]
#   -o, --output       output folder                       [$NIGHTLY_OUTPUT, ROOT/YYYY-MM-DD]
#   -b, --baseline     baseline: any earlier output folder        [$NIGHTLY_BASELINE, ROOT/baseline]
#   -t, --tolerances   tolerance file for `hydrocli compare`                [$NIGHTLY_TOLERANCES]
#   -l, --log          log file (appended)                      [$NIGHTLY_LOG, OUTPUT/nightly.log]
#   --datasets         compare the artefacts' arrays too, not only their key results
#   --report           also build the HTML/Markdown report in the output folder
#   --force            rerun every stage even when its artefact is up to date
#   --update-baseline  after the run, make this run the baseline (accept a deliberate change;
#                      differences are logged, the exit code is 0)
#   -q, --quiet        write to the log only (for cron: no mail unless something fails)
# With no baseline yet, the run becomes the baseline (first night).  The comparison is saved
# as OUTPUT/compare.json, what ran as OUTPUT/run-all.json; a dated run also gets
# OUTPUT/trend.csv and trend.png (`hydrocli runs`: key results of every dated run under ROOT),
# and ROOT/latest links to it as the night starts, so a failing night's log is latest's.
# Stages rerun when their inputs, parameters or code changed.  HYDROCLI overrides the command
# (default "hydrocli").
# Exit codes: 0 no regression; 1 regression (a result outside tolerance, a result or artefact
#   missing) or a stage still stale after the run; otherwise hydrocli's code (2 bad manifest or
#   tolerance file, 3 bad artefact, 4 output folder locked, 5 DAQ fault, 6 disk full or
#   permissions, 130 interrupted).
set -euo pipefail

manifest="${HYDROCLI_MANIFEST:-paper}"
root="${NIGHTLY_ROOT:-results/nightly}"
output="${NIGHTLY_OUTPUT:-}"
baseline="${NIGHTLY_BASELINE:-}"
tolerances="${NIGHTLY_TOLERANCES:-}"
log="${NIGHTLY_LOG:-}"
force=0
datasets=0
report=0
update_baseline=0
quiet=0
read -r -a hydrocli <<<"${HYDROCLI:-hydrocli}"

usage() { sed -n '2,/^set -euo/{/^#/s/^# \{0,1\}//p}' "$0"; }
need() { [[ -n "${2:-}" ]] || { echo "nightly.sh: $1 needs a value" >&2; exit 2; }; }

while (($#)); do
    case "$1" in
        -m|--manifest) need "$1" "${2:-}"; manifest="$2"; shift 2 ;;
        -r|--root) need "$1" "${2:-}"; root="$2"; shift 2 ;;
        -o|--output) need "$1" "${2:-}"; output="$2"; shift 2 ;;
        -b|--baseline) need "$1" "${2:-}"; baseline="$2"; shift 2 ;;
        -t|--tolerances) need "$1" "${2:-}"; tolerances="$2"; shift 2 ;;
        -l|--log) need "$1" "${2:-}"; log="$2"; shift 2 ;;
        --force) force=1; shift ;;
        --datasets) datasets=1; shift ;;
        --report) report=1; shift ;;
        --update-baseline) update_baseline=1; shift ;;
        -q|--quiet) quiet=1; shift ;;
        -h|--help) usage; exit 0 ;;
        *) echo "nightly.sh: unknown argument $1" >&2; usage >&2; exit 2 ;;
    esac
done

dated=0
if [[ -z "$output" ]]; then
    output="$root/$(date -u +%Y-%m-%d)"
    dated=1
fi
baseline="${baseline:-$root/baseline}"
log="${log:-$output/nightly.log}"
if [[ -n "$tolerances" && ! -f "$tolerances" ]]; then
    echo "nightly.sh: tolerance file $tolerances not found" >&2
    exit 2
fi
mkdir -p "$output" "$(dirname "$log")"

stamp() { date -u +%Y-%m-%dT%H:%M:%SZ; }
say() { printf '%s nightly: %s\n' "$(stamp)" "$*"; }

# Print the differences from compare.json (the JSON is the machine-readable record).
summarise() {
    python3 - "$1" <<'PY'
import json, sys
c = json.load(open(sys.argv[1]))
print(f"  {len(c['artefacts'])} artefact(s), {c['compared_keys']} key(s) compared, "
      f"{c['ignored_keys']} ignored, {len(c['differences'])} difference(s)")
def short(v, width=40):
    text = repr(v)
    return text if len(text) <= width else text[: width - 3] + "..."
for d in c["differences"][:25]:
    print(f"  {d['artefact']}: {d['key']}: {short(d['a'])} -> {short(d['b'])} ({d['reason']})")
if len(c["differences"]) > 25:
    print(f"  ... {len(c['differences']) - 25} more in {sys.argv[1]}")
for rel in c["only_in_b"]:
    print(f"  new artefact (not in the baseline): {rel}")
PY
}

store_baseline() {
    # A baseline is just a copy of an output folder.  Copy into a fresh folder, then swap it
    # in, so an interrupted copy never leaves a half baseline.
    local tmp="$baseline.tmp.$$"
    rm -rf "$tmp"
    mkdir -p "$(dirname "$baseline")"
    cp -a "$output/." "$tmp/"
    # which run this is a copy of: `hydrocli runs ROOT/*` shows it once, not twice
    (cd "$output" && pwd -P) >"$tmp/.hydrocli-copy-of"
    rm -rf "$baseline.old"
    if [[ -e "$baseline" ]]; then mv "$baseline" "$baseline.old"; fi
    mv "$tmp" "$baseline"
    rm -rf "$baseline.old"
    say "baseline stored: $baseline"
}

nightly() {
    local rc=0
    say "start: manifest $manifest, output $output, baseline $baseline"
    # latest is tonight's folder from the start: on a failing night it names the failing log
    if ((dated)); then ln -sfn "$(basename "$output")" "$root/latest"; fi

    # run-all's JSON (which stages ran or were skipped, their key results) is kept as a record.
    local run_opts=(--output "$output" --json)
    ((force)) && run_opts+=(--force)
    "${hydrocli[@]}" run-all "$manifest" "${run_opts[@]}" >"$output/run-all.json" || rc=$?
    if ((rc)); then say "FAILED: run-all exited with $rc"; return "$rc"; fi
    python3 - "$output/run-all.json" <<'PY'
import json, sys
for s in json.load(open(sys.argv[1]))["stages"]:
    print(f"  {s['stage']}: {s['action']} ({s['reason']}; {s['seconds']} s)")
PY
    say "run-all finished"

    "${hydrocli[@]}" status "$manifest" --output "$output" --exit-code >"$output/status.txt" || rc=$?
    if ((rc)); then
        say "FAILED: stages not up to date after the run (status exit $rc):"
        sed 's/^/  /' "$output/status.txt"
        return "$rc"
    fi
    say "status: every stage up to date"
    if ((report)); then
        "${hydrocli[@]}" report "$manifest" --output "$output" --quiet || rc=$?
        if ((rc)); then say "FAILED: report exited with $rc"; return "$rc"; fi
        say "report built in $output"
    fi

    if ((dated)); then
        # the key results of every dated run under ROOT, oldest first: a table and a figure
        local dated_runs=("$root"/[0-9][0-9][0-9][0-9]-[0-9][0-9]-[0-9][0-9])
        if "${hydrocli[@]}" runs "${dated_runs[@]}" --csv --trend "$output/trend.png" \
            >"$output/trend.csv"; then
            say "trend over ${#dated_runs[@]} run(s): $output/trend.png, $output/trend.csv"
        else
            say "trend not drawn (hydrocli runs failed; the comparison goes on)"
        fi
    fi

    if [[ ! -d "$baseline" ]]; then
        say "no baseline at $baseline yet: this run becomes the baseline"
        store_baseline
        return 0
    fi
    local cmp_opts=(--json)
    [[ -n "$tolerances" ]] && cmp_opts+=(--tolerances "$tolerances")
    ((datasets)) && cmp_opts+=(--datasets)
    "${hydrocli[@]}" compare "$baseline" "$output" "${cmp_opts[@]}" >"$output/compare.json" || rc=$?
    case "$rc" in
        0) summarise "$output/compare.json"; say "OK: no regression against $baseline" ;;
        1) summarise "$output/compare.json"; say "REGRESSION: results differ from $baseline" ;;
        *) say "FAILED: compare exited with $rc"; return "$rc" ;;
    esac
    if ((update_baseline)); then
        # a deliberate change: the differences above are logged, then accepted
        store_baseline
        ((rc == 0)) || say "accepted: the differences above are the new baseline"
        return 0
    fi
    return "$rc"
}

trap 'say "interrupted"; exit 130' INT TERM
set +e
if ((quiet)); then
    (set -e; nightly) >>"$log" 2>&1
    rc=$?
else
    (set -e; nightly) 2>&1 | tee -a "$log"
    rc=${PIPESTATUS[0]}
fi
exit "$rc"
