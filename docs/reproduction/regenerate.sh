#!/usr/bin/env bash
# Regenerates REPRODUCTION.md and its plots from scratch: every study with
# the runs per cell the committed report used (about 6 hours on two cores; `--runs` of each is what the report used),
# then the report. Usage: docs/reproduction/regenerate.sh [STUDIES_DIR]
# (default: studies/). Run it from the repository's root after
# `cargo build --release`; a study already done in STUDIES_DIR is skipped,
# so the script resumes where it stopped.
set -euo pipefail
out="${1:-studies}"
swarm="${SWARM:-target/release/swarm}"
# name runs-per-cell, in the order of the thesis' chapters
studies=(
  "fig-5.1 3"
  "fig-5.2-te-small 10"
  "fig-5.2-np-small 2"
  "fig-5.2-ni-small 2"
  "fig-5.3-small 2"
  "table-5.2-small 5"
  "fig-5.4-small 5"
  "fig-5.6-np 100"
  "fig-5.6-ni 100"
  "fig-5.10 20"
  "fig-6.4-small 5"
  "fig-7.10-small 10"
  "fig-7.10-hypotheses 10"
  "fig-7.14 1"
  "table-8.4 100"
  "table-8.4-dd-threshold 50"
  "table-8.4-motors 50"
  "fig-8.5 100"
  "table-8.4-q 20"
  "table-8.4-q-hypotheses 20"
  "fig-9.4-small 3"
  "fig-9.6 5"
  "fig-9.12-small 3"
  "fig-10.1 3"
  "fig-10.1-sources 1"
  "fig-10.4 20"
  "fig-10.4-readings 30"
  "fig-10.6 20"
  "fig-10.8 20"
  "potential-field-tuning 10"
  "potential-field-tuning-fine 10"
  "potential-field-check 40"
  "fig-11.4 20"
  "fig-11.6-small 4"
  "fig-11.7 20"
  "fig-12.1 20"
  "table-12.3-small 8"
  "table-12.4 8"
  "table-12.5 8"
)
dirs=()
for entry in "${studies[@]}"; do
  read -r name runs <<<"$entry"
  "$swarm" study --preset "$name" --runs "$runs" --out "$out/$name"
  dirs+=("$out/$name")
done
rm -rf docs/reproduction/plots
"$swarm" study report "${dirs[@]}" --relative-to . --copy-plots docs/reproduction/plots > REPRODUCTION.md
for d in "${dirs[@]}"; do
  cp "$d/summary.csv" "docs/reproduction/plots/$(basename "$d")/summary.csv"
done
