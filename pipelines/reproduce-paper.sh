#!/usr/bin/env bash
# Reproduce the study stage by stage, as a user would by hand: validate the manifest, run each
# stage as its own subcommand (sizing, pressure-sweep, orthogonal, datagen, identify, tune,
# bench -- whichever the manifest has, in its order), then build the report when this hydrocli
# has the `report` command.  `hydrocli run-all` does the same in one process; this script shows
# the individual steps, and stops at the first failing stage with that stage's exit code.
#
# Usage: pipelines/reproduce-paper.sh [MANIFEST] [-o|--output DIR] [--force] [-q|--quiet]
#   MANIFEST   a YAML manifest, or the built-in 'paper' (default) / 'quick'
#   --output   output folder (default: the manifest's)
#   --force    rerun stages that are already up to date
#   --quiet    print only errors and the final line
# Environment: HYDROCLI_MANIFEST (default manifest), HYDROCLI_OUTPUT (default output folder),
#   HYDROCLI (the command to run, default "hydrocli"; e.g. "python -m hydrocli").
# Exit codes: those of hydrocli (0 ok, 1 stage failed, 2 bad manifest, 3 bad artefact,
#   4 output folder locked, 5 DAQ fault, 130 interrupted).
set -euo pipefail

manifest="${HYDROCLI_MANIFEST:-paper}"
output="${HYDROCLI_OUTPUT:-}"
force=0
quiet=0
read -r -a hydrocli <<<"${HYDROCLI:-hydrocli}"

usage() { sed -n '2,17s/^# \{0,1\}//p' "$0"; }

positional=0
while (($#)); do
    case "$1" in
        -o|--output) output="${2:?--output needs a folder}"; shift 2 ;;
        --output=*) output="${1#*=}"; shift ;;
        --force) force=1; shift ;;
        -q|--quiet) quiet=1; shift ;;
        -h|--help) usage; exit 0 ;;
        -*) echo "reproduce-paper.sh: unknown option $1" >&2; usage >&2; exit 2 ;;
        *) if ((positional)); then echo "reproduce-paper.sh: one manifest only" >&2; exit 2; fi
           manifest="$1"; positional=1; shift ;;
    esac
done

say() { ((quiet)) || printf 'reproduce-paper: %s\n' "$*"; }

common=()
[[ -n "$output" ]] && common+=(--output "$output")
((quiet)) && common+=(--quiet)
stage_opts=("${common[@]+"${common[@]}"}")
((force)) && stage_opts+=(--force)

# The manifest's stages, in execution order (validation fails fast, with exit 2, on a bad one).
stages_json="$("${hydrocli[@]}" validate "$manifest" --json)"
mapfile -t stages < <(python3 -c 'import json, sys; print("\n".join(json.load(sys.stdin)["stages"]))' \
    <<<"$stages_json")
say "manifest $manifest: ${#stages[@]} stage(s): ${stages[*]}"

for stage in "${stages[@]}"; do
    say "== $stage"
    start=$SECONDS
    "${hydrocli[@]}" "$stage" "$manifest" "${stage_opts[@]+"${stage_opts[@]}"}"
    say "   $stage finished in $((SECONDS - start)) s"
done

# The report command is newer than the stages: where this hydrocli lacks it (the CLI then
# says "No such command"), skip it with a note; any other failure is the script's failure.
say "== report"
errors="$(mktemp)"
trap 'rm -f "$errors"' EXIT
rc=0
"${hydrocli[@]}" report "$manifest" "${common[@]+"${common[@]}"}" 2>"$errors" || rc=$?
if ((rc)) && grep -q "No such command" "$errors"; then
    say "this hydrocli has no 'report' command; skipping the report"
elif ((rc)); then
    cat "$errors" >&2
    exit "$rc"
else
    cat "$errors" >&2
fi
echo "reproduce-paper: done (${#stages[@]} stage(s))"
