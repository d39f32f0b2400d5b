# Tolerances for `hydrocli compare BASELINE RUN --tolerances pipelines/tolerances.example.yaml`
# (used by nightly.sh -t).  Keys are "<stage>.<results key>", list items "[i]"; patterns are
# shell-style globs ("*" also matches dots); the first matching pattern under `keys` wins.
# A number passes when |run - baseline| <= atol + rtol * |baseline|; strings, booleans and
# null must be equal.  Same manifest + seed + hydrocli version give identical artefacts, so
# the default is tight; the looser keys below allow for numerical library updates.
default: {rtol: 1.0e-9, atol: 0.0}
ignore:
  - "*.paper.*"            # the paper's reference values: constants, not results of the run
  - "bench.*timing*"       # host loop timing: varies run to run on a real DAQ / realtime sim
keys:
  "*fit*":          {atol: 0.5}      # fit % (percentage points)
  "*settling*":     {rtol: 0.05}
  "*overshoot*":    {rtol: 0.05, atol: 0.1}
  "*optimal*":      {rtol: 0.01}
