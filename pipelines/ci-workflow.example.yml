# Example GitHub Actions workflow for a lab's hydrocli checkout: copy it to
# .github/workflows/hydrocli.yml.  Three jobs:
#   test       - the test suite on every push and pull request;
#   reproduce  - every stage of the quick manifest, one subcommand at a time, then the report;
#                the output folder is uploaded as a build artifact;
#   nightly    - (schedule) the paper manifest compared with the last accepted baseline; a
#                regression fails the job.  The baseline lives in the Actions cache; refresh
#                it by running the workflow by hand with "update_baseline" ticked.
name: hydrocli

on:
  push:
  pull_request:
  schedule:
    - cron: "30 2 * * *"
  workflow_dispatch:
    inputs:
      update_baseline:
        description: "Accept this run as the new nightly baseline"
        type: boolean
        default: false

env:
  MPLBACKEND: Agg

jobs:
  test:
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with: {python-version: "3.11", cache: pip}
      - run: pip install -e ".[dev]"
      - run: python -m pytest -q

  reproduce:
    runs-on: ubuntu-latest
    needs: test
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with: {python-version: "3.11", cache: pip}
      - run: pip install -e .
      - run: hydrocli validate quick
      - name: Stage graph in the job summary (GitHub renders Mermaid)
        run: |
          { echo '```mermaid'; hydrocli dag quick --format mermaid; echo '```'; } >> "$GITHUB_STEP_SUMMARY"
      - run: pipelines/reproduce-paper.sh quick --output results/ci-quick
      - run: hydrocli status quick --output results/ci-quick --exit-code
      - uses: actions/upload-artifact@v4
        with:
          name: hydrocli-quick-results
          path: results/ci-quick

  nightly:
    if: github.event_name == 'schedule' || github.event_name == 'workflow_dispatch'
    runs-on: ubuntu-latest
    timeout-minutes: 60
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with: {python-version: "3.11", cache: pip}
      - run: pip install -e .
      - name: Restore the baseline
        id: baseline
        uses: actions/cache/restore@v4
        with:
          path: results/nightly/baseline
          key: hydrocli-baseline-${{ github.run_id }}
          restore-keys: hydrocli-baseline-
      - name: Nightly run and regression check
        run: >
          pipelines/nightly.sh -m experiments/paper.yaml -r results/nightly
          -t pipelines/tolerances.example.yaml
          ${{ inputs.update_baseline && '--update-baseline' || '' }}
      # only a new baseline is saved: the first night's (none was restored) or an accepted one
      - name: Save the baseline (first run, or accepted update)
        if: success() && (steps.baseline.outputs.cache-matched-key == '' || inputs.update_baseline)
        uses: actions/cache/save@v4
        with:
          path: results/nightly/baseline
          key: hydrocli-baseline-${{ github.run_id }}
      - uses: actions/upload-artifact@v4
        if: always()
        with:
          name: hydrocli-nightly
          path: |
            results/nightly/*/nightly.log
            results/nightly/*/compare.json
            results/nightly/*/run-all.json
